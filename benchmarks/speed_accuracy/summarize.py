"""Summarise a speed-accuracy sweep: CPU time against the change in eta.

    python benchmarks/speed_accuracy/summarize.py SWEEP_OUT [--ref KEY=VALUE ...] [--plot FILE]

Groups the runs of ``SWEEP_OUT/results.csv`` by their overridden keys (the
seed aside), and prints, per setting: runs, wall seconds per run (median),
eta_bulk at cycle 0 and at the last cycle (mean and seed-to-seed standard
deviation), the change over the run, and the differences from the reference
setting (the most accurate one: by default the smallest time step) with the
standard error of that difference, so that a bias can be told from scatter.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd


def summarize(out: Path, ref: dict | None = None) -> pd.DataFrame:
    res = pd.read_csv(out / "results.csv")
    res = res[res["status"] == "done"].copy()
    keys = [c for c in res.columns if "." in c and c != "seed" and res[c].nunique() > 1]
    rows = []
    for vals, g in res.groupby(keys, dropna=False):
        vals = vals if isinstance(vals, tuple) else (vals,)
        row = dict(zip(keys, vals))
        row["runs"] = len(g)
        row["wall_s"] = float(np.median(g["wall_s"]))
        for col in ("eta_bulk_0", "eta_bulk_final"):
            row[col] = float(g[col].mean())
            row[col + "_sd"] = float(g[col].std(ddof=1)) if len(g) > 1 else float("nan")
        d = g["eta_bulk_final"] - g["eta_bulk_0"]
        row["d_eta"] = float(d.mean())
        row["d_eta_sd"] = float(d.std(ddof=1)) if len(g) > 1 else float("nan")
        rows.append(row)
    t = pd.DataFrame(rows)
    if ref is None:
        ref = {"time.dt_fraction": t["time.dt_fraction"].min()} if "time.dt_fraction" in t else {}
    mask = np.ones(len(t), bool)
    for k, v in ref.items():
        mask &= np.isclose(t[k].astype(float), float(v)) if k in t else mask
    if "contact.kn" in t:
        base_kn = t.loc[mask, "contact.kn"].dropna()
        mask &= t["contact.kn"].isna() if base_kn.empty else np.isclose(t["contact.kn"], base_kn.iloc[0])
    r = t[mask].iloc[0]
    for col in ("eta_bulk_final", "d_eta"):
        t[f"{col}_minus_ref"] = t[col] - r[col]
        t[f"{col}_minus_ref_se"] = np.sqrt((t[f"{col}_sd"] ** 2 + r[f"{col}_sd"] ** 2) / t["runs"])
    t["cost_vs_ref"] = t["wall_s"] / r["wall_s"]
    return t


def markdown(t: pd.DataFrame) -> str:
    """The table for docs/speed_accuracy.md."""
    keys = [c for c in t.columns if "." in c and not c.endswith(("_se", "_sd"))]
    head = keys + ["runs", "wall s/run", "cost vs ref", "eta0", "eta last", "change", "change - ref"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in t.iterrows():
        cells = [("" if pd.isna(r[k]) else f"{r[k]:g}") for k in keys]
        cells += [f"{int(r['runs'])}", f"{r['wall_s']:.0f}", f"{r['cost_vs_ref']:.2f}",
                  f"{r['eta_bulk_0']:.4f} ± {r['eta_bulk_0_sd']:.4f}",
                  f"{r['eta_bulk_final']:.4f} ± {r['eta_bulk_final_sd']:.4f}",
                  f"{r['d_eta']:+.4f} ± {r['d_eta_sd']:.4f}",
                  f"{r['d_eta_minus_ref']:+.4f} ± {r['d_eta_minus_ref_se']:.4f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--plot", type=Path, default=None)
    a = ap.parse_args()
    t = summarize(a.out)
    pd.set_option("display.width", 200)
    print(markdown(t))
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 4))
        err = t["d_eta_minus_ref"]
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.errorbar(t["wall_s"], err, yerr=t["d_eta_minus_ref_se"], fmt="o", capsize=3)
        for _, row in t.iterrows():
            lab = ", ".join(f"{k.split('.')[-1]}={row[k]:g}" for k in t.columns
                            if "." in k and not k.endswith("_se") and pd.notna(row[k])
                            and k.split(".")[0] in ("time", "contact"))
            ax.annotate(lab, (row["wall_s"], row["d_eta_minus_ref"]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_xlabel("wall seconds per run (1 core)")
        ax.set_ylabel("change in eta over the run - reference (±1 s.e.)")
        ax.set_title("quick scene: cost against accuracy")
        fig.tight_layout()
        fig.savefig(a.plot, dpi=120)
    (a.out / "summary.json").write_text(json.dumps(t.to_dict(orient="records"), indent=1, default=float))


if __name__ == "__main__":
    main()
