"""CPU cost of the water models per freeze–thaw cycle (docs/freeze_thaw.md, "Water").

One cycle (`ftlab.sim.freeze_thaw.run_cycle`) on the same start pile, dry and
wet (buoyancy + Schiller–Naumann drag + hindered factor), interleaved
``--repeats`` times; CPU seconds of this process (`time.process_time`) per
cycle, per settle and per settle step; medians written as CSV.

    NUMBA_NUM_THREADS=1 nice -n 5 python benchmarks/water/bench_water_cost.py \
        --scene benchmarks/scenes_d110/quick_loose.toml --pile PILE.npz --repeats 3 --out results_cost.csv
"""
import argparse
import csv
import statistics
import time
from dataclasses import replace

from ftlab.sim.freeze_thaw import FreezeThawConfig, run_cycle
from ftlab.sim.io import load_snapshot
from ftlab.sim.scene import load_scene
from ftlab.provenance import cpu_model
from ftlab.sim.water import WaterCfg

WET = WaterCfg(buoyancy=True, drag="schiller_naumann", hindered=True)


def one(scene, cfg, pile):
    c0 = time.process_time()
    _, info = run_cycle(pile, scene, cfg, threads=1)
    c1 = time.process_time()
    # settle CPU: the wall-clock share of the settle applied to the cycle's CPU time
    wall = info["t_voids_s"] + info["t_freeze_s"] + info["t_thaw_s"] + info["t_settle_s"]
    cpu = c1 - c0
    return {"cpu_s": cpu, "settle_steps": info["settle_steps"], "steps": info["steps"],
            "cpu_settle_s": cpu * info["t_settle_s"] / wall}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", required=True)
    ap.add_argument("--pile", required=True)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    sc = load_scene(a.scene)
    cfg = FreezeThawConfig.from_table(sc.freeze_thaw, a.scene)
    pile, _ = load_snapshot(a.pile)
    scenes = {"dry": replace(sc, water=None), "wet": replace(sc, water=WET)}   # whatever [water] the scene has
    one(scenes["dry"], cfg, pile)   # warm-up: numba compiles / loads its cache
    rows = []
    for r in range(a.repeats):
        for name, s in scenes.items():
            rows.append({"variant": name, "repeat": r, **one(s, cfg, pile)})
            print(rows[-1], flush=True)
    med = {}
    for name in scenes:
        sel = [x for x in rows if x["variant"] == name]
        med[name] = {k: statistics.median(x[k] for x in sel)
                     for k in ("cpu_s", "cpu_settle_s", "settle_steps", "steps")}
        med[name]["cpu_us_per_step"] = 1e6 * statistics.median(x["cpu_s"] / x["steps"] for x in sel)
    with open(a.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "median_cpu_s_per_cycle", "median_cpu_settle_s", "median_settle_steps",
                    "median_steps", "median_cpu_us_per_step", "repeats", "cpu"])
        for name, m in med.items():
            w.writerow([name, f"{m['cpu_s']:.3f}", f"{m['cpu_settle_s']:.3f}", int(m["settle_steps"]),
                        int(m["steps"]), f"{m['cpu_us_per_step']:.2f}", a.repeats, cpu_model()])
    print(open(a.out).read())
    print(f"wet / dry per cycle: {med['wet']['cpu_s'] / med['dry']['cpu_s']:.3f}; per step: "
          f"{med['wet']['cpu_us_per_step'] / med['dry']['cpu_us_per_step']:.3f}")


if __name__ == "__main__":
    main()
