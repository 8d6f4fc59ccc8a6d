"""Run a freeze–thaw scene with a few keys changed: the variant study's runner.

    python -m ftlab.sim.ft_study scenes/quick_loose.toml --out RUN \\
        --set freeze_thaw.dilation=1.10 --set freeze_thaw.pile='"P/pile.npz"' [--quiet]

Each ``--set TABLE.KEY=VALUE`` replaces one key; VALUE is a TOML literal
(numbers, true/false, quoted strings).  The variant scene is written to
``RUN.toml`` beside the run folder (so the run's ``scene.toml`` and this file
say exactly what ran), then :func:`ftlab.sim.freeze_thaw.run_protocol` runs
it (``--resume`` continues).  A relative ``freeze_thaw.pile`` is taken
relative to the current directory.

    python -m ftlab.sim.ft_study table RUN1 RUN2 ... [--col eta_bulk]

prints a markdown table of the runs' per-cycle ``eta_bulk`` and a Mehta fit
of each (``ftlab.fit.fit_law``).
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

from ftlab.errors import InputError


def variant_scene(base: str | Path, sets: list[str]) -> dict:
    """The base scene's TOML dict with the ``TABLE.KEY=VALUE`` overrides applied."""
    data = tomllib.loads(Path(base).read_text(encoding="utf-8"))
    ft = data.get("freeze_thaw")
    if ft and ft.get("pile") and not Path(ft["pile"]).is_absolute():
        ft["pile"] = str((Path(base).parent / ft["pile"]).resolve())
    for s in sets:
        if "=" not in s:
            raise InputError(f"--set {s!r}: expected TABLE.KEY=VALUE (or seed=N, name=...)")
        path, val = s.split("=", 1)
        table, key = path.split(".", 1) if "." in path else ("", path)
        try:
            v = tomllib.loads(f"v = {val}")["v"]
        except tomllib.TOMLDecodeError:
            raise InputError(f"--set {s!r}: VALUE must be a TOML literal (quote strings)") from None
        if table == "freeze_thaw" and key == "pile" and not Path(v).is_absolute():
            v = str(Path(v).resolve())
        if table:
            data.setdefault(table, {})[key] = v
        else:
            data[key] = v
    return data


def summary(runs, col="eta_bulk") -> str:
    """Markdown: per-cycle ``col`` of each run side by side, then a Mehta fit
    (``ftlab.fit.fit_law``, unweighted) and the mean wall time per cycle."""
    import csv

    from ftlab.fit import fit_law

    series = {}
    for r in runs:
        if not (Path(r) / "cycles.csv").is_file():
            raise InputError(f"{r}: no cycles.csv (not a freeze-thaw run, or not started yet)")
        with open(Path(r) / "cycles.csv") as f:
            series[Path(r).name] = rows = list(csv.DictReader(f))
        bad = [x.get("cycle") for x in rows if x.get(col) in (None, "")]
        if bad:  # missing column, or empty cells ("not defined", e.g. eta_core in a short pile)
            raise InputError(f"{r}/cycles.csv: column {col!r} is missing or empty in cycle(s) "
                             f"{', '.join(map(str, bad[:5]))}; columns found: {', '.join(rows[0]) if rows else 'none'}")
    n = max(len(v) for v in series.values())
    out = ["| cycle | " + " | ".join(series) + " |", "|---" * (len(series) + 1) + "|"]
    for i in range(n):
        out.append(f"| {i} | " + " | ".join(f"{float(v[i][col]):.4f}" if i < len(v) else ""
                                          for v in series.values()) + " |")
    out += ["", "| run | eta0 | eta_last | sigma_v 0 -> last (d^3) | Mehta eta_inf | delta_eta | tau | s/cycle | rise mm | voids/grain | static cycles |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, v in series.items():
        x = np.array([float(r["cycle"]) for r in v])
        y = np.array([float(r[col]) for r in v])
        fit = "| – | – | –"
        if len(v) >= 4:
            try:
                rep = fit_law(x, y, law="mehta")
                pr = rep.params
                def fmt(k):
                    p = pr.get(k)
                    if p is None or p.value is None:
                        return "–"
                    return f"{p.value:.4f} ± {p.stderr:.4f}" if p.stderr is not None else f"{p.value:.4f}"

                if rep.identifiable:
                    fit = f"| {fmt('eta_inf')} | {fmt('delta_eta')} | {fmt('tau')}"
                else:  # no curvature (still linear) or no trend: the Mehta parameters mean nothing
                    fit = "| – | – | – (not identifiable)"
            except Exception as exc:  # a fit that fails is reported, not fatal
                fit = f"| fit failed: {type(exc).__name__} | | "
        cyc = v[1:]
        wall = np.mean([float(r["wall_s"]) for r in cyc]) if cyc else float("nan")
        rise = np.mean([float(r["rise_mm"]) for r in cyc]) if cyc else float("nan")
        vpg = np.mean([float(r["voids_per_grain"]) for r in cyc]) if cyc else float("nan")
        stat = f"{sum(int(r['static']) for r in cyc)}/{len(cyc)}" if cyc else "–"
        out.append(f"| {name} | {y[0]:.4f} | {y[-1]:.4f} | {float(v[0]['sigma_v']):.4f} -> "
                   f"{float(v[-1]['sigma_v']):.4f} {fit} | {wall:.0f} | {rise:.3f} | {vpg:.2f} | {stat} |")
    return "\n".join(out)


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "table":
        ap = argparse.ArgumentParser(description="markdown table of runs")
        ap.add_argument("cmd")
        ap.add_argument("runs", nargs="+")
        ap.add_argument("--col", default="eta_bulk")
        a = ap.parse_args(argv)
        try:
            print(summary(a.runs, a.col))
        except InputError as exc:
            print(f"ftlab: error: {exc}", file=sys.stderr)
            return 2
        return 0
    import tomli_w

    from ftlab.sim.freeze_thaw import run_protocol

    ap = argparse.ArgumentParser(description="run a freeze-thaw scene with keys changed")
    ap.add_argument("scene")
    ap.add_argument("--out", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    try:
        data = variant_scene(a.scene, a.set)
        out = Path(a.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        sc = out.with_name(out.name + ".toml")
        sc.write_text(tomli_w.dumps(data), encoding="utf-8")
        return int(run_protocol(sc, out, resume=a.resume, quiet=a.quiet))
    except InputError as exc:
        print(f"ftlab: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
