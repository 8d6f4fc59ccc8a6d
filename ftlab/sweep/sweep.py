"""Sweeps: expand a base scene by overrides and seeds, run every point
(local process pool or dask.distributed, one code path), resume, gather.

Sweep file (TOML)::

    base = "../scenes/quick_loose.toml"   # relative to the sweep file
    runner = "protocol"                   # "protocol" (ftlab sim run) or "pile" (ftlab sim pile)
    seeds = [1, 2, 3]
    seed_key = "seed"                     # dotted key of the scene's seed
    [grid]                                # Cartesian product of these
    "time.dt_fraction" = [0.02, 0.04]
    [[points]]                            # and/or explicit points (each a set of overrides)
    "contact.kn" = 2000.0
    "freeze_thaw.pile" = "/data/piles/s{seed}/pile.npz"   # "{seed}" in a text value: the run's seed

A text override may name the run's seed as ``{seed}``: every setting of a
seed then starts from the same prepared pile, so that settings can be
compared seed by seed (paired) even when they change the pour's own keys.

Each point runs in ``OUT/runs/<name>/`` (``scene.toml``, ``status.json``,
``out/`` = the run folder). ``OUT/results.csv`` has one row per run (the
overridden keys as columns, then status, wall time and results) and
``OUT/cycles.csv`` one row per run and cycle.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ftlab.errors import InputError
from ftlab.sim.overrides import apply_overrides
from ftlab.provenance import atomic_write_text, write_json
from ftlab.sweep.pool import DEFAULT_RETRIES

# a sweep of more points than this is refused unless --max-points says otherwise
# (each point is a DEM run folder: a typo'd 1000 x 1000 grid would write 10^6 of them)
DEFAULT_MAX_POINTS = 1000

RUNNERS = ("protocol", "pile")
_SPEC_KEYS = {"base", "runner", "seeds", "seed_key", "grid", "points", "threads_per_run"}


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: its folder name and the overrides applied to the base."""

    name: str
    overrides: dict


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file (paths resolved)."""

    path: Path
    base: Path
    base_scene: dict
    runner: str = "protocol"
    seeds: tuple = (None,)
    seed_key: str = "seed"
    grid: dict = field(default_factory=dict)
    points: tuple = ()
    threads_per_run: int | None = None


def load_sweep(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep TOML file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: sweep file not found")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    unknown = set(raw) - _SPEC_KEYS
    if unknown:
        raise InputError(f"{path}: unknown key(s) {sorted(unknown)}; expected some of {sorted(_SPEC_KEYS)}")
    if "base" not in raw:
        raise InputError(f"{path}: key 'base' (the base scene file) is missing")
    base = (path.parent / raw["base"]).resolve()
    if not base.is_file():
        raise InputError(f"{path}: base scene {raw['base']!r} not found (looked at {base})")
    try:
        base_scene = tomllib.loads(base.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{base}: not valid TOML ({exc})") from None
    runner = raw.get("runner", "protocol")
    if runner not in RUNNERS:
        raise InputError(f"{path}: runner = {runner!r}; expected one of {RUNNERS}")
    seeds = raw.get("seeds", [None])
    if not isinstance(seeds, list) or not seeds or not all(s is None or isinstance(s, int) for s in seeds):
        raise InputError(f"{path}: 'seeds' must be a non-empty list of integers")
    grid = raw.get("grid", {})
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise InputError(f"{path}: grid key {key!r} must be a non-empty list of values")
    points = raw.get("points", [])
    if not isinstance(points, list) or not all(isinstance(p, dict) for p in points):
        raise InputError(f"{path}: 'points' must be an array of tables ([[points]])")
    tpr = raw.get("threads_per_run")
    if tpr is not None and (not isinstance(tpr, int) or tpr < 1):
        raise InputError(f"{path}: threads_per_run must be a positive integer")
    spec = SweepSpec(path=path, base=base, base_scene=base_scene, runner=runner, seeds=tuple(seeds),
                     seed_key=raw.get("seed_key", "seed"), grid=dict(grid),
                     points=tuple(dict(p) for p in points), threads_per_run=tpr)
    # every override lands on a table, not on a value: the keys are the same for
    # every grid combination, so one combination per explicit point checks them all
    first = {k: v[0] for k, v in spec.grid.items()}
    for b in spec.points or ({},):
        seed = {spec.seed_key: 0} if any(x is not None for x in spec.seeds) else {}
        apply_overrides(base_scene, {**b, **first, **seed}, where=str(path))
    return spec


def count_points(spec: SweepSpec) -> int:
    """The number of runs `spec` asks for (an upper bound: duplicates are run once),
    counted without expanding the grid."""
    return max(1, len(spec.points)) * math.prod(len(v) for v in spec.grid.values()) * len(spec.seeds)


def check_size(spec: SweepSpec, max_points: int | None = DEFAULT_MAX_POINTS) -> int:
    """Refuse a sweep of more than `max_points` runs before anything is expanded or written."""
    n = count_points(spec)
    if max_points is not None and n > max_points:
        raise InputError(f"{spec.path}: the sweep has {n} points ({describe_size(spec)}), above the "
                         f"limit of {max_points}; check the grid, or pass --max-points {n} to run it")
    return n


def describe_size(spec: SweepSpec) -> str:
    """'3 points x 4 contact.kn x 2 seeds' (the factors of :func:`count_points`)."""
    parts = [f"{len(spec.points)} points"] if spec.points else []
    parts += [f"{len(v)} {k}" for k, v in spec.grid.items()]
    parts.append(f"{len(spec.seeds)} seed{'s' if len(spec.seeds) != 1 else ''}")
    return " x ".join(parts)


def expand(spec: SweepSpec) -> list[SweepPoint]:
    """Every run of the sweep: (explicit points or one empty point) × grid × seeds.

    Names are ``p<hash>`` of the overrides, so they do not depend on the order
    of the sweep file and a resumed sweep finds its runs again.
    """
    keys = list(spec.grid)
    combos = [dict(zip(keys, vals)) for vals in itertools.product(*(spec.grid[k] for k in keys))] or [{}]
    bases = list(spec.points) or [{}]
    out = []
    seen = set()
    for b in bases:
        for c in combos:
            for seed in spec.seeds:
                ov = {**b, **c}
                if seed is not None:
                    ov = {k: (v.replace("{seed}", str(seed)) if isinstance(v, str) else v)
                          for k, v in ov.items()}
                    ov[spec.seed_key] = seed
                digest = hashlib.sha1(json.dumps(ov, sort_keys=True).encode()).hexdigest()[:10]
                name = f"p{digest}"
                if name in seen:
                    continue
                seen.add(name)
                out.append(SweepPoint(name=name, overrides=ov))
    return out


# ---------------------------------------------------------------- running

def execute(run_dir: str, runner: str, threads: int | None, attempt: int = 1) -> dict:
    """Run one point in `run_dir` (top-level so that it pickles to any worker).

    Never raises: the outcome goes to ``status.json`` and is returned.
    ``attempt`` counts the tries (a retry after a lost worker is attempt 2, ...).
    """
    import socket
    import traceback

    run_dir = Path(run_dir)
    status_path = run_dir / "status.json"
    out_dir = run_dir / "out"
    t0 = time.time()
    resume = out_dir.exists()
    write_json(status_path, {"state": "running", "started": t0, "host": socket.gethostname(),
                             "pid": os.getpid(), "resumed": resume, "attempt": attempt})
    try:
        if threads:
            import numba

            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        if runner == "protocol":
            from ftlab.sim.freeze_thaw import run_protocol

            run_protocol(run_dir / "scene.toml", out_dir, resume=resume, quiet=True)
        else:
            from ftlab.sim.pile import make_pile
            from ftlab.sim.scene import load_scene

            make_pile(load_scene(run_dir / "scene.toml"), out_dir=out_dir, resume=resume, quiet=True)
        status = {"state": "done", "wall_s": time.time() - t0, "resumed": resume, "attempt": attempt}
    except Exception as exc:  # recorded, and the sweep goes on
        status = {"state": "failed", "wall_s": time.time() - t0, "resumed": resume, "attempt": attempt,
                  "error": f"{type(exc).__name__}: {exc}".splitlines()[0],
                  "traceback": traceback.format_exc()}
    write_json(status_path, status)
    return status


def read_status(run_dir: Path) -> dict:
    """The run's ``status.json`` ({"state": "new"} when there is none yet)."""
    try:
        return json.loads((Path(run_dir) / "status.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {"state": "new"}


def _point_scene(spec: SweepSpec, point: SweepPoint) -> dict:
    scene = apply_overrides(spec.base_scene, point.overrides)
    ft = scene.get("freeze_thaw")
    if isinstance(ft, dict) and isinstance(ft.get("pile"), str) and ft["pile"] \
            and not Path(ft["pile"]).is_absolute():
        # relative to the base scene's folder, as in the base scene itself
        # (the run's scene.toml lives in OUT/runs/<name>/)
        ft["pile"] = str((spec.base.parent / ft["pile"]).resolve())
    return scene


def validate_scene(scene: dict, runner: str, where: str) -> None:
    """Load a scene dict with the simulation's own loaders (InputError naming the key)."""
    from ftlab.sim.scene import scene_from_dict

    sc = scene_from_dict(scene, where)
    if runner == "protocol":
        from ftlab.sim.freeze_thaw import FreezeThawConfig

        FreezeThawConfig.from_table(sc.freeze_thaw, where)


def prepare(spec: SweepSpec, out: str | os.PathLike) -> list[tuple[SweepPoint, Path]]:
    """Validate every run's scene, then write them (checking each against one
    already there).

    Nothing is written until every point has passed the simulation's own
    scene loaders and every existing run folder agrees with its point, so a
    refused sweep leaves the output folder as it found it.
    """
    import tomli_w

    out = Path(out)
    planned = []
    for point in expand(spec):
        run_dir = out / "runs" / point.name
        scene = _point_scene(spec, point)
        validate_scene(scene, spec.runner, f"{spec.path} (point {point.name}, overrides {point.overrides})")
        text = tomli_w.dumps(scene)
        scene_path = run_dir / "scene.toml"
        if scene_path.exists() and scene_path.read_text() != text:
            raise InputError(
                f"{scene_path}: holds a different scene than this sweep asks for "
                f"(the base scene changed?); use a new --out folder")
        planned.append((point, run_dir, text))
    runs = []
    for point, run_dir, text in planned:
        if not (run_dir / "scene.toml").exists():
            atomic_write_text(run_dir / "scene.toml", text)
        atomic_write_text(run_dir / "overrides.json", json.dumps(point.overrides, sort_keys=True) + "\n")
        runs.append((point, run_dir))
    return runs


def connect(scheduler: str):
    """A ``distributed.Client`` on `scheduler` (InputError when it cannot connect)."""
    from ftlab._optional import require

    Client = require("distributed", f"--scheduler {scheduler}").Client

    try:
        return Client(scheduler, timeout="20s")
    except OSError as exc:
        raise InputError(f"--scheduler {scheduler}: cannot connect ({exc}); start one with "
                         "'dask scheduler' or run locally with --workers") from None


def threads_per_run(n_parallel: int, requested: int | None = None) -> int:
    """numba threads for each of `n_parallel` runs sharing this machine's cores."""
    return requested or max(1, (os.cpu_count() or 1) // max(1, n_parallel))


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int | None = None,
              scheduler: str | None = None, client=None, quiet: bool = False,
              parquet: bool = False, retries: int = DEFAULT_RETRIES,
              max_points: int | None = DEFAULT_MAX_POINTS) -> pd.DataFrame:
    """Run every unfinished point of `spec` and gather the results.

    Parameters
    ----------
    workers : local worker processes (default ``os.cpu_count()``), ignored with a scheduler.
    scheduler : address of a dask.distributed scheduler; or pass an existing
        ``client`` (a ``distributed.Client``). The run folders must be on a file
        system the workers share.
    retries : how often a run whose local worker died is tried again (it
        resumes from its checkpoints); on Dask the scheduler's
        ``allowed-failures`` setting decides.
    max_points : refuse a sweep of more points than this (None: no limit).

    Returns
    -------
    The results table (also written to ``OUT/results.csv``): this sweep's
    points only, whatever else the folder holds.
    """
    from tqdm.auto import tqdm

    from ftlab.sweep.pool import Task, run_dask, run_local

    check_size(spec, max_points)
    out = Path(out)
    runs = prepare(spec, out)
    todo = [(p, d) for p, d in runs if read_status(d).get("state") != "done"]
    own_client = None
    if scheduler is not None and client is None:
        client = own_client = connect(scheduler)
    if client is not None:
        n_parallel = max(1, sum(client.nthreads().values()))
    else:
        n_parallel = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    threads = threads_per_run(n_parallel, spec.threads_per_run)
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="sweep", unit="run",
               disable=quiet, file=None)

    def on_result(task, status):
        bar.update(1)
        if status.get("state") == "failed":
            bar.write(f"{Path(task.run_dir).name}: failed: {status.get('error')}")

    def on_retry(task, exitcode):
        bar.write(f"{Path(task.run_dir).name}: worker lost (exit code {exitcode}); "
                  f"retrying (attempt {task.attempt} of {retries + 1})")

    tasks = [Task(str(d), spec.runner, threads) for _, d in todo]
    try:
        if tasks and client is not None:
            run_dask(tasks, client, on_result=on_result)
        elif tasks:
            run_local(tasks, workers=n_parallel, retries=retries, on_result=on_result, on_retry=on_retry)
    finally:
        bar.close()
        if own_client is not None:
            own_client.close()
    return gather(out, parquet=parquet, names=[p.name for p, _ in runs])


# ---------------------------------------------------------------- gathering

def _fit_columns(cycles: pd.DataFrame) -> dict:
    from ftlab.fit import fit_law

    ycol = "eta_bulk" if "eta_bulk" in cycles else "eta"
    if ycol not in cycles or len(cycles) < 4:
        return {}
    try:
        rep = fit_law(cycles["cycle"].to_numpy(float), cycles[ycol].to_numpy(float), law="mehta")
    except Exception as exc:
        return {"fit_error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
    d = rep.to_dict()
    row = {"identifiable": d.get("identifiable")}
    for name, p in d["params"].items():
        row[f"fit_{name}"] = p.get("value")
        row[f"fit_{name}_stderr"] = p.get("stderr")
    return row


def gather(out: str | os.PathLike, *, parquet: bool = False, names=None) -> pd.DataFrame:
    """Collect runs under ``OUT/runs`` into ``results.csv`` and ``cycles.csv``.

    ``names``: the run names of one sweep (default: every run folder there),
    so that a folder shared by several sweeps reports only the one asked for.
    """
    out = Path(out)
    rows, cyc = [], []
    dirs = sorted((out / "runs").glob("p*")) if names is None else [out / "runs" / n for n in sorted(names)]
    for run_dir in dirs:
        try:
            overrides = json.loads((run_dir / "overrides.json").read_text())
        except FileNotFoundError:
            continue
        st = read_status(run_dir)
        row = {"run": run_dir.name, **overrides, "status": st.get("state"),
               "wall_s": st.get("wall_s"), "error": st.get("error")}
        cpath = run_dir / "out" / "cycles.csv"
        if st.get("state") == "done" and cpath.exists():
            c = pd.read_csv(cpath)
            last = c.iloc[-1]
            for col in ("eta_bulk", "eta_height", "sigma_v"):
                if col in c:
                    row[f"{col}_0"] = float(c[col].iloc[0])
                    row[f"{col}_final"] = float(last[col])
            row["cycles"] = int(last["cycle"]) if "cycle" in c else len(c) - 1
            if "cpu_s" in c:
                # CPU seconds of the cycles (the pour or the loaded pile, cycle 0, excluded)
                row["cpu_s"] = float(c.loc[c["cycle"] > 0, "cpu_s"].sum()) if "cycle" in c \
                    else float(c["cpu_s"].iloc[1:].sum())
            if "static" in c:
                # cycles whose settle hit settle_max_steps (cycle 0, the pour, has no entry)
                flags = pd.to_numeric(c["static"], errors="coerce").iloc[1:]
                row["cycles_not_static"] = int((flags == 0).sum())
            row.update(_fit_columns(c))
            c.insert(0, "run", run_dir.name)
            cyc.append(c)
        mpath = run_dir / "out" / "manifest.json"
        if st.get("state") == "done" and mpath.exists():
            man = json.loads(mpath.read_text())
            flat = {**man, **(man.get("pile") if isinstance(man.get("pile"), dict) else {})}
            for key in ("steps", "static", "eta_height", "eta_slab", "eta_core", "contacts_per_grain",
                        "overlap_max_over_d"):
                if isinstance(flat.get(key), (int, float, bool)):
                    row[key] = flat[key]
        rows.append(row)
    table = pd.DataFrame(rows)
    atomic_write_text(out / "results.csv", table.to_csv(index=False))
    if cyc:
        atomic_write_text(out / "cycles.csv", pd.concat(cyc, ignore_index=True).to_csv(index=False))
    if parquet:
        try:
            table.to_parquet(out / "results.parquet")
        except ImportError:
            raise InputError("--parquet needs pyarrow: pip install pyarrow") from None
    return table
