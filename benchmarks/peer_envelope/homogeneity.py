"""Is the freeze-thaw compaction homogeneous? (issue 16, "What it must show" 3)

The paper calls freeze-thaw a soft, homogeneous driving. Two checks on a run
folder's per-cycle snapshots (``RUN/snapshots/cycle_NNN.npz``):

1. Per-cycle grain displacements against depth below the pile top, in 1 d
   bins, split into the core (r < R/2) and the outer ring (r > R/2). A
   convection roll would show as opposite mean vertical displacements in
   core and ring at the same depth; a shear band as a depth where the
   horizontal displacement jumps.
2. The radial packing profile (the wall layer's ordering): the solid
   fraction in 0.1 d wide cylindrical shells over the bulk height range
   (2 d above the floor to 3 d below the top), at cycle 0 and at the last
   cycle, from 400 000 sample points tested against every grain (cKDTree).

    python benchmarks/peer_envelope/homogeneity.py RUN [RUN ...] --out DIR

Writes DIR/displacement.csv (run, cycle, depth_d, region, n, dz_mean_d,
dz_sd_d, dxy_mean_d), DIR/radial.csv (run, cycle, r_over_d, wall_dist_d,
phi), DIR/roll.csv and DIR/homogeneity.png, and prints a summary.

The roll measure (roll.csv, one row per run): per cycle, the mean vertical
displacement of the core's grains minus the ring's, both over the bulk
depths (from 2 d below the pile top to 2 d above the floor, bins weighted by
their grain counts), then its mean over the cycles with a 95 % t interval
and the number of cycles in which the core went up relative to the ring.
Uniform compaction or dilation gives 0 at every depth; a convection roll
(up in the core, down along the wall, or the reverse) gives one sign, cycle
after cycle.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.sim.io import load_snapshot  # noqa: E402


def _grains(path):
    st, _ = load_snapshot(path)
    g = st.kind == 0
    order = np.argsort(st.id[g])
    return st.id[g][order], st.pos[g][order], st.radius[g][order]


def displacements(run: Path, R: float):
    snaps = sorted((run / "snapshots").glob("cycle_*.npz"))
    rows = []
    for a, b in zip(snaps[:-1], snaps[1:]):
        ia, pa, ra = _grains(a)
        ib, pb, _ = _grains(b)
        if not np.array_equal(ia, ib):
            raise SystemExit(f"{a} and {b} hold different grains")
        d = float(2 * ra.mean())
        top = float((pa[:, 2] + ra).max())
        depth = (top - pa[:, 2]) / d
        dz = (pb[:, 2] - pa[:, 2]) / d
        dxy = np.hypot(*(pb[:, :2] - pa[:, :2]).T) / d
        ring = np.hypot(pa[:, 0], pa[:, 1]) > R / 2
        cyc = int(b.stem.split("_")[1])
        for k in range(int(depth.max()) + 1):
            for name, m in (("core", ~ring), ("ring", ring)):
                sel = m & (depth >= k) & (depth < k + 1)
                if sel.sum() >= 3:
                    rows.append({"run": run.name, "cycle": cyc, "depth_d": k + 0.5, "region": name,
                                 "n": int(sel.sum()), "dz_mean_d": float(dz[sel].mean()),
                                 "dz_sd_d": float(dz[sel].std(ddof=1)), "dxy_mean_d": float(dxy[sel].mean())})
    return rows


def radial(path: Path, R: float, n_points: int = 400_000, seed: int = 0):
    _, p, r = _grains(path)
    d = float(2 * r.mean())
    z0, z1 = 2 * d, float((p[:, 2] + r).max()) - 3 * d
    rng = np.random.default_rng(seed)
    rr = R * np.sqrt(rng.random(n_points))
    th = 2 * np.pi * rng.random(n_points)
    q = np.c_[rr * np.cos(th), rr * np.sin(th), z0 + (z1 - z0) * rng.random(n_points)]
    dist, _ = cKDTree(p).query(q)
    inside = dist < r.max()  # equal grains: inside the nearest centre's sphere
    edges = np.arange(0.0, R + 1e-12, 0.1 * d)
    k = np.digitize(rr, edges) - 1
    out = []
    for j in range(len(edges) - 1):
        m = k == j
        if m.sum():
            rc = 0.5 * (edges[j] + edges[j + 1])
            out.append({"r_over_d": rc / d, "wall_dist_d": (R - rc) / d, "phi": float(inside[m].mean())})
    return out


def roll(disp):
    """Core minus ring mean vertical displacement per cycle over the bulk depths (module doc), per run."""
    import pandas as pd
    from scipy import stats

    d = pd.DataFrame(disp)
    d = d[(d["depth_d"] > 2) & (d["depth_d"] < d.groupby("run")["depth_d"].transform("max") - 2)]
    per = d.groupby(["run", "cycle", "region"]).apply(
        lambda t: np.average(t["dz_mean_d"], weights=t["n"]), include_groups=False).unstack("region")
    diff = (per["core"] - per["ring"]).rename("diff")
    rows = []
    for run, x in diff.groupby("run"):
        x = x.to_numpy()
        n = len(x)
        h = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
        rows.append({"run": run, "cycles": n, "core_minus_ring_d_per_cycle": float(x.mean()),
                     "ci95_lo": float(x.mean()) - h, "ci95_hi": float(x.mean()) + h, "cycles_core_up": int((x > 0).sum())})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--tube", type=float, default=0.010, help="tube inner diameter, m (default 0.010)")
    a = ap.parse_args()
    R = a.tube / 2
    a.out.mkdir(parents=True, exist_ok=True)
    disp, rad = [], []
    for run in a.runs:
        disp += displacements(run, R)
        snaps = sorted((run / "snapshots").glob("cycle_*.npz"))
        for s in (snaps[0], snaps[-1]):
            rad += [{"run": run.name, "cycle": int(s.stem.split("_")[1]), **row} for row in radial(s, R)]
    for name, rows in (("displacement.csv", disp), ("radial.csv", rad)):
        with open(a.out / name, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()} for r in rows)
    rolls = roll(disp)
    with open(a.out / "roll.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rolls[0]))
        w.writeheader()
        w.writerows({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()} for r in rolls)
    _plot(disp, rad, a.out / "homogeneity.png")
    _summary(disp, rad)
    print("core - ring over the bulk depths, per cycle (d), mean [95 %] and cycles with the core up:")
    for r in rolls:
        print(f"  {r['run']}: {r['core_minus_ring_d_per_cycle']:+.4f} [{r['ci95_lo']:+.4f}, {r['ci95_hi']:+.4f}], "
              f"{r['cycles_core_up']}/{r['cycles']}")
    return 0


def _summary(disp, rad):
    import pandas as pd

    d = pd.DataFrame(disp)
    g = d.groupby(["run", "region", "depth_d"]).apply(
        lambda t: np.average(t["dz_mean_d"], weights=t["n"]), include_groups=False).unstack("region")
    g["core_minus_ring"] = g["core"] - g["ring"]
    print("mean dz per cycle (d), by depth: core - ring (a convection roll gives a systematic sign):")
    print(g.groupby("run")["core_minus_ring"].describe()[["mean", "std", "min", "max"]].to_string())
    r = pd.DataFrame(rad)
    for (run, cyc), t in r.groupby(["run", "cycle"]):
        wl = t[t["wall_dist_d"] < 0.5]["phi"]
        print(f"{run} cycle {cyc}: first wall peak phi {t[t['wall_dist_d'] < 1]['phi'].max():.3f} at "
              f"{t.loc[t[t['wall_dist_d'] < 1]['phi'].idxmax(), 'wall_dist_d']:.2f} d from the wall; "
              f"phi within 0.5 d of the wall {wl.mean():.3f}; core (r < R - 2 d) {t[t['wall_dist_d'] > 2]['phi'].mean():.3f}")


def _plot(disp, rad, path):
    """Core (solid) and ring (dashed) per run, coloured by the start (the run name's part before '_'),
    one line per run; radial profiles at the first cycle (light) and the last (dark)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    d, r = pd.DataFrame(disp), pd.DataFrame(rad)
    starts = list(dict.fromkeys(run.split("_")[0] for run in d["run"]))
    colour = {s: plt.get_cmap("tab10")(k) for k, s in enumerate(starts)}
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2))
    seen = set()
    for (run, reg), t in d.groupby(["run", "region"]):
        s = run.split("_")[0]
        lab = f"{s} {reg}" if (s, reg) not in seen else None
        seen.add((s, reg))
        kw = dict(color=colour[s], ls="-" if reg == "core" else "--", lw=1.0, label=lab)
        m = t.groupby("depth_d").apply(lambda q: np.average(q["dz_mean_d"], weights=q["n"]), include_groups=False)
        ax[0].plot(m.values, m.index, **kw)
        h = t.groupby("depth_d")["dxy_mean_d"].mean()
        ax[1].plot(h.values, h.index, **kw)
    for a_, xl in ((ax[0], "mean vertical displacement per cycle (d)"),
                   (ax[1], "mean horizontal displacement per cycle (d)")):
        a_.invert_yaxis()
        a_.set_xlabel(xl)
        a_.set_ylabel("depth below the pile top (d)")
    ax[0].axvline(0, color="0.6", lw=0.8)
    ax[0].legend(fontsize=7, title="core r < R/2, ring r > R/2", title_fontsize=7)
    last = r.groupby("run")["cycle"].transform("max")
    seen = set()
    for (run, cyc), t in r.groupby(["run", "cycle"]):
        s = run.split("_")[0]
        end = cyc == last[t.index[0]]
        lab = f"{s}, {'last cycle' if end else 'cycle 0'}" if (s, end) not in seen else None
        seen.add((s, end))
        ax[2].plot(t["wall_dist_d"], t["phi"], color=colour[s], alpha=1.0 if end else 0.35, lw=1.0, label=lab)
    ax[2].set_xlabel("distance from the tube wall (d)")
    ax[2].set_ylabel("solid fraction in the shell")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
