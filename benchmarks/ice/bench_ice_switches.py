"""CPU seconds of one freeze–thaw cycle for each ice / void-rule switch (issue 16).

Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/ice/bench_ice_switches.py \\
        --scene benchmarks/scenes_d110/quick_loose.toml --pile PILE.npz [--repeat 3] [--csv out.csv]

(the 1.10 quick scene these figures were measured with: the settings below are
switches on top of a scene whose own growth is `dilation`).

Every setting runs `ftlab.sim.freeze_thaw.run_cycle` on the same pile
``--repeat`` times (one thread; a warm-up cycle compiles the kernels first).
The cycle is deterministic, so the repeats do the same work and their median
measures the cost, not the dynamics. Reported per setting: the median CPU
seconds (``time.process_time``) of the whole cycle, of the void placement
(``find_voids``, timed separately on the same pile: the bisection of
``voids_per_grain`` is there), the steps (void phase, settle) and the CPU
microseconds per particle-step of the cycle. A switch also changes the
dynamics (how long the settle runs), so the per-step figure, and the cycle
without its settle (``--void-phase-only``), say what the switch itself costs.
"""
from __future__ import annotations

import argparse
import csv
import platform
import statistics
import sys
import time
from dataclasses import replace


def cpu_model() -> str:
    from ftlab.provenance import cpu_model as model  # ftlab is on the path once main() set it up

    return model()


SETTINGS = {
    "default (dilation 1.10)": {},
    "void_growth water": {"void_growth": "water"},
    "void_growth pore": {"void_growth": "pore"},
    "void_void_contact": {"void_void_contact": True},
    "voids_per_grain 4.3": {"voids_per_grain": 4.3},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True)
    ap.add_argument("--pile", required=True)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--csv", default="")
    ap.add_argument("--void-phase-only", action="store_true",
                    help="settle_max_steps = 0: time the voids and the void phase alone (where the switches act)")
    a = ap.parse_args(argv)

    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.measure import top_height
    from ftlab.sim.scene import load_scene
    from ftlab.sim.voids import find_voids

    scene = load_scene(a.scene)
    base = scene.freeze_thaw  # validated at load (FreezeThawConfig)
    if a.void_phase_only:
        base = replace(base, settle_max_steps=0)
    st, _ = load_snapshot(a.pile)
    FT.run_cycle(st, scene, base, threads=1)  # warm-up: compile
    R, d = scene.tube_radius, scene.grains.diameter
    rows = []
    for name, kw in SETTINGS.items():
        cfg = replace(base, **kw)
        cpu, vt = [], []
        for _ in range(a.repeat):
            c0 = time.process_time()
            _, info = FT.run_cycle(st, scene, cfg, threads=1)
            cpu.append(time.process_time() - c0)
            c0 = time.process_time()
            find_voids(st.pos, st.radius, R, top_height(st, R), min_radius=cfg.void_min_radius * d,
                       merge_distance=cfg.void_merge * d,
                       target_count=int(round(cfg.voids_per_grain * st.n)))
            vt.append(time.process_time() - c0)
        n_void_phase = st.n + info["n_voids"]
        psteps = n_void_phase * info["steps_void"] + st.n * info["settle_steps"]
        med = statistics.median(cpu)
        rows.append({"setting": name, "cpu_s_median": round(med, 3), "cpu_s_min": round(min(cpu), 3),
                     "cpu_s_max": round(max(cpu), 3), "voids_cpu_s": round(statistics.median(vt), 4),
                     "n_voids": info["n_voids"], "steps_void": info["steps_void"],
                     "settle_steps": info["settle_steps"],
                     "us_per_particle_step": round(1e6 * med / psteps, 4),
                     "rise_mm": round(info["rise_mm"], 4), "rise_bound_mm": round(info["rise_bound_mm"], 4)})
        print(rows[-1], file=sys.stderr)
    print(f"CPU: {cpu_model()}; python {platform.python_version()}; repeat {a.repeat}; threads 1")
    cols = list(rows[0])
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(str(r[c]) for c in cols) + " |")
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
