"""CPU cost per time step of the water's drag branch (docs/freeze_thaw.md, "Water").

The settle's engine on a poured pile, dry and with every water model on
(buoyancy, Schiller–Naumann, hindered factor at the pile's eta_height),
``--steps`` steps each from the same state, interleaved ``--repeats``
times; medians of CPU microseconds per step (`time.process_time`).

    NUMBA_NUM_THREADS=1 nice -n 5 python benchmarks/water/bench_water_step.py \
        --scene benchmarks/scenes_d110/quick_loose.toml --pile PILE.npz --steps 20000 --repeats 5
"""
import argparse
import statistics
import time
from dataclasses import replace

from ftlab.sim.engine import Engine
from ftlab.sim.io import load_snapshot
from ftlab.sim.measure import eta_height
from ftlab.sim.scene import load_scene
from ftlab.sim.water import WaterCfg, wet_params

VARIANTS = {"dry": None, "buoyancy": WaterCfg(buoyancy=True),
            "drag": WaterCfg(buoyancy=True, drag="schiller_naumann"),
            "drag+hindered": WaterCfg(buoyancy=True, drag="schiller_naumann", hindered=True)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", required=True)
    ap.add_argument("--pile", required=True)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    sc = load_scene(a.scene)
    pile, _ = load_snapshot(a.pile)
    phi = eta_height(pile, sc.tube_radius)
    params = {k: wet_params(sc.engine_params(), replace(sc, water=w), w, phi=phi) if w else
              sc.engine_params() for k, w in VARIANTS.items()}
    out = {k: [] for k in VARIANTS}
    for r in range(a.repeats + 1):
        for k, p in params.items():
            eng = Engine(pile.copy(), p, threads=1)
            eng.run(10)
            c0 = time.process_time()
            eng.run(a.steps)
            if r:   # repeat 0: warm-up
                out[k].append(1e6 * (time.process_time() - c0) / a.steps)
    base = statistics.median(out["dry"])
    for k, v in out.items():
        m = statistics.median(v)
        print(f"{k:14s} {m:7.2f} us/step  x{m / base:.3f}  ({', '.join(f'{x:.1f}' for x in v)})")


if __name__ == "__main__":
    main()
