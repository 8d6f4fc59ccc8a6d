"""Run an ensemble: every realisation of every scene pours its own pile and
runs the freeze-thaw protocol, on the sweep machinery (local worker
processes or a dask.distributed cluster), then the tables and figures.

Finished realisations are skipped, interrupted ones resume from their own
checkpoints (``ftlab sim run --resume``: the pour and the cycles), failed
ones are recorded in ``summary.json`` and tried again by the next call, and
a lost worker costs only the realisation it held (``ftlab.sweep.pool``).
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from ftlab.ensemble import folder as F
from ftlab.ensemble.tables import write_tables
from ftlab.sweep.pool import DEFAULT_RETRIES, Task, run_dask, run_local
from ftlab.sweep.sweep import connect, read_status, threads_per_run


class Progress:
    """One bar for the whole ensemble: cycles done (cycle 0, the pour, counts as
    one), realisations done, CPU hours of the finished cycles and an estimate of
    what is left (CPU per finished cycle x cycles left; pours cost more than a cycle,
    so early estimates run low).

    It reads the realisations' ``cycles.csv`` (their ``cpu_s``), so it works
    the same for local and remote workers on a shared file system.
    """

    def __init__(self, runs, quiet: bool):
        from tqdm.auto import tqdm

        self.runs = runs  # (scene, index, seed, run folder)
        self.total = sum(s.cycles + 1 for s, *_ in runs)
        # a resumed ensemble starts the bar at what is already done, so its rate and wall-time estimate are
        # this session's, not the resumed cycles counted as done in the first second
        done_before = self._scan()[0]
        self.bar = tqdm(total=self.total, initial=done_before, desc="ensemble", unit="cycle", disable=quiet)
        self.last = 0.0
        self.update(force=True)

    def _scan(self):
        import csv

        cycles = cpu = 0.0
        done = 0
        for s, _, _, rd in self.runs:
            p = Path(rd) / "out" / "cycles.csv"
            try:
                with open(p, newline="") as f:
                    rows = [r for r in csv.DictReader(f) if int(float(r["cycle"])) <= s.cycles]
            except (FileNotFoundError, KeyError, ValueError):
                rows = []
            cycles += len(rows)
            for r in rows:
                try:
                    cpu += float(r.get("cpu_s") or 0.0)
                except ValueError:
                    pass
            done += len(rows) == s.cycles + 1
        return int(cycles), cpu, done

    def update(self, force: bool = False):
        if not force and time.monotonic() - self.last < 5.0:
            return
        self.last = time.monotonic()
        cycles, cpu, done = self._scan()
        self.bar.n = cycles
        left = (f"~{(self.total - cycles) * cpu / cycles / 3600:.2f} CPU h left" if cycles
                else "CPU h left: after the first cycle")
        self.bar.set_postfix_str(f"{done}/{len(self.runs)} realisations, {cpu / 3600:.2f} CPU h, {left}",
                                 refresh=True)

    def write(self, msg: str):
        self.bar.write(msg)

    def close(self):
        self.update(force=True)
        self.bar.close()


def run_ensemble(scene_paths, out, realisations: int, *, cycles: int | None = None,
                 workers: int | None = None, scheduler: str | None = None, client=None,
                 resume: bool = False, quiet: bool = False, retries: int = DEFAULT_RETRIES,
                 n_boot: int = 400, overrides: dict | None = None, piles_from=None) -> dict:
    """Run (or continue) an ensemble and write its tables.

    Parameters
    ----------
    scene_paths : list of path
        Freeze-thaw scenes (TOML with a ``[freeze_thaw]`` table), each with a
        distinct ``name``; the scenes given together are tested for one common η∞.
    out : path
        The ensemble folder (new, empty, or with ``resume`` one of the same scenes).
    realisations : int
        Realisations per scene (>= 2); each pours its own pile (seeds: ``ftlab.ensemble.folder``).
    cycles : int, optional
        Freeze-thaw cycles per realisation (default: each scene's own ``cycles``).
    workers, scheduler, client :
        Local worker processes (default: CPU count), or a dask.distributed
        scheduler address, or a ``distributed.Client``.
    resume : bool
        Continue the ensemble in `out` (finished realisations are skipped;
        more realisations or cycles extend it).
    retries : int
        Retries of a realisation whose local worker died.
    n_boot : int
        Bootstrap replicates of the η∞ intervals.
    overrides : dict, optional
        {dotted key: value} set on every scene (``--set``), e.g.
        ``{"contact.rolling_friction": 0.02}``; part of what identifies the
        ensemble, so a resume must repeat them.
    piles_from : path, optional
        An ensemble folder whose realisations' start piles this one cycles
        (realisation i of scene S from realisation i of the scene named S
        there) instead of pouring its own: settings compared from the same
        starts, paired, without the pours' cost. A resume must repeat it.

    Returns
    -------
    dict : the summary (also ``out/summary.json``).
    """
    if not isinstance(n_boot, int) or n_boot < 50:
        from ftlab.errors import InputError

        raise InputError(f"--bootstrap {n_boot}: use at least 50 replicates (the default is 400)")
    scenes = [F.load_scene_for_ensemble(p, cycles, overrides) for p in scene_paths]
    runs = F.prepare(out, scenes, realisations, resume, piles_from)
    # realisation-major: with fewer workers than runs, every scene gains
    # realisations at the same rate, so a stopped ensemble stays balanced
    todo = sorted((r for r in runs if not F.is_complete(r[3], r[0].cycles)), key=lambda r: r[1])
    own = None
    if scheduler is not None and client is None:
        client = own = connect(scheduler)
    n_parallel = (max(1, sum(client.nthreads().values())) if client is not None
                  else max(1, min(workers or os.cpu_count() or 1, len(todo) or 1)))
    threads = threads_per_run(n_parallel)
    bar = Progress(runs, quiet)
    c0 = time.process_time()
    t0 = time.time()

    def on_result(task, status):
        if status.get("state") == "failed":
            bar.write(f"{task.run_dir}: failed: {status.get('error')}")
        bar.update(force=True)

    def on_retry(task, exitcode):
        bar.write(f"{task.run_dir}: worker lost (exit code {exitcode}); resuming it, "
                  f"attempt {task.attempt} of {retries + 1}")

    tasks = [Task(str(rd), "protocol", threads) for *_, rd in todo]
    try:
        if tasks and client is not None:
            run_dask(tasks, client, on_result=on_result, on_tick=bar.update)
        elif tasks:
            run_local(tasks, workers=n_parallel, retries=retries, on_result=on_result,
                      on_retry=on_retry, on_tick=bar.update)
    finally:
        bar.close()
        if own is not None:
            own.close()
    complete, failures = [], []
    for s, i, seed, rd in runs:
        if F.is_complete(rd, s.cycles):
            complete.append((s.name, i, seed, rd, s.cycles))
        else:
            st = read_status(rd)
            failures.append({"scene": s.name, "realisation": i, "seed": seed, "state": st.get("state"),
                             "error": st.get("error", "did not finish")})
    where = "dask " + str(scheduler or "client") if client is not None else f"{n_parallel} local worker(s)"
    extra = {"piles_from": str(Path(piles_from).resolve()) if piles_from is not None else None,
             "workers": where, "threads_per_run_unless_scene_sets": threads, "retries": retries,
             "this_call": {"wall_s": time.time() - t0, "driver_cpu_s": time.process_time() - c0,
                           "realisations_run": len(tasks)}}
    summary = write_tables(out, complete, n_boot=n_boot, failures=failures, extra=extra)
    from ftlab.ensemble.figures import write_figures

    write_figures(out)
    return summary
