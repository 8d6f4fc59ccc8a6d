"""The experiment's tube (D/d = 36.8) against the paper scene (D/d = 10) and the paper's experiment.

    python benchmarks/experiment_tube/eta_tube.py --tube RUNS/experiment_tube_shipped \\
        [--tube dense=RUNS/experiment_tube_dense] \\
        --paper RUNS/ens16_g099_mur0_dry/runs/paper_loose [--cycles 10] --out benchmarks/experiment_tube

Fits the Mehta law eta_inf - delta_eta exp(-n/tau) (lmfit, unweighted) to each tube's eta_bulk and
eta_height over its cycles 0..K (``--tube [LABEL=]RUN``, repeatable; the first one's cycles.csv is copied), and to each paper-scene loose realisation that has reached K cycles,
cut at K (the same shipped settings: the physical ice, voids 1 % inside their pore, t_c/12.5, mu_r 0, dry).
Writes fits.csv (one row per series and measure), eta_tube.png (eta_bulk(n) of each, with the paper's
experimental loose fit beside: eta_inf 0.592, delta_eta 0.019, tau 3.5, and its simulation's: 0.594, 0.019,
9.7) and copies the tube's cycles.csv.
"""
import argparse
import csv
import shutil
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.fit.core import fit_law  # noqa: E402
from ftlab.sim.runfolder import read_cycle_rows  # noqa: E402

PAPER = {"experiment (paper, loose)": (0.592, 0.019, 3.5), "simulation (paper, loose)": (0.594, 0.019, 9.7)}


def rows(run: Path, k: int):
    """The run's cycles 0..k (read and checked as a resume reads them)."""
    return [x for x in read_cycle_rows(run / "cycles.csv", columns=("cycle", "eta_bulk", "eta_height"))
            if int(x["cycle"]) <= k]


def one(label, r, col):
    n = np.array([int(x["cycle"]) for x in r], float)
    y = np.array([float(x[col]) for x in r])
    rep = fit_law(n, y, law="mehta", label=label)
    p = rep.params
    return {"series": label, "measure": col, "cycles": int(n.max()), "eta_0": y[0], "eta_K": y[-1],
            **{k: p[k].value for k in ("eta_inf", "delta_eta", "tau")},
            **{f"{k}_err": p[k].stderr for k in ("eta_inf", "delta_eta", "tau")}}, (n, y)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tube", action="append", required=True, metavar="[LABEL=]RUN",
                    help="a tube run folder; LABEL defaults to experiment_tube (repeatable)")
    ap.add_argument("--paper", type=Path, required=True, help="folder of paper-scene loose realisations rNNN/out")
    ap.add_argument("--cycles", type=int, default=10)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    K = a.cycles
    tubes = []
    for spec in a.tube:
        lab, _, path = spec.rpartition("=")
        tubes.append((f"experiment_tube_{lab}" if lab else "experiment_tube", Path(path)))
    out, series = [], {}
    for lab, path in tubes:
        tube = rows(path, K)
        if not tube or int(tube[-1]["cycle"]) < K:
            sys.exit(f"{path}: {int(tube[-1]['cycle']) if tube else 'no'} cycles, fewer than --cycles {K}")
        for col in ("eta_bulk", "eta_height"):
            row, xy = one(lab, tube, col)
            out.append(row)
            series[(lab, col)] = xy
    for rd in sorted(a.paper.glob("r[0-9][0-9][0-9]")):
        r = rows(rd / "out", K)  # no cycles.csv yet: no rows
        if not r or int(r[-1]["cycle"]) < K:
            continue
        for col in ("eta_bulk", "eta_height"):
            row, xy = one(f"paper_loose/{rd.name}", r, col)
            out.append(row)
            series[(f"paper_loose/{rd.name}", col)] = xy
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "fits.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(out[0]))
        w.writeheader()
        for r in out:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    shutil.copy(tubes[0][1] / "cycles.csv", a.out / "tube_cycles.csv")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    nn = np.linspace(0, K, 200)
    for (lab, col), (n, y) in series.items():
        if col != "eta_bulk":
            continue
        tube_s = lab.startswith("experiment_tube")
        k = [t for t, _ in tubes].index(lab) if tube_s else 0
        ax.plot(n, y, "o-" if tube_s else ".-", color=f"C{3 + k}" if tube_s else "C0",
                alpha=1 if tube_s else 0.45, lw=2 if tube_s else 1,
                label=f"tube D/d 36.8, {lab} (eta_bulk)" if tube_s else None)
    ax.plot([], [], ".-", color="C0", alpha=0.6, label="paper scene D/d 10, realisations (eta_bulk)")
    for (lab, (ei, de, tau)), st in zip(PAPER.items(), ("--", ":")):
        ax.plot(nn, ei - de * np.exp(-nn / tau), st, color="k", label=f"{lab}: tau {tau}")
    ax.set_xlabel("cycle n")
    ax.set_ylabel("packing fraction")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out / "eta_tube.png", dpi=120)
    for r in out:
        print(f"{r['series']:28s} {r['measure']:10s} eta_0 {r['eta_0']:.4f} eta_{K} {r['eta_K']:.4f}  "
              f"eta_inf {r['eta_inf']:.4f} ± {r['eta_inf_err']:.4f}  delta {r['delta_eta']:.4f} ± "
              f"{r['delta_eta_err']:.4f}  tau {r['tau']:.2f} ± {r['tau_err']:.2f}")


if __name__ == "__main__":
    main()
