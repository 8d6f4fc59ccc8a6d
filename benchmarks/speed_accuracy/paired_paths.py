"""Paired differences of each lever arm from the ensemble's own runs, cycle by cycle.

    python benchmarks/speed_accuracy/paired_paths.py --reference RUNS/ens_paper --arms RUNS/paired_paper/out \
        [--cycles 10] [--arm dt2 --arm ramp2 ...] [--pair all3:dt2]

For every arm folder ``ARMS/SCENE_rNNN_ARM`` (made by ``paired_levers.py
--reference``) with ``--cycles`` cycles, the difference d_n = η_arm(n) −
η_ref(n) from the ensemble's run of the same pile. Prints (markdown), per
scene and arm: the piles, the CPU of the arm's cycles against the
reference's, d after the last cycle per pile, its mean with a Student-t 95 %
half-width over piles, whether that interval lies inside ±0.002 (issue 15's
"equivalent"), and the mean of d over the first and the second half of the
cycles (a cheaper cycle that runs the same path faster shows up as a sign
change between the halves). ``--pair A:B`` also compares two arms directly
(A − B on the piles both have), e.g. the settle tolerance as all3 − dt2.
"""
import argparse
import csv
import sys
from pathlib import Path

import numpy as np
from scipy import stats

BAND = 0.002


def etas(path, cycles):
    """eta_bulk per cycle, and the CPU seconds of cycles 1..cycles."""
    rows = list(csv.DictReader(open(path)))
    return ({int(r["cycle"]): float(r["eta_bulk"]) for r in rows},
            sum(float(r["cpu_s"] or 0) for r in rows if 0 < int(r["cycle"]) <= cycles))


def arm_runs(arms_dir, ref_dir, arm, cycles):
    """{(scene, index): (eta_arm, eta_ref, cpu_arm, cpu_ref)} for the piles with all cycles in both."""
    out = {}
    for d in sorted(Path(arms_dir).glob(f"*_r[0-9][0-9][0-9]_{arm}")):
        stem = d.name[: -len(arm) - 1]
        scene, idx = stem.rsplit("_r", 1)
        ref = Path(ref_dir) / "runs" / scene / f"r{idx}" / "out" / "cycles.csv"
        if not (d / "cycles.csv").is_file() or not ref.is_file():
            continue
        a, ca = etas(d / "cycles.csv", cycles)
        b, cb = etas(ref, cycles)
        if all(c in a and c in b for c in range(cycles + 1)):
            out[(scene, int(idx))] = (a, b, ca, cb)
    return out


def interval(d):
    d = np.asarray(d, float)
    if d.size < 2:
        return float(d.mean()), float("nan")
    return float(d.mean()), float(stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size))


def row(scene, arm, piles, d_last, cost, first, second):
    m, h = interval(d_last)
    inside = "yes" if np.isfinite(h) and abs(m) + h <= BAND else "no"
    per = ", ".join(f"{x:+.4f}" for x in d_last)
    hw = f"± {h:.4f}" if np.isfinite(h) else "(one pile)"
    text = (f"| {scene} | {arm} | {piles} | {cost} | {per} | **{m:+.4f} {hw}** | {inside} "
            f"| {np.mean(first):+.4f} / {np.mean(second):+.4f} |")
    return text.replace("-0.", "−0.")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", required=True, type=Path, help="the ftlab ensemble folder")
    ap.add_argument("--arms", required=True, type=Path, help="paired_levers.py's --out")
    ap.add_argument("--cycles", type=int, default=10)
    ap.add_argument("--arm", action="append", help="arm names (default: every arm found)")
    ap.add_argument("--pair", action="append", default=[], help="A:B, two arms compared directly")
    a = ap.parse_args()
    if not (a.reference / "ensemble.toml").is_file():
        print(f"{a.reference}: not an ensemble folder (no ensemble.toml)", file=sys.stderr)
        return 2
    names = a.arm or sorted({p.name.rsplit("_", 1)[1] for p in a.arms.glob("*_r[0-9][0-9][0-9]_*") if p.is_dir()})
    half = a.cycles // 2
    print(f"| scene | arm | piles | CPU vs reference | d after {a.cycles} cycles, per pile | mean ± 95 % | "
          f"inside ±{BAND} | mean d, cycles 1–{half} / {half + 1}–{a.cycles} |")
    print("|---|---|---|---|---|---|---|---|")
    runs = {arm: arm_runs(a.arms, a.reference, arm, a.cycles) for arm in names}
    for scene in sorted({s for r in runs.values() for s, _ in r}):
        for arm in names:
            piles = sorted(i for s, i in runs[arm] if s == scene)
            if not piles:
                continue
            rs = [runs[arm][(scene, i)] for i in piles]
            d = [[x[0][c] - x[1][c] for c in range(1, a.cycles + 1)] for x in rs]
            cost = f"{sum(x[2] for x in rs) / sum(x[3] for x in rs):.2f}"
            print(row(scene, arm, ", ".join(f"r{i:03d}" for i in piles), [v[-1] for v in d], cost,
                      [np.mean(v[:half]) for v in d], [np.mean(v[half:]) for v in d]))
        for pair in a.pair:
            A, B = pair.split(":")
            ra, rb = arm_runs(a.arms, a.reference, A, a.cycles), arm_runs(a.arms, a.reference, B, a.cycles)
            piles = sorted(i for s, i in ra if s == scene and (s, i) in rb)
            if not piles:
                continue
            d = [[ra[(scene, i)][0][c] - rb[(scene, i)][0][c] for c in range(1, a.cycles + 1)] for i in piles]
            cost = f"{sum(ra[(scene, i)][2] for i in piles) / sum(rb[(scene, i)][2] for i in piles):.2f}"
            print(row(scene, f"{A} − {B}", ", ".join(f"r{i:03d}" for i in piles), [v[-1] for v in d], cost,
                      [np.mean(v[:half]) for v in d], [np.mean(v[half:]) for v in d]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
