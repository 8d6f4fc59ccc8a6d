"""Wall time of one freeze–thaw cycle, on 1 and 2 cores, and where it goes.

Usage::

    .venv/bin/python benchmarks/bench_cycle.py --scene scenes/paper_loose.toml \\
        --pile RUN/snapshots/cycle_000.npz [--threads 1 2] [--json out.json]

``--pile``: a settled pile of the scene (e.g. cycle 0 of an ``ftlab sim run``,
or ``ftlab sim pile SCENE --out P`` -> ``P/pile.npz``); without it the pile is
poured first (minutes).  Each thread count runs the same cycle from the same
pile (a warm-up cycle with 1 thread compiles the kernels first; its time is
not counted).  Reported per thread count:

* ``voids``: Delaunay + void radii + links (``find_voids``) and insertion,
* ``freeze``, ``thaw``: the void phase (grains + voids + links, drag),
* ``settle``: grains only until static,
* ``measure``: Voronoi cells (``ftlab.structure``), eta_height, eta_core,
* inside the engine phases: neighbour-list builds (count x the time of one
  build on the same system, timed separately) and the rest (forces +
  integration), and µs per particle-step,

beside the LAMMPS peer's 85–105 s per cycle on one core
(``shared/bench/freeze_thaw_lammps/README.md``: void phase ≈ 42–47 s at
0.19 µs per atom-step, settling 20–35 s, measurement ≈ 13 s).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

PEER = {"cycle_s": (85.0, 105.0), "void_phase_s": 45.0, "settle_s": 30.0, "measure_s": 13.0,
        "us_per_atom_step_void": 0.19}


def _rebuild_time(state, params, repeat=5):
    from ftlab.sim.engine import Engine

    eng = Engine(state.copy(), params)
    eng.run(1)
    t = time.perf_counter()
    for _ in range(repeat):
        eng._rebuild_now()
    return (time.perf_counter() - t) / repeat


def bench(scene_path, pile, threads_list, quiet=False):
    import numba

    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.scene import load_scene
    from ftlab.sim.state import State
    from ftlab.sim.voids import find_voids
    from ftlab.sim.measure import top_height

    scene = load_scene(scene_path)
    cfg = FT.FreezeThawConfig.from_table(scene.freeze_thaw, str(scene_path))
    if pile:
        st, _ = load_snapshot(pile)
        st = st.select(st.kind == 0)
    else:
        from ftlab.sim.pile import make_pile

        st = make_pile(scene, quiet=quiet)
    # the void-phase system, to time one neighbour-list build
    vd = find_voids(st.pos, st.radius, scene.tube_radius, top_height(st, scene.tube_radius),
                    min_radius=cfg.void_min_radius * scene.grains.diameter)
    mi = np.maximum(cfg.void_density * 4 / 3 * np.pi * vd.radii**3, cfg.void_mass_floor * scene.grain_mass)
    voids = State(pos=vd.centres, vel=np.zeros((vd.n, 3)), omega=np.zeros((vd.n, 3)), radius=vd.radii,
                  mass=mi, inertia=0.4 * mi * vd.radii**2, kind=np.ones(vd.n, np.int64),
                  id=np.arange(vd.n) + int(st.id.max()) + 1)
    both = st.concat(voids)
    pv = FT.void_params(scene, cfg)
    out = {"scene": str(scene_path), "n_grains": int(st.n), "n_voids": int(vd.n),
           "host_cpus": __import__("os").cpu_count(), "peer_lammps_1core": PEER, "runs": []}
    # warm-up (compiles): a short cycle with a small dilation (a full one in
    # 50 steps squeezes grains past the overlap limit)
    numba.set_num_threads(1)
    from dataclasses import replace

    FT.run_cycle(st, scene, replace(cfg, dilation=1.0 + 0.1 * (cfg.dilation - 1.0), freeze_steps=100,
                                    hold_steps=0, thaw_steps=100, settle_max_steps=cfg.settle_chunk),
                 threads=1)
    FT.measure(st, scene, cfg)
    for t in threads_list:
        numba.set_num_threads(t)
        tb_void = _rebuild_time(both, pv)
        tb_grain = _rebuild_time(st, scene.engine_params())
        t0 = time.perf_counter()
        st2, info = FT.run_cycle(st, scene, cfg, threads=t)
        t1 = time.perf_counter()
        row, _ = FT.measure(st2, scene, cfg)
        t_meas = time.perf_counter() - t1
        n_void = st.n + info["n_voids"]
        void_s = info["t_freeze_s"] + info["t_thaw_s"]
        nb_void = info["list_builds_void"] * tb_void
        nb_settle = info["list_builds_settle"] * tb_grain
        r = {"threads": t, "cycle_s": t1 - t0 + t_meas, "voids_s": info["t_voids_s"],
             "freeze_s": info["t_freeze_s"], "thaw_s": info["t_thaw_s"], "settle_s": info["t_settle_s"],
             "measure_s": t_meas, "steps_void": info["steps_void"], "settle_steps": info["settle_steps"],
             "particles_void": n_void,
             "us_per_particle_step_void": 1e6 * void_s / (info["steps_void"] * n_void),
             "us_per_particle_step_settle": 1e6 * info["t_settle_s"] / max(1, info["settle_steps"] * st.n),
             "neighbour_builds_void": info["list_builds_void"], "neighbour_s_void": nb_void,
             "neighbour_builds_settle": info["list_builds_settle"], "neighbour_s_settle": nb_settle,
             "forces_integration_s": void_s + info["t_settle_s"] - nb_void - nb_settle,
             "eta_bulk_after": row["eta_bulk"], "rise_mm": info["rise_mm"]}
        out["runs"].append(r)
        if not quiet:
            print(json.dumps(r), file=sys.stderr, flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="scenes/paper_loose.toml")
    ap.add_argument("--pile", default=None, help="settled pile snapshot (.npz) of the scene")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    res = bench(a.scene, a.pile, a.threads, quiet=a.quiet)
    txt = json.dumps(res, indent=1)
    if a.json:
        with open(a.json, "w") as f:
            f.write(txt)
    print(txt)
    rows = res["runs"]
    print("\nthreads | cycle s | voids | freeze | thaw | settle | measure | nbr-list s | µs/p-step void | settle",
          file=sys.stderr)
    for r in rows:
        print(f"{r['threads']} | {r['cycle_s']:.1f} | {r['voids_s']:.2f} | {r['freeze_s']:.1f} | {r['thaw_s']:.1f} | "
              f"{r['settle_s']:.1f} | {r['measure_s']:.2f} | {r['neighbour_s_void'] + r['neighbour_s_settle']:.2f} | "
              f"{r['us_per_particle_step_void']:.3f} | {r['us_per_particle_step_settle']:.3f}", file=sys.stderr)
    print(f"LAMMPS peer, 1 core: {PEER['cycle_s'][0]:.0f}-{PEER['cycle_s'][1]:.0f} s per cycle", file=sys.stderr)


if __name__ == "__main__":
    main()
