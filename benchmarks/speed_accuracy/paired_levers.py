"""Paired comparison of freeze–thaw settings: the same piles, old and new setting.

    python benchmarks/speed_accuracy/paired_levers.py --out DIR --cycles 4 \\
        --pile quick_loose=P1.npz --pile quick_loose=P2.npz ... \\
        --setting base= --setting cheap="void_dt_factor=2 settle_dt_factor=2" [--workers 2]

Each ``--pile SCENE=PILE`` is one pile of ``scenes/SCENE.toml`` (e.g. made by
``ftlab sim pile`` with another seed); every setting runs ``--cycles``
cycles from every pile (``ftlab.sim.freeze_thaw.run_protocol`` with
``freeze_thaw.pile`` set), so the pile-to-pile scatter cancels in the
difference.  The first setting is the reference.

With ``--reference ENSEMBLE_DIR`` (a folder of ``ftlab ensemble``) the piles
are that ensemble's realisations (``runs/SCENE/rNNN/out/pile/pile.npz``, each
with its own realisation scene) and the reference arm is the ensemble's own
run from that pile (its ``cycles.csv``, first ``--cycles`` cycles), so only
the other settings are run; a realisation whose reference has not reached
``--cycles`` yet has its other settings run but is left out of the
statistics.  ``--scene`` picks the ensemble's scenes (default: all).
Printed and written to
``DIR/paired.csv`` / ``DIR/summary.json``: per scene and setting, CPU
seconds of the cycles per run (median), eta_bulk after the last cycle, and
the paired mean difference from the reference with its 95 % interval
(Student t over piles), also after each cycle in ``DIR/per_cycle.csv``.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def parse_setting(text):
    name, _, kv = text.partition("=")
    out = {}
    for item in kv.split():
        k, _, v = item.partition("=")
        out[k] = tomllib.loads(f"x = {v}")["x"]
    return name, out


def scene_text(scene, pile, cycles, keys, path=None):
    """The scene's TOML (``scenes/SCENE.toml`` or ``path``) with [freeze_thaw]
    pile, cycles and ``keys`` set."""
    import tomli_w

    d = tomllib.loads(Path(path or REPO / "scenes" / f"{scene}.toml").read_text())
    ft = d.setdefault("freeze_thaw", {})
    ft.update(keys, pile=str(Path(pile).resolve()), cycles=int(cycles), write_cells=False)
    return tomli_w.dumps(d)


def run_one(job):
    from ftlab.sim.freeze_thaw import run_protocol

    out, text = job
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    toml = out.with_suffix(".toml")
    toml.write_text(text)
    if not (out / "manifest.json").exists() or not json.loads((out / "manifest.json").read_text())["complete"]:
        run_protocol(toml, out, resume=out.exists(), quiet=True)
    rows = list(csv.DictReader(open(out / "cycles.csv")))
    return str(out), [(int(r["cycle"]), float(r["eta_bulk"]), float(r["cpu_s"] or 0)) for r in rows]


def t95(n):
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1)) if n > 1 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--cycles", type=int, default=4)
    ap.add_argument("--pile", action="append", default=[], help="SCENE=PILE.npz")
    ap.add_argument("--reference", help="an ftlab ensemble folder: its piles, and its runs as the reference arm")
    ap.add_argument("--scene", action="append", help="with --reference: the ensemble's scenes to use")
    ap.add_argument("--first", type=int, help="with --reference: only each scene's first N realisations")
    ap.add_argument("--setting", action="append", required=True, help='NAME="KEY=V KEY=V" (first = reference)')
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--table-only", action="store_true",
                    help="run nothing: the statistics from the runs' cycles.csv as they are now")
    ap.add_argument("--tables-out", help="write summary.json, per_cycle.csv, paired.csv here (default: --out)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    settings = [parse_setting(s) for s in a.setting]
    piles = [p.split("=", 1) for p in a.pile]
    if not piles and not a.reference:
        ap.error("give --pile SCENE=PILE (one or more) or --reference ENSEMBLE_DIR")
    jobs, keys, given = [], [], {}
    if a.reference:
        # the ensemble's realisations: pile, realisation scene, and reference run
        for rdir in sorted(Path(a.reference).glob("runs/*/r[0-9][0-9][0-9]")):
            scene = rdir.parent.name
            pile = rdir / "out" / "pile" / "pile.npz"
            if (a.scene and scene not in a.scene) or not pile.exists():
                continue
            if a.first is not None and int(rdir.name[1:]) >= a.first:
                continue
            k = len(piles)
            piles.append([scene, str(pile)])
            rows = list(csv.DictReader(open(rdir / "out" / "cycles.csv"))) if (rdir / "out" / "cycles.csv").exists() else []
            given[(scene, k, settings[0][0])] = [(int(r["cycle"]), float(r["eta_bulk"]), float(r["cpu_s"] or 0))
                                                 for r in rows if int(r["cycle"]) <= a.cycles]
            for name, kv in settings[1:]:
                run = out / f"{scene}_{rdir.name}_{name}"
                jobs.append((str(run), scene_text(scene, pile, a.cycles, kv, path=rdir / "scene.toml")))
                keys.append((scene, k, name))
        keys_all = list(given) + keys
    else:
        for k, (scene, pile) in enumerate(piles):
            for name, kv in settings:
                # named by the pile's folder (or file), so that a later call with more piles reuses it
                tag = Path(pile).parent.name if Path(pile).name == "pile.npz" else Path(pile).stem
                run = out / f"{scene}_{tag}_{name}"
                jobs.append((str(run), scene_text(scene, pile, a.cycles, kv)))
                keys.append((scene, k, name))
        keys_all = keys
    if a.table_only:
        res = {}
        for run, _ in jobs:
            f = Path(run) / "cycles.csv"
            rows = list(csv.DictReader(open(f))) if f.exists() else []
            res[run] = [(int(r["cycle"]), float(r["eta_bulk"]), float(r["cpu_s"] or 0)) for r in rows]
    else:
        with ProcessPoolExecutor(a.workers) as ex:
            res = dict(ex.map(run_one, jobs))
    series = dict(given)
    series.update({key: res[j[0]] for key, j in zip(keys, jobs)})
    # a pile counts only where every setting has all its cycles (the reference may still be running)
    done = {k for s, k, _ in keys_all
            if all(len(series[(s, k, name)]) == a.cycles + 1 for name, _ in settings)}
    if len(done) < len(piles):
        print(f"# {len(piles) - len(done)} of {len(piles)} piles left out: a setting has not reached "
              f"cycle {a.cycles} yet", file=sys.stderr)
    keys = [key for key in keys_all if key[1] in done]
    jobs = [(str(key), None) for key in keys]
    res = {str(key): series[key] for key in keys}
    eta = {key: np.array([e for c, e, _ in series[key]]) for key in keys}
    cpu = {key: sum(x for c, _, x in series[key] if c > 0) for key in keys}
    ref = settings[0][0]
    summary, lines = [], []
    per_cycle = []
    for scene in dict.fromkeys(s for s, _ in piles):
        ks = sorted({k for s, k, _ in keys if s == scene})
        if not ks:
            continue
        for name, kv in settings:
            e = np.array([eta[(scene, k, name)][-1] for k in ks])
            r = np.array([eta[(scene, k, ref)][-1] for k in ks])
            d = e - r
            n = len(d)
            half = t95(n) * d.std(ddof=1) / np.sqrt(n) if n > 1 else float("nan")
            c = np.median([cpu[(scene, k, name)] for k in ks])
            c_ref = np.median([cpu[(scene, k, ref)] for k in ks])
            summary.append({"scene": scene, "setting": name, "keys": kv, "piles": n,
                            "cpu_s_per_run": float(c), "cost_vs_ref": float(c / c_ref),
                            "eta0_mean": float(np.mean([eta[(scene, k, name)][0] for k in ks])),
                            "eta_last_mean": float(e.mean()),
                            "eta_last_sd": float(e.std(ddof=1)) if n > 1 else None,  # one pile: no spread
                            "diff_mean": float(d.mean()), "diff_ci95_half": float(half) if n > 1 else None,
                            "diffs": [float(x) for x in d]})
            for cyc in range(a.cycles + 1):
                dc = np.array([eta[(scene, k, name)][cyc] - eta[(scene, k, ref)][cyc] for k in ks])
                per_cycle.append({"scene": scene, "setting": name, "cycle": cyc, "diff_mean": dc.mean(),
                                  "diff_ci95_half": t95(n) * dc.std(ddof=1) / np.sqrt(n) if n > 1 else ""})
    lines.append(f"| scene | setting | piles | CPU s/run | cost vs ref | η after {a.cycles} (mean ± sd) "
                 "| − ref, paired (mean ± 95 % half-width) |")
    lines.append("|---|---|---|---|---|---|---|")
    def pm(v, fmt):  # "± v", or nothing with one pile (no spread to give)
        return "" if v is None else f" ± {v:{fmt}}"

    for s in summary:
        lines.append(f"| {s['scene']} | {s['setting']} | {s['piles']} | {s['cpu_s_per_run']:.0f} | "
                     f"{s['cost_vs_ref']:.2f} | {s['eta_last_mean']:.4f}{pm(s['eta_last_sd'], '.4f')} | "
                     f"{s['diff_mean']:+.4f}{pm(s['diff_ci95_half'], '.4f')} |")
    out = Path(a.tables_out) if a.tables_out else out
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    with open(out / "per_cycle.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(per_cycle[0]))
        w.writeheader()
        w.writerows(per_cycle)
    with open(out / "paired.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scene", "pile", "setting", "cycle", "eta_bulk", "cpu_s"])
        for key, j in zip(keys, jobs):
            for c, e, x in res[j[0]]:
                w.writerow([key[0], piles[key[1]][1], key[2], c, repr(e), repr(x)])
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
