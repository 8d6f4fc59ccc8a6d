"""Per-realisation lines of an ensemble's realisations.csv, as docs/reproduction.md quotes them.

    python benchmarks/ensembles/paper/per_realisation.py TABLES_DIR [--cycles 0 10 20]

Prints (markdown) one row per scene and realisation: eta_bulk at the given
cycles, the median over cycles of rise_mm / rise_bound_mm, and the cycle of
the realisation's lowest eta_bulk after cycle 0; then per scene the slope of
the ensemble mean over the last five cycles (least squares, per cycle) and,
for the first two scenes (in name order), the one-cycle pairs (eta_n, eta_n+1) whose
eta_n falls where both scenes have pairs (the overlap of their ranges): their
count, the mean change eta_n+1 - eta_n there per realisation, and a Welch t
test over realisations (the pairs of one realisation are not independent) of
whether a pile's change at a given eta depends on its start.
"""
import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", type=Path, help="a folder holding realisations.csv")
    ap.add_argument("--cycles", type=int, nargs="+", default=[0, 10, 20])
    a = ap.parse_args()
    path = a.tables / "realisations.csv"
    if not path.is_file():
        print(f"{path}: not found (give the folder of an ensemble's tables)", file=sys.stderr)
        return 2
    runs = defaultdict(dict)  # (scene, realisation) -> cycle -> row
    for r in csv.DictReader(open(path)):
        runs[(r["scene"], int(r["realisation"]))][int(r["cycle"])] = r
    print("| start | realisation | " + " | ".join(f"cycle {c}" for c in a.cycles)
          + " | heave / bound (median) | lowest η after cycle 0 (cycle) |")
    print("|---|---|" + "---|" * len(a.cycles) + "---|---|")
    scenes = []
    for (scene, i), rows in sorted(runs.items()):
        if scene not in scenes:
            scenes.append(scene)
        eta = {c: float(rows[c]["eta_bulk"]) for c in rows}
        ratio = [float(r["rise_mm"]) / float(r["rise_bound_mm"]) for c, r in rows.items()
                 if c > 0 and r.get("rise_mm") and r.get("rise_bound_mm")]
        later = {c: v for c, v in eta.items() if c > 0}
        low = min(later, key=later.get) if later else None
        cells = [f"{eta[c]:.4f}" if c in eta else "–" for c in a.cycles]
        print(f"| {scene} | r{i:03d} | " + " | ".join(cells)
              + f" | {np.median(ratio):.2f} | " + (f"{later[low]:.4f} ({low})" if low else "–") + " |")
    print()
    pairs = {}
    for scene in scenes:
        mine = [rows for (s, _), rows in runs.items() if s == scene]
        last = min(max(rows) for rows in mine)
        cyc = np.arange(max(0, last - 5), last + 1)
        mean = [np.mean([float(rows[c]["eta_bulk"]) for rows in mine]) for c in cyc]
        slope = np.polyfit(cyc, mean, 1)[0]
        print(f"{scene}: {len(mine)} realisations to cycle {last}; mean slope over cycles "
              f"{cyc[0]}-{cyc[-1]}: {slope:+.2e} per cycle")
        # one list of (eta_n, eta_n+1 - eta_n) per realisation
        pairs[scene] = [[(float(rows[c]["eta_bulk"]), float(rows[c + 1]["eta_bulk"]) - float(rows[c]["eta_bulk"]))
                         for c in range(last)] for rows in mine]
    if len(scenes) >= 2:
        from scipy import stats

        s0, s1 = scenes[:2]
        flat = {s: [x for real in pairs[s] for x, _ in real] for s in (s0, s1)}
        lo = max(min(flat[s0]), min(flat[s1]))
        hi = min(max(flat[s0]), max(flat[s1]))
        per = {}
        for s in (s0, s1):
            inside = [[d for x, d in real if lo <= x <= hi] for real in pairs[s]]
            per[s] = [np.mean(v) for v in inside if v]  # one mean change per realisation with pairs there
            print(f"overlap of eta_n, {lo:.4f}-{hi:.4f}: {sum(map(len, inside))} pairs of {s} in "
                  f"{len(per[s])} realisations; mean change per cycle there {np.mean(per[s]):+.2e} "
                  f"(sd over realisations {np.std(per[s], ddof=1) if len(per[s]) > 1 else float('nan'):.1e})")
        if len(per[s0]) > 1 and len(per[s1]) > 1:
            w = stats.ttest_ind(per[s0], per[s1], equal_var=False)
            print(f"same change at the same eta for both starts? Welch t over realisations: "
                  f"difference {np.mean(per[s0]) - np.mean(per[s1]):+.2e}, p = {w.pvalue:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
