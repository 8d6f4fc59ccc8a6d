"""A cheaper setting against the reference, paired by pile, from two ensembles of the same piles.

    python benchmarks/speed_accuracy/paired_ensembles.py --reference base=RUNS/ens16_mur0_dry \\
        --arm dt4=RUNS/ens16_mur0_dry_dt4 [--arm ...] [--cycles 10] [--out DEST]

Every ensemble was started from the same piles (``ftlab ensemble --piles-from SOURCE``), so
realisation i of a start in the arm and in the reference cycle the same pile; this is checked
(cycle 0's eta_bulk bit for bit, and the seed) and a realisation that fails it is refused. Per start
and arm, over the realisations that reached ``--cycles`` in both (default: the largest K that at
least 2 of every start reached): d_n = eta_arm(n) - eta_ref(n) per cycle, its mean with a Student-t
95 % interval (``ftlab.ensemble.stats.paired_difference``), "equivalent" when that interval lies
inside +-0.002 (``EQUIVALENCE_MARGIN``, the criterion of docs/speed_accuracy.md), the mean of d over
the first and the second half of the cycles (a cheaper cycle that runs the same path faster changes
sign between the halves), and the CPU of the arm's cycles 1..K against the reference's on the same
piles. DEST gets paired_cycles.csv (every start, arm and cycle), paired.md (the table printed) and
paired.png (d per pile and cycle, the mean with its interval, the +-0.002 band).
"""
import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.errors import InputError  # noqa: E402
from ftlab.ensemble.stats import paired_difference  # noqa: E402
from ftlab.ensemble.study import collect  # noqa: E402
from ftlab.ensemble.tables import EQUIVALENCE_MARGIN, _frame  # noqa: E402


def parse(text):
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LABEL=DIR")
    return label, Path(path), None


def pair(table, start, ref, arm, cycles):
    """(cycle-by-cycle dict of paired_difference, cpu ratio, realisations) of one start and arm."""
    t = table[table["start"] == start]
    a = _frame(t[t["setting"] == ref], f"{start}@{ref}", "eta_bulk")
    b = _frame(t[t["setting"] == arm], f"{start}@{arm}", "eta_bulk")
    if not a.index.equals(b.index):
        raise InputError(f"{start}: the realisations of '{ref}' and '{arm}' differ")
    same = a[0].to_numpy() == b[0].to_numpy()
    if not same.all():
        bad = ", ".join(f"r{i:03d}" for i in a.index[~same])
        raise InputError(f"{start}: cycle 0 differs between '{ref}' and '{arm}' in {bad}: not the same piles "
                         f"(were both run with --piles-from the same ensemble?)")
    d = paired_difference(a.to_numpy(float), b.to_numpy(float), margin=EQUIVALENCE_MARGIN)
    cpu = {}
    for lab in (ref, arm):
        c = _frame(t[t["setting"] == lab], f"{start}@{lab}", "cpu_s")
        cpu[lab] = float(c.loc[:, [k for k in c.columns if 0 < k <= cycles]].to_numpy(float).sum())
    return d, cpu[arm] / cpu[ref], list(a.index), b.to_numpy(float) - a.to_numpy(float)


def plot(curves, k, path):
    """One panel per start: every pile's d_n (thin), the mean and its 95 % interval, the +-margin band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    starts = list(dict.fromkeys(st for st, _ in curves))
    fig, axes = plt.subplots(1, len(starts), figsize=(5.2 * len(starts), 3.8), squeeze=False, sharey=True)
    for ax, st in zip(axes[0], starts):
        ax.axhspan(-EQUIVALENCE_MARGIN, EQUIVALENCE_MARGIN, color="0.9", label=f"±{EQUIVALENCE_MARGIN}")
        for j, ((s2, arm), (d, per)) in enumerate(curves.items()):
            if s2 != st:
                continue
            c = f"C{j % 10}"
            x = np.arange(k + 1)
            for row in per:
                ax.plot(x, row, color=c, lw=0.6, alpha=0.4)
            ax.plot(x, d["mean"], color=c, lw=2, label=f"{arm} − reference ({len(per)} piles)")
            ax.fill_between(x, d["lo"], d["hi"], color=c, alpha=0.2)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_title(st)
        ax.set_xlabel("cycle")
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel("paired difference of η_bulk")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", required=True, type=parse, metavar="LABEL=DIR")
    ap.add_argument("--arm", action="append", required=True, type=parse, metavar="LABEL=DIR")
    ap.add_argument("--cycles", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    try:
        table, k = collect([a.reference] + a.arm, a.cycles)
    except InputError as exc:
        print(f"paired_ensembles: {exc}", file=sys.stderr)
        return 2
    ref = a.reference[0]
    half = max(1, k // 2)
    lines = [f"Paired by pile against '{ref}' after {k} cycles (95 % Student-t intervals over piles; "
             f"equivalent: inside ±{EQUIVALENCE_MARGIN}).", "",
             "| start | arm | piles | CPU vs reference | d after K, per pile | mean [95 %] | equivalent | "
             f"mean d, cycles 1–{half} / {half + 1}–{k} |",
             "|---|---|---|---|---|---|---|---|"]
    rows, curves = [], {}
    for start in dict.fromkeys(table["start"]):
        for arm, _, _ in a.arm:
            try:
                d, ratio, idx, per = pair(table, start, ref, arm, k)
                last = per[:, k]
                curves[(start, arm)] = (d, per)
            except InputError as exc:
                print(f"paired_ensembles: {exc}", file=sys.stderr)
                return 2
            for c in range(k + 1):
                rows.append({"start": start, "arm": arm, "cycle": c, "n": int(d["n"][c]),
                             "diff_mean": d["mean"][c], "diff_lo": d["lo"][c], "diff_hi": d["hi"][c],
                             "equivalent": bool(d["equivalent"][c]), "cpu_ratio": ratio})
            m = d["mean"]
            lines.append(f"| {start} | {arm} | {len(idx)} | {ratio:.2f} | "
                         + ", ".join(f"{x:+.4f}" for x in last)
                         + f" | {m[k]:+.4f} [{d['lo'][k]:+.4f}, {d['hi'][k]:+.4f}] | "
                         + ("yes" if d["equivalent"][k] else "no")
                         + f" | {np.mean(m[1:half + 1]):+.4f} / {np.mean(m[half + 1:k + 1]):+.4f} |")
    md = "\n".join(lines) + "\n"
    print(md)
    if a.out:
        a.out.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(rows).to_csv(a.out / "paired_cycles.csv", index=False)
        (a.out / "paired.md").write_text(md)
        plot(curves, k, a.out / "paired.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
