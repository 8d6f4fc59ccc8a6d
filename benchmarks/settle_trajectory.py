"""How a cycle's settle converges: eta and kinetic energy chunk by chunk.

    python benchmarks/settle_trajectory.py SCENE PILE.npz OUT.json [--max-steps N]

Runs one freeze-thaw cycle of SCENE on the pile (a grain snapshot, e.g.
``RUN/snapshots/cycle_003.npz``) with the settle replaced by one that
records, every ``settle_chunk`` steps up to ``--max-steps``, the kinetic
energy per grain (m g d) and the pile summary (``eta_core``, ``eta_height``,
``eta_slab``, contacts per grain). It never stops early, so the whole
approach to static is seen; from it the error of any ``settle_ke`` can be
read off (``docs/speed_accuracy.md``).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import ftlab.sim.freeze_thaw as FT
from ftlab.sim.io import load_snapshot
from ftlab.sim.measure import pile_summary
from ftlab.sim.scene import load_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("pile")
    ap.add_argument("out")
    ap.add_argument("--max-steps", type=int, default=150000)
    a = ap.parse_args()
    scene = load_scene(a.scene)
    cfg = replace(scene.freeze_thaw, settle_max_steps=a.max_steps)
    rows = []

    def settle(eng, scene, cfg, n_grains):
        steps, t0 = 0, time.perf_counter()
        ke = float("nan")
        while steps < cfg.settle_max_steps:
            eng.run(cfg.settle_chunk)
            steps += cfg.settle_chunk
            ke = FT._ke_mgd(eng, scene, n_grains)
            ps = pile_summary(eng.state, scene.tube_radius, d=scene.grains.diameter)
            rows.append({"steps": steps, "ke_mgd": ke, "wall_s": time.perf_counter() - t0,
                         **{k: v for k, v in ps.items() if isinstance(v, float)}})
            r = rows[-1]
            print(f"{steps:7d} KE {ke:.2e}  eta_core {r.get('eta_core', float('nan')):.5f}  "
                  f"eta_height {r['eta_height']:.5f}", flush=True)
        return steps, ke < cfg.settle_ke, ke

    FT.settle = settle
    st, _ = load_snapshot(a.pile)
    _, info = FT.run_cycle(st, scene, cfg, threads=1)
    with open(a.out, "w") as f:
        json.dump({"scene": a.scene, "pile": a.pile, "rows": rows, "cycle": info}, f, indent=1,
                  default=float)


if __name__ == "__main__":
    main()
