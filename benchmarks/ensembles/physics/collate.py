"""Issue 16 item 2: collate the ensembles of a study over a cycling setting.

    python benchmarks/ensembles/physics/collate.py --ensemble mur0=RUNS/ens_water_mur0_dry:0 \\
        --ensemble mur0.05=RUNS/ens_water_mur0.05_dry:0.05 ... --out DEST [--cycles K] [--bootstrap B]

Each ``--ensemble LABEL=DIR[:VALUE]`` is one ensemble folder (running,
stopped or finished), every one started from the same piles (``ftlab
ensemble --piles-from``); VALUE is the knob's number for the slope
dη∞/dVALUE (leave it out for settings off the line, e.g. wet). Uses the
realisations of each start that reached K cycles in every setting
(``ftlab.ensemble.study``). DEST gets study.csv (one row per start and
setting), study.json, study.md and study.png (each start's mean η(n) per setting
with its band, and η∞ against the value).
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from ftlab.ensemble.study import collect, markdown, summarise_study  # noqa: E402


def parse(text):
    label, _, rest = text.partition("=")
    path, _, value = rest.rpartition(":") if ":" in rest else (rest, "", "")
    return label, Path(path), (float(value) if value else None)


def _nulls(o):
    """``o`` with every non-finite float (NaN: not identifiable, not given) as None."""
    import math

    import numpy as np

    if isinstance(o, dict):
        return {k: _nulls(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_nulls(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ensemble", action="append", required=True, type=parse, metavar="LABEL=DIR[:VALUE]")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cycles", type=int, default=None)
    ap.add_argument("--bootstrap", type=int, default=400)
    ap.add_argument("--reference", action="append", default=[], metavar="START=ETA",
                    help="a level to compare a start's eta_inf with in study.png (e.g. the paper's); repeatable")
    a = ap.parse_args()
    reference = {}
    for text in a.reference:
        start, _, value = text.partition("=")
        try:
            reference[start] = float(value)
        except ValueError:
            ap.error(f"--reference {text!r}: expected START=ETA, e.g. paper_loose=0.594")
    table, k = collect(a.ensemble, a.cycles)
    s = summarise_study(table, n_boot=a.bootstrap)
    s["ensembles"] = {lab: str(d) for lab, d, _ in a.ensemble}
    if reference:
        s["reference"] = reference
    a.out.mkdir(parents=True, exist_ok=True)
    import pandas as pd

    pd.DataFrame(s["rows"]).to_csv(a.out / "study.csv", index=False)
    # strict JSON: what is not identifiable (a flat start's eta_inf, a setting with no knob value) is null
    (a.out / "study.json").write_text(json.dumps(_nulls(s), indent=1, default=float, allow_nan=False) + "\n")
    from ftlab.ensemble.figures import write_study_figure

    write_study_figure(table, s, a.out, reference=reference)
    md = markdown(s)
    (a.out / "study.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
