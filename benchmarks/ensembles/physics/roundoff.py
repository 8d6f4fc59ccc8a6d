"""Two runs of the same piles one round-off apart: η_bulk of each pile at a few cycles, and the difference.

    python benchmarks/ensembles/physics/roundoff.py A/realisations.csv B/realisations.csv [--cycles 1 5 10 15 20]

A and B are two ensembles' tables of the same starts and seeds (e.g. the same setting on two machines);
prints a Markdown table (one row per start and pile) and, per start, the sd of B − A at each cycle beside the
sd over A's piles at that cycle (how much of the scatter between piles one round-off makes); last, how many of the
rows both have are the same to the last digit (all of them for a rerun that reproduces).
"""
import argparse

import pandas as pd


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--cycles", type=int, nargs="+", default=[1, 5, 10, 15, 20])
    ap.add_argument("--labels", nargs=2, default=["A", "B"])
    x = ap.parse_args()
    a, b = pd.read_csv(x.a), pd.read_csv(x.b)
    key = ["scene", "realisation", "seed", "cycle"]
    m = a[key + ["eta_bulk"]].merge(b[key + ["eta_bulk"]], on=key, suffixes=("_a", "_b"))
    m["d"] = m["eta_bulk_b"] - m["eta_bulk_a"]
    la, lb = x.labels
    print("| start | pile | " + " | ".join(f"cycle {c}: {la} / {lb} (diff)" for c in x.cycles) + " |")
    print("|---|---|" + "---|" * len(x.cycles))
    for (sc, i), g in m.groupby(["scene", "realisation"]):
        g = g.set_index("cycle")
        cells = [f"{g.loc[c, 'eta_bulk_a']:.4f} / {g.loc[c, 'eta_bulk_b']:.4f} ({g.loc[c, 'd']:+.4f})"
                 if c in g.index else "—" for c in x.cycles]
        print(f"| {sc} | r{int(i):03d} | " + " | ".join(cells) + " |")
    print()
    print(f"| start | cycle | piles | rms of {lb} − {la} | sd over {la}'s piles |")
    print("|---|---|---|---|---|")
    for sc, g in m.groupby("scene"):
        for c in x.cycles:
            h = g[g["cycle"] == c]
            sd = a[(a["scene"] == sc) & (a["cycle"] == c)]["eta_bulk"].std()
            if len(h):
                print(f"| {sc} | {c} | {len(h)} | {(h['d'] ** 2).mean() ** 0.5:.4f} | {sd:.4f} |")
    # the same realisations to the last digit? (a rerun of the same setting on the same code: every row)
    same = int((m["eta_bulk_a"] == m["eta_bulk_b"]).sum())
    print()
    print(f"rows (pile, cycle) that both have: {len(m)}; the same eta_bulk to the last digit: {same}")
    return 0 if len(m) else 2


if __name__ == "__main__":
    raise SystemExit(main())
