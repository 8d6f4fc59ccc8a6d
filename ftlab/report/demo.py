"""``ftlab demo``: the whole chain on the shipped sample data, resumable.

Stages (each writes under ``DIR`` only, and leaves a marker
``DIR/.stages/NAME.json`` holding the checksum of its inputs and of its
outputs):

1. ``render-loose``, ``render-dense``: frame series of the back-lit tube
   rendered (``ftlab.imaging.synth.render_series``) from the paper's
   experimental Mehta fits (loose 0.592, 0.019, 3.5; dense 0.596, -0.021,
   3.4) over 20 cycles, from a recorded seed, with temperature logs;
2. ``heights-*``: frames -> interface heights (``ftlab.imaging.process_frames``);
3. ``eta-*``: heights -> eta(n) (``ftlab.imaging.cycles_from_heights``);
4. ``sim-loose``, ``sim-dense``: the quick DEM scenes
   (``ftlab.sim.freeze_thaw.run_protocol``), with Voronoi cells per cycle;
5. ``report``: fits and the comparison report (``build_report``), with the
   parameters recovered from pixels beside the ones rendered.

Run again with the same ``DIR``: a stage whose marker matches its inputs and
whose outputs are intact is reused; a stage interrupted half-way is redone
(the simulation resumes from its checkpoint). A ``DIR`` made by other
settings, or holding anything that is not a demo, is refused.
"""
from __future__ import annotations

import hashlib
import json
import math
import shutil
import sys
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import ftlab
from ftlab.errors import FtlabError, InputError
from ftlab.provenance import atomic_write_text, sha256, versions, write_json
from ftlab.reference import MEHTA_FITS
from ftlab.resources import scene_path

SEED = 20130601  # the recorded seed of the sample frame series

#: The two sample series: name -> Mehta parameters rendered (paper, experiment).
SERIES = {
    start: {p: MEHTA_FITS[("experiment", start)][p][0] for p in ("eta_inf", "delta_eta", "tau")}
    for start in ("loose", "dense")
}


@dataclass(frozen=True)
class DemoConfig:
    """What the demo runs. Frozen; recorded in ``DIR/demo.json``.

    cycles : freeze-thaw cycles rendered per sample series (cycle 0 = initial).
    frames_per_cycle : frames rendered per cycle.
    seed : seed of the rendering (series i uses seed + i).
    render : extra keyword arguments of ``render_series`` (e.g. frame size).
    scenes : simulation scenes, start -> shipped scene (``scenes/NAME.toml``, package data).
    scene_overrides : TOML keys set on each scene before it runs
        (``{"table.key": value}``), e.g. fewer cycles in ``--quick``.
    """

    cycles: int = 20
    frames_per_cycle: int = 24
    seed: int = SEED
    render: dict = field(default_factory=dict)
    scenes: dict = field(default_factory=lambda: {"loose": "scenes/quick_loose.toml",
                                                  "dense": "scenes/quick_dense.toml"})
    scene_overrides: dict = field(default_factory=dict)


def config_for(quick: bool = False, reduced: bool = False) -> DemoConfig:
    """The demo's settings: default (~10 min), ``quick``, or ``reduced`` (tests)."""
    if reduced:
        return DemoConfig(cycles=6, frames_per_cycle=6, render=dict(REDUCED_RENDER),
                          scenes={"loose": TINY + "1", "dense": TINY + "2"})
    if quick:
        return DemoConfig(frames_per_cycle=8, render=dict(QUICK_RENDER), scene_overrides=dict(QUICK_SCENE))
    return DemoConfig(frames_per_cycle=12, render=dict(RENDER))


# Settings of the default, quick and reduced runs (keys of render_series and of the scene TOML).
# Frames: 640x512 px (0.05 mm/px, a bead is 10 px): a quarter of the shipped
# real-size frames' pixels, so that 2 x 20 cycles render and process in minutes.
RENDER = {"image_size": (640, 512)}
QUICK_RENDER = {"image_size": (480, 384)}
REDUCED_RENDER = {"image_size": (320, 256)}
QUICK_SCENE: dict = {"freeze_thaw.cycles": 6}
#: the reduced setting (tests): a tiny scene written by the demo itself, three
#: short cycles on a pile built geometrically (a pour costs ~1e5 DEM steps)
TINY = "tiny:"
TINY_SCENE = """name = "{name}"
seed = {seed}
[container]
kind = "cylinder"
diameter = {tube}
[grains]
count = {n}
diameter = {d}
[freeze_thaw]
pile = "{pile}"
cycles = 3
freeze_steps = 1000
hold_steps = 100
thaw_steps = 800
settle_chunk = 1000
settle_ke = 1e-3
settle_max_steps = 2000
bulk_margin = 0.5
"""


def tiny_pile(path: Path, seed: int, d: float = 1e-3, tube: float = 5e-3, layers: int = 6) -> int:
    """Write a small pile snapshot, built geometrically: triangular layers of
    touching grains (diameter ``d`` m) in a tube of diameter ``tube`` m, each
    layer in the hollows of the one below (pitch d sqrt(2/3)), 3 % apart and
    jittered by 0.5 % so that the Delaunay tessellation is not degenerate.
    Returns the number of grains."""
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    rng = np.random.default_rng(seed)
    a = 1.03 * d
    rmax = tube / 2 - 0.52 * d
    pts = []
    for layer in range(layers):
        off = (0.0, 0.0) if layer % 2 == 0 else (a / 2, a / (2 * math.sqrt(3)))
        z = 0.51 * d + layer * a * math.sqrt(2 / 3)
        for i in range(-8, 9):
            for j in range(-8, 9):
                x, y = off[0] + a * (i + 0.5 * j), off[1] + a * math.sqrt(3) / 2 * j
                if math.hypot(x, y) < rmax:
                    pts.append((x, y, z))
    pos = np.array(pts) + rng.normal(0.0, 0.005 * d, (len(pts), 3))
    save_snapshot(path, State.spheres(pos, d / 2, 2500.0, seed=seed))
    return len(pos)


def _tiny_scene(dst: Path, name: str, seed: int) -> Path:
    pile = dst.with_name(f"{name}_pile.npz")
    if dst.is_file() and pile.is_file():  # written by an earlier run of this demo folder
        return dst
    n = tiny_pile(pile, seed)
    atomic_write_text(dst, TINY_SCENE.format(name=name, seed=seed, tube=5e-3, n=n, d=1e-3, pile=pile.resolve()))
    return dst


# --------------------------------------------------------------------------- stage machinery
def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _files_digest(paths: list[Path], root: Path) -> dict:
    return {str(p.relative_to(root)): sha256(p) for p in sorted(paths)}


def _tree(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return [p for p in path.rglob("*") if p.is_file() and ".stages" not in p.parts]


class _Demo:
    def __init__(self, out: Path, cfg: DemoConfig, quiet: bool, n_stages: int):
        self.out, self.cfg, self.quiet = out, cfg, quiet
        self.n_stages, self.i = n_stages, 0
        self.log: list[dict] = []

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def stage(self, name: str, inputs: dict, outputs: list[Path], fn) -> dict:
        """Run ``fn()`` unless a marker says it ran with these inputs and its
        outputs are intact; returns the outputs' checksums."""
        self.i += 1
        marker = self.out / ".stages" / f"{name}.json"
        key = _digest(inputs)
        head = f"[{self.i}/{self.n_stages}] {name}"
        if marker.is_file():
            m = json.loads(marker.read_text())
            if m.get("key") != key:
                old = m.get("inputs", {})
                diff = sorted(k for k in set(old) | set(inputs) if _digest(old.get(k)) != _digest(inputs.get(k)))
                raise InputError(
                    f"{self.out}: stage {name!r} there was made from other inputs (differing: {', '.join(diff)}; "
                    f"{marker}); this demo would overwrite a different run: choose another --out, or delete that folder")
            present = all((self.out / rel).is_file() for rel in m["outputs"])
            if present and all(sha256(self.out / rel) == h for rel, h in m["outputs"].items()):
                self.say(f"{head}: reused (finished {m['finished_utc']})")
                self.log.append({"stage": name, "reused": True, "wall_s": m["wall_s"]})
                return m["outputs"]
            self.say(f"{head}: its outputs changed since it finished; running it again")
            marker.unlink()
        self.say(f"{head} ...")
        t0 = time.perf_counter()
        fn()
        wall = time.perf_counter() - t0
        files = [p for o in outputs for p in _tree(o)]
        if not files:
            raise FtlabError(f"demo stage {name!r} wrote none of its outputs "
                             f"({', '.join(str(o) for o in outputs)})")
        digests = _files_digest(files, self.out)
        write_json(marker, {"stage": name, "key": key, "inputs": inputs, "outputs": digests,
                            "wall_s": round(wall, 2), "ftlab": ftlab.__version__,
                            "finished_utc": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())})
        self.say(f"{head}: done in {wall:.1f} s")
        self.log.append({"stage": name, "reused": False, "wall_s": round(wall, 2)})
        return digests


def _guard(out: Path, cfg: DemoConfig) -> None:
    """Refuse a DIR that holds something else than this demo's run."""
    record = {"demo": asdict(cfg)}
    meta = out / "demo.json"
    if meta.is_file():
        old = json.loads(meta.read_text())
        if old.get("config") != json.loads(json.dumps(record["demo"])):
            raise InputError(
                f"{out}: holds a demo run with other settings ({meta}: {old.get('mode', '?')}); "
                "choose another --out, or delete that folder")
        return
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(f"{out}: exists and is not a demo folder (no demo.json); choose another --out")


# --------------------------------------------------------------------------- the stages
def mehta_eta(params: dict, cycles: int) -> np.ndarray:
    """eta(n) = eta_inf - delta_eta exp(-n/tau) for n = 0..cycles (the rendered truth)."""
    n = np.arange(cycles + 1, dtype=float)
    return params["eta_inf"] - params["delta_eta"] * np.exp(-n / params["tau"])


def _scene_with(src: Path, overrides: dict) -> str:
    """A scene TOML's text with ``{"table.key": value}`` overrides set."""
    import tomli_w

    scene = tomllib.loads(src.read_text())
    ft = scene.get("freeze_thaw") or {}
    if ft.get("pile") and not Path(ft["pile"]).is_absolute() and overrides.get("freeze_thaw.pile") is None:
        ft["pile"] = str((src.parent / ft["pile"]).resolve())  # relative to the scene file it came from
    for dotted, value in overrides.items():
        *tables, key = dotted.split(".")
        d = scene
        for t in tables:
            d = d.setdefault(t, {})
        d[key] = value
    return tomli_w.dumps(scene)


def _read_calibration(folder: Path) -> dict:
    p = folder / "calibration.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def _voronoi_from_snapshots(run: Path) -> None:
    """Voronoi cells of the first and last snapshot of a run, where the
    simulation did not write them (``ftlab voronoi`` on each)."""
    import re

    from ftlab import structure as st

    snaps = {int(m.group(1)): p for p in sorted((run / "snapshots").glob("cycle_*.npz"))
             if (m := re.match(r"cycle_(\d+)\.npz$", p.name))}
    if not snaps:
        raise FtlabError(f"{run}: neither voronoi/cells_NNN.csv nor snapshots/cycle_NNN.npz; "
                         "the demo needs the packing of the first and last cycle")
    from ftlab.report.inputs import scene_bulk_margin

    scene = tomllib.loads((run / "scene.toml").read_text()) if (run / "scene.toml").is_file() else None
    margin = scene_bulk_margin(scene)  # the run's own margin, as its cycles.csv used
    for c in sorted({min(snaps), max(snaps)}):
        pk = st.read_packing(snaps[c])
        cells, _ = st.analyze(pk.positions, pk.radii, pk.container, ids=pk.ids, bulk_margin=margin)
        atomic_write_text(run / "voronoi" / f"cells_{c:03d}.csv", cells.to_csv(index=False))


def run_demo(out, *, quick: bool = False, quiet: bool = False, reduced: bool = False,
             config: DemoConfig | None = None) -> dict:
    """Run the demo chain into ``out``; see the module docstring.

    Parameters
    ----------
    out : path
        The demo folder (created). Reused when it holds this demo's run.
    quick : bool
        Fewer frames per cycle and fewer simulated cycles.
    quiet : bool
        No progress output.
    reduced : bool
        The tests' setting: few cycles, tiny frames, a tiny scene.
    config : DemoConfig, optional
        Explicit settings (overrides quick/reduced).

    Returns
    -------
    dict
        ``html`` (path of the report), ``stages`` (name, reused, wall_s),
        ``fits`` (label -> fit JSON), ``rendered`` (start -> parameters).
    """
    out = Path(out)
    cfg = config or config_for(quick=quick, reduced=reduced)
    mode = "reduced" if reduced else ("quick" if quick else "default")
    _guard(out, cfg)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "demo.json", {"ftlab": ftlab.__version__, "mode": mode, "config": asdict(cfg),
                                   "versions": versions()})
    starts = list(SERIES)
    sims = list(cfg.scenes)
    D = _Demo(out, cfg, quiet, n_stages=3 * len(starts) + len(sims) + 1)
    t_all = time.perf_counter()

    # -- experiment: render -> heights -> eta
    exp_inputs = []
    for i, start in enumerate(starts):
        folder = out / "experiment" / start
        frames = folder / "frames"
        params = SERIES[start]
        eta_true = mehta_eta(params, cfg.cycles)
        r_in = {"params": params, "cycles": cfg.cycles, "frames_per_cycle": cfg.frames_per_cycle,
                "seed": cfg.seed + i, "render": cfg.render}

        def render(frames=frames, eta_true=eta_true, seed=cfg.seed + i):
            from ftlab.imaging import synth

            if frames.exists():
                shutil.rmtree(frames)  # our own half-finished stage (no marker)
            synth.render_series(frames, eta_true, frames_per_cycle=cfg.frames_per_cycle, seed=seed,
                                progress=not quiet, **cfg.render)

        r_out = D.stage(f"render-{start}", r_in, [frames], render)

        heights = folder / "heights.csv"

        def process(frames=frames, heights=heights):
            from ftlab import imaging

            cal = _read_calibration(frames)
            times = frames / "times.csv"
            temp = frames / "temperature.csv"
            df = imaging.process_frames(
                frames, times=times if times.is_file() else None,
                temperature=temp if temp.is_file() else None,
                mm_per_px=cal.get("mm_per_px"),
                tube_outer_mm=None if cal.get("mm_per_px") else cal.get("tube_outer_mm"),
                progress=not quiet)
            atomic_write_text(heights, df.to_csv(index=False))
            # the tube geometry and calibration, as `ftlab images process` writes them
            write_json(heights.with_suffix(".json"), json.loads(json.dumps(dict(df.attrs), default=str)))

        h_out = D.stage(f"heights-{start}", {"frames": _digest(r_out)}, [heights], process)

        eta_csv = folder / "eta.csv"

        def cycles(heights=heights, eta_csv=eta_csv, frames=frames):
            import pandas as pd

            from ftlab import imaging

            cal = _read_calibration(frames)
            # as in the lab: eta from the weighed grain mass and the initial bed height
            df = imaging.cycles_from_heights(pd.read_csv(heights), grain_mass_g=cal["grain_mass_g"],
                                             h0_mm=cal["h0_mm"], tube_inner_mm=cal["tube_inner_mm"])
            atomic_write_text(eta_csv, df.to_csv(index=False))

        D.stage(f"eta-{start}", {"heights": _digest(h_out)}, [eta_csv], cycles)
        exp_inputs.append({"start": start, "eta": eta_csv, "heights": heights, "frames": frames,
                           "temperature": frames / "temperature.csv", "rendered": params})

    # -- simulation: quick scenes -> cycles, Voronoi
    run_dirs = []
    for start in sims:
        scene = out / "scenes" / f"{start}.toml"
        if cfg.scenes[start].startswith(TINY):
            _tiny_scene(scene, f"tiny_{start}", int(cfg.scenes[start][len(TINY):]))
            text = scene.read_text()
        else:
            src = scene_path(cfg.scenes[start])  # package data: a checkout or an installed wheel
            text = _scene_with(src, cfg.scene_overrides)
        run = out / "simulation" / start

        def simulate(scene=scene, run=run, text=text):
            from ftlab.sim import freeze_thaw as ft

            atomic_write_text(scene, text)  # written only here: a refused stage leaves DIR as it was
            rc = ft.run_protocol(scene, run, resume=run.exists(), quiet=quiet)
            if rc:
                D.say(f"  note: {run.name}: some cycles stopped settling at settle_max_steps "
                      "(flagged in cycles.csv, column static)")
            if not any((run / "voronoi").glob("cells_*.csv")):
                _voronoi_from_snapshots(run)

        D.stage(f"sim-{start}", {"scene": hashlib.sha256(text.encode()).hexdigest()},
                [run / "cycles.csv", run / "manifest.json", run / "scene.toml", run / "voronoi"], simulate)
        run_dirs.append(run)

    # -- the report
    rep_dir = out / "report"
    result: dict = {}

    def report():
        from ftlab.report.build import ExperimentInput, SimulationInput, build_report

        exps = [ExperimentInput(e["eta"], heights=e["heights"], frames=e["frames"],
                                temperature=e["temperature"] if e["temperature"].is_file() else None,
                                rendered=e["rendered"]) for e in exp_inputs]
        result.update(build_report(exps, [SimulationInput(r) for r in run_dirs], rep_dir,
                                   paper_reference=True, force=True,
                                   title="ftlab demo: freeze–thaw compaction, experiment and simulation"))

    rep_in = {"inputs": [_digest(_files_digest(_tree(p), out)) for p in
                         [*(e["eta"] for e in exp_inputs), *(e["heights"] for e in exp_inputs), *run_dirs]]}
    D.stage("report", rep_in, [rep_dir], report)
    if not result:  # reused: read what the report recorded
        result = json.loads((rep_dir / "report.json").read_text())
    wall = time.perf_counter() - t_all
    for e in exp_inputs:  # closing the loop, in one line per series
        fit = next((v for k, v in (result.get("fits") or {}).items() if k.startswith(e["start"])), None)
        if fit:
            got = ", ".join(f"{p} {fit['params'][p]['value']:.4g} (rendered {e['rendered'][p]:.4g})"
                            for p in ("eta_inf", "delta_eta", "tau") if fit["params"].get(p, {}).get("value") is not None)
            D.say(f"  experiment {e['start']}: recovered from the frames: {got}")
    D.say(f"demo finished in {wall:.0f} s: {rep_dir / 'report.html'}")
    write_json(out / "demo.json", {"ftlab": ftlab.__version__, "mode": mode, "config": asdict(cfg),
                                   "versions": versions(), "stages": D.log, "wall_s": round(wall, 1)})
    return {"html": rep_dir / "report.html", "stages": D.log, "fits": result.get("fits", {}),
            "rendered": {s: SERIES[s] for s in starts}, "wall_s": wall}
