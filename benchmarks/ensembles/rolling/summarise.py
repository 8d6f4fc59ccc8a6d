"""The rolling-resistance study's numbers from its ensemble tables.

    python benchmarks/ensembles/rolling/summarise.py DIR      # DIR: realisations.csv of partial_tables.py

Per scene: realisations, eta_bulk at cycle 0 and at the last cycle (mean,
sd, sem), the fixed point of the one-cycle map from summary.json; per start:
the paired difference (mu_r 0.05 - mu_r 0) of eta_bulk at the last cycle
over the realisations both scenes have (realisation i of both starts from
the same deposit), mean and its 95 % interval (t distribution).
"""
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats


def main() -> int:
    d = Path(sys.argv[1])
    t = pd.read_csv(d / "realisations.csv")
    s = json.loads((d / "summary.json").read_text())
    last = int(t["cycle"].max())
    print(f"| scene | realisations | eta_bulk cycle 0 | eta_bulk cycle {last} (mean ± sem) | sd | eta_inf (map) |")
    print("|---|---|---|---|---|---|")
    for sc, g in t.groupby("scene", sort=False):
        e0 = g[g.cycle == 0]["eta_bulk"]
        e1 = g[g.cycle == last]["eta_bulk"]
        m = s["scenes"][sc].get("eta_inf_map", {})
        mp = f"{m['value']:.4f} [{m['lo']:.4f}, {m['hi']:.4f}]" if "value" in m else "–"
        print(f"| {sc} | {len(e1)} | {e0.mean():.4f} | {e1.mean():.4f} ± {e1.std(ddof=1) / np.sqrt(len(e1)):.4f} "
              f"| {e1.std(ddof=1):.4f} | {mp} |")
    for start in ("loose", "dense"):
        a = t[(t.scene == f"quick_{start}_mur0") & (t.cycle == last)].set_index("realisation")["eta_bulk"]
        b = t[(t.scene == f"quick_{start}_mur005") & (t.cycle == last)].set_index("realisation")["eta_bulk"]
        k = a.index.intersection(b.index)
        if len(k) >= 2:
            diff = (b[k] - a[k]).to_numpy()
            h = stats.t.ppf(0.975, len(diff) - 1) * diff.std(ddof=1) / np.sqrt(len(diff))
            print(f"{start}: mu_r 0.05 - 0 at cycle {last}, paired over {len(diff)} realisations: "
                  f"{diff.mean():+.4f} [{diff.mean() - h:+.4f}, {diff.mean() + h:+.4f}]")
        else:
            print(f"{start}: fewer than 2 paired realisations")
    print(f"CPU hours: {s['cpu_hours']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
