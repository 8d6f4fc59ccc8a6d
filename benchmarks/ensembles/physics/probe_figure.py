"""Issue 16: the dense-start probes (probe_dense.sh) beside the shipped setting, paired by pile.

    python benchmarks/ensembles/physics/probe_figure.py --reference shipped=RUNS/ens16_g099_mur0_dry \\
        --probe pore=RUNS/probe16_pore --probe wall=RUNS/probe16_wall ... --out DEST [--cycles 6]

For each probe: over the piles it shares with the reference (same start packing, `ftlab.ensemble.study.collect`),
η_bulk(n) − η_bulk,ref(n) pile by pile, its mean with a 95 % t interval per cycle, and the heave against its
bound (median over the piles' cycles). DEST gets probes.csv (one row per probe and cycle), probes.md (the last
cycle) and probes.png: left, the paired difference against the cycle; right, the loss of η over the cycles
(η0 − η_last, > 0 = loosened) against rise/bound, the reference included, with the paper's simulated dense
start after as many cycles (Δη −0.005, τ 5.0: DESIGN.md) as a dotted line.
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from ftlab.ensemble import stats as S  # noqa: E402
from ftlab.ensemble.study import collect  # noqa: E402
from ftlab.errors import FtlabError  # noqa: E402


def _pair(text):
    label, _, path = text.partition("=")
    if not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LABEL=DIR")
    return label, Path(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=_pair, required=True, metavar="LABEL=DIR")
    ap.add_argument("--probe", type=_pair, action="append", required=True, metavar="LABEL=DIR")
    ap.add_argument("--start", default="paper_dense")
    ap.add_argument("--cycles", type=int, default=None)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    import pandas as pd

    ref_lab, ref_dir = a.reference
    rows, last = [], []
    for lab, d in a.probe:
        try:
            t, k = collect([(ref_lab, ref_dir, None), (lab, d, None)], a.cycles, starts=[a.start])
        except FtlabError as exc:   # a probe that has not reached the cycles on 2 piles yet: left out, named
            print(f"probe_figure: probe '{lab}' left out: {exc}", file=sys.stderr)
            continue
        piv = {s: g.pivot(index="realisation", columns="cycle", values="eta_bulk").sort_index()
               for s, g in t.groupby("setting")}
        pdiff = S.paired_difference(piv[ref_lab].to_numpy(), piv[lab].to_numpy())
        n = len(piv[lab])
        for c in range(k + 1):
            rows.append({"probe": lab, "cycle": c, "n": n, "diff_mean": float(pdiff["mean"][c]),
                         "diff_lo": float(pdiff["lo"][c]), "diff_hi": float(pdiff["hi"][c])})
        for s in (ref_lab, lab):
            g = t[(t["setting"] == s) & (t["cycle"] > 0)]
            ratio = float(np.median(g["rise_mm"] / g["rise_bound_mm"]))
            e = piv[s].to_numpy()
            last.append({"probe": lab, "setting": s, "n": n, "cycles": k, "eta0": float(e[:, 0].mean()),
                         "eta_last": float(e[:, -1].mean()), "loss": float((e[:, 0] - e[:, -1]).mean()),
                         "loss_sd": float((e[:, 0] - e[:, -1]).std(ddof=1)) if n > 1 else np.nan,
                         "rise_over_bound": ratio,
                         "diff_last": rows[-1]["diff_mean"] if s == lab else 0.0,
                         "diff_lo": rows[-1]["diff_lo"] if s == lab else np.nan,
                         "diff_hi": rows[-1]["diff_hi"] if s == lab else np.nan})
    if not rows:
        print("probe_figure: no probe has 2 piles at the cycles asked for", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    pr = pd.DataFrame(rows)
    pr.to_csv(a.out / "probes.csv", index=False)
    lt = pd.DataFrame(last)
    lt.to_csv(a.out / "probes_last.csv", index=False)
    md = [f"Dense start ({a.start}), paired by pile with `{ref_lab}`; η0 − η_last > 0 means it loosened.", "",
          "| probe | piles | cycles | η0 | η_last | η0 − η_last (sd) | probe − ref at the last cycle [95 %] | rise/bound (median) |",
          "|---|---|---|---|---|---|---|---|"]
    for r in last:
        iv = "" if r["setting"] == ref_lab else f"{r['diff_last']:+.4f} [{r['diff_lo']:+.4f}, {r['diff_hi']:+.4f}]"
        md.append(f"| {r['setting']}{' (ref)' if r['setting'] == ref_lab else ''} | {r['n']} | {r['cycles']} | "
                  f"{r['eta0']:.4f} | {r['eta_last']:.4f} | {r['loss']:+.4f} ({r['loss_sd']:.4f}) | {iv} | "
                  f"{r['rise_over_bound']:.2f} |")
    (a.out / "probes.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    colour = {ref_lab: "k"}
    for lab, g in pr.groupby("probe", sort=False):
        line, = ax.plot(g["cycle"], g["diff_mean"], marker="o", ms=3, label=f"{lab} (n={g['n'].iloc[0]})")
        colour[lab] = line.get_color()     # the same colour for the probe in both panels
        ax.fill_between(g["cycle"], g["diff_lo"], g["diff_hi"], alpha=0.15, color=colour[lab])
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("cycle")
    ax.set_ylabel(f"η_bulk − η_bulk[{ref_lab}], same pile")
    ax.legend(fontsize=8)
    ax.set_title("dense start: each probe against the shipped ice")
    seen = set()
    for r in last:
        if r["setting"] == ref_lab and ref_lab in seen:
            continue
        seen.add(r["setting"])
        bx.errorbar(r["rise_over_bound"], r["loss"], yerr=r["loss_sd"], fmt="o", capsize=3,
                    color=colour[r["setting"]])
        bx.annotate(r["setting"], (r["rise_over_bound"], r["loss"]), fontsize=8, xytext=(4, 4),
                    textcoords="offset points")
    # the paper's simulated dense start (DESIGN.md: delta eta -0.005, tau 5.0) after as many cycles
    k = int(last[0]["cycles"])
    paper = 0.005 * (1.0 - np.exp(-k / 5.0))
    bx.axhline(paper, color="g", lw=0.8, ls=":")
    bx.annotate(f"paper's simulation after {k} cycles ({paper:.4f})", (bx.get_xlim()[0], paper), fontsize=7,
                color="g", xytext=(2, 3), textcoords="offset points")
    bx.axvline(1.0, color="r", lw=0.8, ls="--")
    bx.axhline(0, color="k", lw=0.8)
    bx.set_xlabel("rise / heave bound (median over cycles)")
    bx.set_ylabel("η0 − η_last (> 0: loosened)")
    bx.set_title("loosening against the heave")
    fig.tight_layout()
    fig.savefig(a.out / "probes.png", dpi=110)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
