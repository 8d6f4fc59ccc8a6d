"""One freeze-thaw cycle of the levers' test pile under several void-phase
settings, each over realisations (the pile with its positions moved by
N(0, 1e-9 m); realisation 0 is the pile as made), to see whether a larger
void time step (with heavier voids, or over the whole cycle) keeps the rise
at full freeze and the packing after the cycle.

    NUMBA_NUM_THREADS=1 python benchmarks/speed_accuracy/void_mass_small.py \\
        --realisations 8 --out benchmarks/speed_accuracy/results_void_mass_small.csv

The pile and protocol are those of ``tests/test_freeze_thaw_levers.py``
(250 grains of 1 mm in a 6 mm tube, dilation 1.05, short ramps).
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))

SETTINGS = {
    "default": {},
    "void_dt2": {"void_dt_factor": 2.0},
    "mass1": {"void_mass_floor": 1.0},
    "void_dt2_mass1": {"void_dt_factor": 2.0, "void_mass_floor": 1.0},
    # the whole cycle at 2x and 4x the scene's time step (issue 15's t_c/25 and t_c/12.5 at the paper's t_c/50)
    "void_dt4": {"void_dt_factor": 4.0},
    "dt2": {"void_dt_factor": 2.0, "settle_dt_factor": 2.0},
    "dt4": {"void_dt_factor": 4.0, "settle_dt_factor": 4.0},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--realisations", type=int, default=5)
    ap.add_argument("--out", required=True)
    ap.add_argument("--only", nargs="*", default=list(SETTINGS), choices=list(SETTINGS))
    a = ap.parse_args(argv)

    from conftest import collapsed_lattice_pile
    from test_freeze_thaw_levers import CFG, N_SMALL, SCENE

    from ftlab.provenance import cpu_model
    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.scene import scene_from_dict

    sc = scene_from_dict(tomllib.loads(SCENE))
    pile = collapsed_lattice_pile(sc, N_SMALL, 3e-3)
    rows = []
    for name in a.only:
        for r in range(a.realisations):
            p = pile.copy()
            if r:
                p.pos += np.random.default_rng(100 + r).normal(0.0, 1e-9, p.pos.shape)
            cfg = replace(FT.FreezeThawConfig(**CFG), **SETTINGS[name])
            t0 = time.process_time()
            st, info = FT.run_cycle(p, sc, cfg, threads=1)
            cpu = time.process_time() - t0
            row, _ = FT.measure(st, sc, cfg)
            rows.append(dict(setting=name, realisation=r, eta_bulk=round(row["eta_bulk"], 5),
                             eta_height=round(row["eta_height"], 5), rise_mm=round(info["rise_mm"], 4),
                             overlap_hold_d=round(info["overlap_hold_d"], 5), steps_void=info["steps_void"],
                             settle_steps=info["settle_steps"], cpu_s=round(cpu, 2)))
            print(rows[-1], flush=True)
    with open(a.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"# CPU: {cpu_model()}")
    for name in a.only:
        sel = [x for x in rows if x["setting"] == name]
        for k in ("eta_bulk", "rise_mm"):
            v = np.array([x[k] for x in sel])
            print(f"{name:16s} {k:10s} mean {v.mean():.4f} sd {v.std(ddof=1) if len(v) > 1 else 0:.4f}  {v}")


if __name__ == "__main__":
    main()
