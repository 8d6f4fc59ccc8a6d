"""One freeze–thaw cycle: where its time and particle-steps go, beside the LAMMPS peer.

Usage::

    python benchmarks/bench_cycle.py --scene benchmarks/scenes_dry/paper_loose.toml \\
        --pile RUN/snapshots/cycle_000.npz [--threads 1 2] [--repeats 1] \\
        [--set void_dt_factor=2 ...] [--peer] [--peer-venv /work/lmpvenv] [--json out.json]

``--pile``: a settled pile of the scene (cycle 0 of an ``ftlab sim run``, or
``ftlab sim pile SCENE --out P`` -> ``P/pile.npz``); without it the pile is
poured first (minutes).  ``--set KEY=VALUE`` changes ``[freeze_thaw]`` keys
(the levers of ``docs/speed_accuracy.md``); several ``--set`` groups can be
compared with ``--variant "KEY=V KEY=V"`` (each variant runs every thread
count, interleaved with the others, ``--repeats`` times; medians).

Per run it records, for each phase (voids = Delaunay + radii, links,
freeze ramp, hold, thaw ramp, settle, measurement): wall seconds,
particle-steps, neighbour-list builds; the cycle's process CPU seconds
(all threads; what a busy machine does not inflate) and its wall time; and
µs per particle-step in the void phase and the settle.

``--peer``: the LAMMPS peer (``shared/bench/freeze_thaw_lammps/ft.py``)
runs one cycle on the same pile, written as a LAMMPS dump, with the same
dilation and ramps (its own settle criterion, 1e-6 m g d and a 150 000-step
cap, unless ``--peer-like-ftlab`` gives it ftlab's), on 1 core and on 2
(OpenMP styles, ``-sf omp -pk omp 2``).  Its cycle time is the wall time it
reports for cycle 1; its CPU seconds are the child process's, scaled by
the share of its wall time that cycle 1 took (its set-up re-settles the
pile and measures it first).  Printed: the ratio ftlab / peer per thread
count.  The CPU model is recorded with the results.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics as stt
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PEER_DIR = HERE.parent.parent / "shared" / "bench" / "freeze_thaw_lammps"
PHASES = ("voids", "links", "freeze", "hold", "thaw", "settle", "measure")


def cpu_model() -> str:
    from ftlab.provenance import cpu_model as model  # ftlab is on the path once main() set it up

    return model()


def load1() -> float:
    return float(open("/proc/loadavg").read().split()[0])


def parse_sets(items):
    """``KEY=VALUE`` strings -> dict (values parsed as TOML scalars)."""
    import tomllib

    out = {}
    for it in items:
        k, _, v = it.partition("=")
        out[k.strip()] = tomllib.loads(f"x = {v.strip()}")["x"]
    return out


def one_cycle(st, scene, cfg, threads):
    """Run one cycle and its measurement; return the phase table."""
    import numba

    from ftlab.sim import freeze_thaw as FT

    numba.set_num_threads(threads)
    c0, t0 = time.process_time(), time.perf_counter()
    st2, info = FT.run_cycle(st, scene, cfg, threads=threads)
    t1 = time.perf_counter()
    row, _ = FT.measure(st2, scene, cfg)
    t_meas = time.perf_counter() - t1
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    ng, npart = st.n, st.n + info["n_voids"]
    t_ramp = info["t_freeze_s"] - info["t_hold_s"]
    ph = {
        "voids": (info["t_voids_s"] - info["t_links_s"], 0, 0),
        "links": (info["t_links_s"], 0, 0),
        "freeze": (t_ramp, info["steps_freeze"] * npart, info["list_builds_freeze"]),
        "hold": (info["t_hold_s"], info["steps_hold"] * npart, info["list_builds_hold"]),
        "thaw": (info["t_thaw_s"], info["steps_thaw"] * npart, info["list_builds_thaw"]),
        "settle": (info["t_settle_s"], info["settle_steps"] * ng, info["list_builds_settle"]),
        "measure": (t_meas, 0, 0),
    }
    void_s = info["t_freeze_s"] + info["t_thaw_s"]
    return {
        "threads": threads, "cycle_s": wall, "cpu_s": cpu, "load1": load1(),
        "phases": {k: {"s": v[0], "particle_steps": int(v[1]), "list_builds": int(v[2])}
                   for k, v in ph.items()},
        "n_grains": ng, "n_voids": info["n_voids"], "n_links": info["n_links"],
        "steps_void": info["steps_void"], "settle_steps": info["settle_steps"],
        "settle_stop": info["settle_stop"],
        "us_per_particle_step_void": 1e6 * void_s / max(1, info["steps_void"] * npart),
        "us_per_particle_step_settle": 1e6 * info["t_settle_s"] / max(1, info["settle_steps"] * ng),
        "eta_bulk_after": row["eta_bulk"], "eta_core_after": row["eta_core"],
        "rise_mm": info["rise_mm"], "overlap_hold_d": info["overlap_hold_d"],
    }


def write_dump(path, st):
    """The grains of ``st`` as a LAMMPS text dump (the columns ft.py reads)."""
    n = st.n
    lo, hi = st.pos.min(0) - 1e-3, st.pos.max(0) + 1e-3
    cols = np.column_stack([st.id, st.pos, st.radius, st.vel, st.omega])
    with open(path, "w") as f:
        f.write(f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS ff ff ff\n")
        for a, b in zip(lo, hi):
            f.write(f"{a:.10g} {b:.10g}\n")
        f.write("ITEM: ATOMS id x y z radius vx vy vz omegax omegay omegaz\n")
        np.savetxt(f, cols, fmt=["%d"] + ["%.17g"] * 10)


PEER_WRAP = """
import sys, lammps
_N = sys.argv.pop(1)  # the core count, before ft.py parses its own arguments
_L = lammps.lammps
def patched(*a, cmdargs=None, **kw):
    return _L(*a, cmdargs=(cmdargs or []) + ["-sf", "omp", "-pk", "omp", _N], **kw)
lammps.lammps = patched
sys.path.insert(0, {dir!r})
import ft
ft.main()
"""


def peer_cycle(dump, work, scene, cfg, cores, venv, like_ftlab):
    """One cycle of the LAMMPS peer on ``dump``; returns its figures."""
    import csv

    out = Path(work) / f"peer_{cores}"
    if cfg.void_growth == "pore":
        sys.exit("bench_cycle.py --peer: void_growth = 'pore' sets the growth per cycle from the pile; "
                 "the peer takes one fixed factor: use void_growth 'dilation' or 'water'")
    from ftlab.sim.freeze_thaw import ice_dilation

    F = ice_dilation(cfg, 1.0)  # 'dilation': the scene's factor; 'water': (1 + alpha)^(1/3)
    if cfg.void_radius_fraction != 1.0:
        print(f"bench_cycle.py: note: the peer inserts its voids at the full pore size; this scene's "
              f"void_radius_fraction = {cfg.void_radius_fraction:g} is not passed on", file=sys.stderr)
    args = ["--dump", str(dump), "--out", str(out), "--cycles", "1",
            "--D", repr(2 * scene.tube_radius), "--f", repr(F),
            "--nup", str(cfg.freeze_steps), "--nhold", str(cfg.hold_steps),
            "--ndown", str(cfg.thaw_steps), "--tau-drag", repr(cfg.drag_time),
            "--dtdiv", repr(1.0 / scene.time.dt_fraction), "--mu", repr(scene.contact.friction),
            "--mvoid", repr(cfg.void_mass_floor)]
    if like_ftlab:
        args += ["--kecrit", repr(cfg.settle_ke), "--settle-cap", str(cfg.settle_max_steps)]
    env = dict(os.environ, OMP_NUM_THREADS=str(cores), LD_LIBRARY_PATH=str(Path(venv) / "lib"))
    py = str(Path(venv) / "bin" / "python")
    if cores == 1:
        cmd = [py, str(PEER_DIR / "ft.py")] + args
    else:
        cmd = [py, "-c", PEER_WRAP.format(dir=str(PEER_DIR)), str(cores)] + args
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=str(PEER_DIR), env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    rows = list(csv.DictReader(open(out / "cycles.csv")))
    c1 = rows[1]
    t_cyc = float(c1["t_cycle_s"])
    return {"cores": cores, "cycle_s": t_cyc, "cpu_s": cpu * t_cyc / wall, "process_wall_s": wall,
            "process_cpu_s": cpu, "void_s": float(c1["t_void_s"]), "settle_s": float(c1["t_settle_s"]),
            "measure_s": float(c1["t_measure_s"]), "settle_steps": int(float(c1["settle_steps"])),
            "eta_vor_before": float(rows[0]["eta_vor"]), "eta_vor_after": float(c1["eta_vor"]),
            "load1": load1()}


def bench(a):
    import numba

    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.scene import load_scene

    scene = load_scene(a.scene)
    cfg = scene.freeze_thaw  # the scene's [freeze_thaw], validated (FreezeThawConfig)
    table0 = {k: v for k, v in cfg.to_dict().items() if v is not None}  # None = inherit: left out
    if a.pile:
        st, _ = load_snapshot(a.pile)
        st = st.select(st.kind == 0)
    else:
        from ftlab.sim.pile import make_pile

        st = make_pile(scene, quiet=True)
    base = parse_sets(a.set)
    variants = {"base" if not base else " ".join(a.set): base}
    for v in a.variant:
        variants[v] = {**base, **parse_sets(v.split())}
    cfgs = {name: FT.FreezeThawConfig.from_table({**table0, **kv}, str(a.scene))
            for name, kv in variants.items()}
    out = {"scene": str(a.scene), "pile": str(a.pile), "n_grains": int(st.n), "cpu": cpu_model(),
           "host_cpus": os.cpu_count(), "variants": {k: dict(v) for k, v in variants.items()},
           "runs": [], "peer": []}
    # warm-up (compiles): a short cycle with a small dilation
    numba.set_num_threads(1)
    warm = replace(cfg, dilation=1.0 + 0.1 * (cfg.dilation - 1.0), freeze_steps=100, hold_steps=0,
                   thaw_steps=100, settle_max_steps=cfg.settle_chunk)
    if not a.only_peer:
        FT.run_cycle(st, scene, warm, threads=1)
        FT.measure(st, scene, cfg)
    for rep in range(0 if a.only_peer else a.repeats):
        for t in a.threads:
            for name, c in cfgs.items():
                r = one_cycle(st, scene, c, t)
                r.update(variant=name, repeat=rep)
                out["runs"].append(r)
                print(json.dumps({k: v for k, v in r.items() if k != "phases"}), file=sys.stderr,
                      flush=True)
    if a.peer:
        work = Path(a.work)
        work.mkdir(parents=True, exist_ok=True)
        dump = work / "start.dump"
        write_dump(dump, st)
        for cores in a.threads:
            p = peer_cycle(dump.resolve(), work.resolve(), scene, cfg, cores, a.peer_venv,
                           a.peer_like_ftlab)
            out["peer"].append(p)
            print(json.dumps(p), file=sys.stderr, flush=True)
    return out


def table(res) -> str:
    """Markdown: per variant and thread count, the median of each phase."""
    L = [f"CPU: {res['cpu']}; {res['n_grains']} grains",
         "", "| variant | threads | " + " | ".join(PHASES) + " | cycle wall s | cycle CPU s | "
         "particle-steps void / settle (M) | list builds void / settle | µs/p-step void / settle | "
         "settle stop | η_bulk after |",
         "|---" * (len(PHASES) + 10) + "|"]
    groups = {}
    for r in res["runs"]:
        groups.setdefault((r["variant"], r["threads"]), []).append(r)
    for (v, t), rs in groups.items():
        med = {p: stt.median(r["phases"][p]["s"] for r in rs) for p in PHASES}
        r = rs[0]
        ps = r["phases"]
        pv = sum(ps[p]["particle_steps"] for p in ("freeze", "hold", "thaw"))
        bv = sum(ps[p]["list_builds"] for p in ("freeze", "hold", "thaw"))
        L.append(f"| {v} | {t} | " + " | ".join(f"{med[p]:.2f}" for p in PHASES)
                 + f" | {stt.median(x['cycle_s'] for x in rs):.1f} | {stt.median(x['cpu_s'] for x in rs):.1f}"
                 f" | {pv / 1e6:.0f} / {ps['settle']['particle_steps'] / 1e6:.0f} | {bv} / "
                 f"{ps['settle']['list_builds']} | {r['us_per_particle_step_void']:.3f} / "
                 f"{r['us_per_particle_step_settle']:.3f} | {r['settle_stop']} | "
                 + ", ".join(f"{x['eta_bulk_after']:.4f}" for x in rs) + " |")
    for p in res["peer"]:
        L.append(f"| LAMMPS peer | {p['cores']} | void phase {p['void_s']:.1f} s, settle {p['settle_s']:.1f} s "
                 f"({p['settle_steps']} steps), measure {p['measure_s']:.1f} s | | | | | | | | "
                 f"{p['cycle_s']:.1f} | {p['cpu_s']:.1f} | | | | | {p['eta_vor_after']:.4f} (η_vor) |")
    for p in res["peer"]:
        for (v, t), rs in groups.items():
            if t == p["cores"]:
                c = stt.median(x["cycle_s"] for x in rs)
                L.append(f"\nratio ftlab ({v}) / peer, {t} core(s): wall {c / p['cycle_s']:.3f}, "
                         f"CPU {stt.median(x['cpu_s'] for x in rs) / p['cpu_s']:.3f}")
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    # the dry paper scene (shipped until the seventh session of 2026-12-24): the peer has no water, and every
    # recorded side-by-side ran it; the shipped scene settles in water (+13 % per cycle, docs/freeze_thaw.md)
    ap.add_argument("--scene", default="benchmarks/scenes_dry/paper_loose.toml")
    ap.add_argument("--pile", default=None, help="settled pile snapshot (.npz) of the scene")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], help="[freeze_thaw] KEY=VALUE for every run")
    ap.add_argument("--variant", action="append", default=[],
                    help='"KEY=V KEY=V": one more setting, run beside the base one')
    ap.add_argument("--peer", action="store_true", help="also run the LAMMPS peer's cycle")
    ap.add_argument("--only-peer", action="store_true", help="run the peer only (e.g. beside another run)")
    ap.add_argument("--peer-venv", default="/work/lmpvenv")
    ap.add_argument("--peer-like-ftlab", action="store_true",
                    help="give the peer ftlab's settle criterion (settle_ke, settle_max_steps)")
    ap.add_argument("--work", default="/tmp/bench_cycle", help="folder for the peer's files")
    ap.add_argument("--json", default=None, help="write the results here")
    a = ap.parse_args(argv)
    res = bench(a)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    print(table(res))


if __name__ == "__main__":
    main()
