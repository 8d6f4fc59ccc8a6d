"""DEM cost per particle-step against grain count, in the experiment's tube.

    python benchmarks/bench_scaling.py PILE.npz [--sizes 1850 25000 100000] [--steps 1000]
        [--repeats 3] [--scene scenes/experiment_tube.toml] [--json out.json]
    python benchmarks/bench_scaling.py --as-is SCENE.toml=PILE.npz [--as-is ...] [--steps 500]

``--as-is``: each pile run as it is, in its own scene (e.g. a settled
paper-scene pile and the experiment tube's own settled 25 000-grain pile),
instead of the built stacks below.

``PILE.npz``: a settled pile of 1 mm grains in a tube (e.g. cycle 0 of a
paper-scene run).  For each size N it builds a pile of the scene's grains
(0.5 mm in the 18.4 mm tube of ``experiment_tube.toml``): the settled pile
scaled to the scene's grain diameter is one column; seven such columns
side by side (a hexagon, inside the tube) make one layer, and layers are
stacked until N grains (the lowest N kept).  The local structure is the
settled pile's, so the per-step work per grain (neighbours, contacts) is
that of a settled pile; only the size changes.  N = 1850 is the settled
pile itself, scaled, in its own tube of 5 mm.

It then runs the engine on it (the scene's contact law and dt, gravity, one
thread, the engine's default force path) for ``--steps`` steps after 200
warm-up steps, ``--repeats`` times, and reports the median process CPU
seconds per particle-step (CPU time: a shared machine does not inflate it
as much as wall time) and the wall time, with the CPU model.
"""
from __future__ import annotations

import argparse
import json
import statistics as stt
import time
from dataclasses import replace

import numpy as np


def build(pile, n, d, tube_radius):
    """Positions and radii of an n-grain pile of diameter d in the tube."""
    s = d / float(2 * pile.radius.mean())
    p = pile.pos * s
    a = pile.radius * s
    col_r = float((np.hypot(p[:, 0], p[:, 1]) + a).max())
    if n <= len(p):
        o = np.argsort(p[:, 2], kind="stable")[:n]
        return p[o], a[o], col_r
    step = 2 * col_r * 1.002
    cen = [(0.0, 0.0)] + [(step * np.cos(k * np.pi / 3), step * np.sin(k * np.pi / 3)) for k in range(6)]
    cen = [c for c in cen if np.hypot(*c) + col_r <= tube_radius]
    H = float((p[:, 2] + a).max()) + 1e-3 * d
    layer = np.concatenate([p + [cx, cy, 0.0] for cx, cy in cen])
    la = np.concatenate([a] * len(cen))
    reps = int(np.ceil(n / len(layer)))
    P = np.concatenate([layer + [0, 0, k * H] for k in range(reps)])
    A = np.concatenate([la] * reps)
    o = np.argsort(P[:, 2], kind="stable")[:n]
    return P[o], A[o], tube_radius


def time_one(scene, pos, rad, tube_radius, steps, repeats, state=None):
    from ftlab.sim.engine import Engine
    from ftlab.sim.state import State

    st = state if state is not None else State.spheres(pos, rad, scene.grains.density, seed=1)
    sc = scene if state is not None else replace(scene, container=replace(scene.container, radius=tube_radius))
    eng = Engine(st, sc.engine_params(), threads=1, sort_every=1000)
    eng.run(200)
    cpu, wall = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        eng.run(steps)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    n = st.n
    return {"n": n, "tube_diameter_mm": 2e3 * tube_radius, "steps": steps,
            "us_per_particle_step_cpu": 1e6 * stt.median(cpu) / (n * steps),
            "us_per_particle_step_wall": 1e6 * stt.median(wall) / (n * steps),
            "cpu_s": cpu, "wall_s": wall,
            "contacts_per_grain": 2 * len(eng.contacts()[0]) / n,
            "list_builds": int(eng.stats["list_builds"])}


def main(argv=None):
    import numba

    from ftlab.sim.io import load_snapshot
    from ftlab.sim.scene import load_scene

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("pile", nargs="?")
    ap.add_argument("--as-is", action="append", default=[], metavar="SCENE=PILE",
                    help="time this pile as it is, in its own scene (repeatable; no built stacks)")
    ap.add_argument("--scene", default="scenes/experiment_tube.toml")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1850, 25000, 100000])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    from bench_cycle import cpu_model

    # (label, scene, positions, radii, tube radius, state): built stacks, or piles as they are
    jobs = []
    if a.as_is:
        for item in a.as_is:
            sp, _, pp = item.partition("=")
            sc = load_scene(sp)
            st, _ = load_snapshot(pp)
            jobs.append((sp, sc, None, None, sc.tube_radius, st.select(st.kind == 0)))
        out = {"cpu": cpu_model(), "as_is": a.as_is, "runs": []}
    else:
        if a.pile is None:
            ap.error("give a PILE (or --as-is SCENE=PILE)")
        scene = load_scene(a.scene)
        pile, _ = load_snapshot(a.pile)
        pile = pile.select(pile.kind == 0)
        for n in a.sizes:
            pos, rad, R = build(pile, n, scene.grains.diameter, scene.tube_radius)
            jobs.append((a.scene, scene, pos, rad, R, None))
        out = {"cpu": cpu_model(), "scene": a.scene, "pile": a.pile, "runs": []}
    for label, sc, pos, rad, R, st in jobs:
        r = time_one(sc, pos, rad, R, a.steps, a.repeats, state=st)
        r["scene"] = label
        out["runs"].append(r)
        print(json.dumps(r), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    print(f"CPU: {out['cpu']}")
    print("| scene | grains | tube mm | µs per particle-step (CPU, median) | wall | contacts per grain |")
    print("|---|---|---|---|---|---|")
    for r in out["runs"]:
        print(f"| {r['scene']} | {r['n']} | {r['tube_diameter_mm']:.1f} | {r['us_per_particle_step_cpu']:.3f} | "
              f"{r['us_per_particle_step_wall']:.3f} | {r['contacts_per_grain']:.2f} |")


if __name__ == "__main__":
    main()
