"""The ensemble tables of a running (or stopped) ensemble, from what it has so far.

`ftlab ensemble` writes realisations.csv, ensemble.csv and summary.json when
a call ends, over the realisations that finished every cycle. A long
ensemble stopped with a session keeps its run folders (``--resume`` goes
on); this writes the same three tables now, over the realisations that
have reached ``--cycles K`` cycles, each cut at cycle K:

    python benchmarks/ensembles/partial_tables.py ENSEMBLE_DIR --out DEST [--cycles K] [--bootstrap B]
        [--min-realisations M]

DEST gets realisations.csv, ensemble.csv, summary.json (with "partial":
the cycles used and, per scene, how many realisations had reached them)
and nothing else, so it can be committed beside the command that made it.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.ensemble import folder as F  # noqa: E402
from ftlab.ensemble.tables import write_tables  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ensemble", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cycles", type=int, default=None,
                    help="cycles to use (default: the largest K that at least 2 realisations of every scene reached)")
    ap.add_argument("--bootstrap", type=int, default=400)
    ap.add_argument("--min-realisations", type=int, default=2,
                    help="realisations of every scene that must reach the cycles (default 2, what the "
                         "statistics need; 1 writes the rows of a first realisation, its statistics refused by name)")
    a = ap.parse_args()
    plan = F.read_plan(a.ensemble)
    scenes = [(s["name"], s["cycles"]) for s in plan["scenes"]]
    done = {}
    for name, _ in scenes:
        for i in range(int(plan["realisations"])):
            rd = F.run_dir(a.ensemble, name, i)
            if (rd / "scene.toml").exists():
                done[(name, i)] = F.cycles_done(rd)
    if a.cycles is None:
        ks = []
        for name, _ in scenes:
            c = sorted((v for (n, _), v in done.items() if n == name), reverse=True)
            m = a.min_realisations
            ks.append(c[m - 1] if len(c) >= m else -1)
        a.cycles = min(ks)
    if a.cycles < 1:
        print(f"{a.ensemble}: fewer than {a.min_realisations} realisation(s) of some scene have a cycle yet",
              file=sys.stderr)
        return 2
    import tomllib

    real, reached = [], {}
    for (name, i), k in sorted(done.items(), key=lambda t: (t[0][0], t[0][1])):
        if k >= a.cycles:
            rd = F.run_dir(a.ensemble, name, i)
            seed = tomllib.loads((rd / "scene.toml").read_text())["seed"]
            real.append((name, i, seed, rd, a.cycles))
            reached[name] = reached.get(name, 0) + 1
    short = [name for name, _ in scenes if reached.get(name, 0) < a.min_realisations]
    if short:
        print(f"{a.ensemble}: fewer than {a.min_realisations} realisation(s) of {', '.join(short)} have "
              f"{a.cycles} cycles yet; no tables written", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    s = write_tables(a.out, real, n_boot=a.bootstrap,
                     extra={"partial": {"cycles": a.cycles, "realisations_reached": reached,
                                        "realisations_planned": int(plan["realisations"]),
                                        "cycles_planned": {n: c for n, c in scenes}}})
    for name, v in s["scenes"].items():
        e = v.get("eta_inf_mehta", {})
        print(f"{name}: {v['n_realisations']} realisations x {a.cycles} cycles; eta_inf (Mehta of the mean) "
              + (f"{e['value']:.4f} [{e['lo']:.4f}, {e['hi']:.4f}]" if "value" in e else e.get("error", "?")))
    print(f"CPU hours in these realisations: {s['cpu_hours']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
