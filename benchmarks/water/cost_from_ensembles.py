"""The water's cost per cycle at paper scale, from two ensembles that ran side by side.

    python benchmarks/water/cost_from_ensembles.py --dry RUNS/ens16_g099_mur0_dry --wet RUNS/ens16_g099_mur0_wet \\
        --since 2026-12-24T16:53 --until 2026-12-24T17:31 --out benchmarks/water/results_cost_paper_ensembles.csv

Every cycle row (cycle > 0) of every realisation, each realisation in its own process (`cpu_s`: that process's
CPU seconds for the cycle), restricted with ``--since`` (and ``--until``) to the cycles that ended in a window
in which the two ensembles shared the machine's load (each ran one worker, side by side). Per ensemble
and start: the median CPU s per cycle, the median settle steps (in the scene's dt; deterministic, not load),
and the median CPU s of the void phase and of the settle (the cycle's CPU split by its wall-clock phase
shares). The wet / dry ratio is printed.
"""
import argparse
import datetime as dt
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.provenance import cpu_model  # noqa: E402


def cycles(ens: Path, since: float, until: float) -> pd.DataFrame:
    rows = []
    for f in sorted((ens / "runs").glob("*/r*/out/cycles.csv")):
        t = pd.read_csv(f)
        t = t[t["cycle"] > 0].copy()
        if not len(t):
            continue
        # when each cycle ended: the file's mtime is the last one's; the others by their wall seconds before it
        end = f.stat().st_mtime - t["wall_s"][::-1].cumsum()[::-1].shift(-1, fill_value=0.0)
        t = t[(end.to_numpy() >= since) & (end.to_numpy() <= until)]
        t["start"] = f.parts[-4]
        t["realisation"] = f.parts[-3]
        rows.append(t)
    if not rows:
        raise SystemExit(f"cost_from_ensembles: {ens}: no cycle ended in the given window")
    t = pd.concat(rows, ignore_index=True)
    wall = t[["t_voids_s", "t_freeze_s", "t_hold_s", "t_thaw_s", "t_settle_s", "t_measure_s"]].sum(axis=1)
    t["cpu_void_s"] = t["cpu_s"] * (t["t_freeze_s"] + t["t_hold_s"] + t["t_thaw_s"]) / wall
    t["cpu_settle_s"] = t["cpu_s"] * t["t_settle_s"] / wall
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry", type=Path, required=True)
    ap.add_argument("--wet", type=Path, required=True)
    ap.add_argument("--since", required=True, help="ISO time (UTC), e.g. 2026-12-24T16:52")
    ap.add_argument("--until", default=None, help="ISO time (UTC); default: now")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    def utc(text):
        return dt.datetime.fromisoformat(text).replace(tzinfo=dt.timezone.utc).timestamp()

    since = utc(a.since)
    until = utc(a.until) if a.until else float("inf")
    out = []
    med = {}
    for lab, ens in (("dry", a.dry), ("wet", a.wet)):
        t = cycles(ens, since, until)
        for start, g in [("all", t), *t.groupby("start")]:
            r = {"setting": lab, "start": start, "cycles": len(g), "realisations": g["realisation"].nunique(),
                 "median_cpu_s": float(np.median(g["cpu_s"])),
                 "median_cpu_void_s": float(np.median(g["cpu_void_s"])),
                 "median_cpu_settle_s": float(np.median(g["cpu_settle_s"])),
                 "median_settle_steps": float(np.median(g["settle_steps"])),
                 "since_utc": a.since, "until_utc": a.until or "", "cpu": cpu_model()}
            out.append(r)
            med[(lab, start)] = r
    a.out.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(out).to_csv(a.out, index=False)
    print(pd.DataFrame(out).drop(columns=["since_utc", "until_utc", "cpu"]).to_string(index=False))
    w, d = med[("wet", "all")], med[("dry", "all")]
    print(f"wet / dry, median CPU s per cycle: {w['median_cpu_s'] / d['median_cpu_s']:.3f}; "
          f"settle steps: {w['median_settle_steps'] / d['median_settle_steps']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
