"""``ftlab fit``: compaction-law fits of eta(n) tables (light module: only
argparse at import time; the fitting stack is imported by the handler)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    import argparse

    from matplotlib.figure import Figure

    from ftlab.fit.report import FitReport

LAW_CHOICES = ("mehta", "kww", "nowak", "all")

EPILOG = """\
laws:
  mehta  eta_inf - delta_eta*exp(-n/tau)                (Barker-Mehta, the paper's law)
  kww    eta_inf - delta_eta*exp(-(n/tau)**beta)        (stretched exponential)
  nowak  eta_inf - delta_eta/(1 + B*ln(1 + n/tau))      (Nowak et al. 1998)

tables: any CSV; the chain's own need no flags:
  eta.csv (ftlab images cycles)     y = eta, sigma = eta_err
  RUN/cycles.csv or RUN             y = eta_height (the bed-height packing
                                    fraction, the observable the camera has)
  ENSEMBLE/ensemble.csv or ENSEMBLE y = eta_height_mean, sigma = eta_height_sem,
                                    one fit per scene
  ENSEMBLE/realisations.csv         y = eta_height, all realisations pooled per scene

columns: x is --x-col (default 'n' if present, else 'cycle'); y is --y-col
(default: the first of eta, eta_height_mean, eta_height, eta_bulk_mean, eta_bulk
present); sigma (weights 1/sigma) is --sigma-col, used automatically: eta_err
for y = eta, <col>_sem for y = <col>_mean (--sigma-col none: unweighted).

identifiability: when an F-test does not reject a constant (p >= 0.05) the
law's tau means nothing: 'identifiable: false', a warning naming tau, and the
constant model (eta_inf = weighted mean) is reported.

examples:
  ftlab fit sample_data/eta_loose.csv --law all --plot fit_loose.png
  ftlab fit sample_data/eta_dense.csv --json --conf
  ftlab fit RUN                       # RUN/cycles.csv, eta_height
  ftlab fit RUN --y-col eta_bulk      # the bulk Voronoi packing fraction instead
  ftlab fit data.csv --x-col x --y-col y --tie delta_eta=eta_inf   # y = b1*(1-exp(-x/tau))
  ftlab fit sample_data/eta_loose.csv sample_data/eta_dense.csv --share eta_inf --plot both.png
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``ftlab fit`` to the ``ftlab`` command."""
    from ftlab.clihelp import HelpFormatter

    p = subparsers.add_parser(
        "fit",
        help="fit compaction laws (Mehta, KWW, Nowak) to eta(n) tables",
        description="Fit compaction laws to one or more eta(n) tables (CSV with a header row).\n"
        "Several tables with --share P: one global fit sharing P, tested against separate fits.",
        epilog=EPILOG,
        formatter_class=HelpFormatter,
    )
    p.add_argument("tables", nargs="+", metavar="TABLE.csv",
                   help="eta(n) table(s): CSV files, run folders, ensemble folders")
    p.add_argument("--x-col", default=None, help="x column (default: n if present, else cycle)")
    p.add_argument("--y-col", default=None,
                   help="y column (default: the first of eta, eta_height_mean, eta_height, eta_bulk_mean, "
                   "eta_bulk present)")
    p.add_argument(
        "--sigma-col",
        default=None,
        help="one-sigma error column, weights 1/sigma (default: eta_err for y eta, <col>_sem for "
        "y <col>_mean, when present; 'none' for unweighted)",
    )
    p.add_argument("--law", default="mehta", choices=LAW_CHOICES,
                   help="law to fit; 'all' fits every law and ranks them by AIC/BIC (default: mehta)")
    p.add_argument("--fix", action="append", default=[], metavar="P=V",
                   help="hold parameter P at value V (repeatable)")
    p.add_argument("--tie", action="append", default=[], metavar="P=EXPR",
                   help="tie P to an expression of the other parameters, evaluated by lmfit's "
                   "restricted evaluator, e.g. delta_eta=eta_inf (repeatable)")
    p.add_argument("--init", action="append", default=[], metavar="P=V",
                   help="start value of P instead of the automatic guess (repeatable)")
    p.add_argument("--share", action="append", default=[], metavar="P",
                   help="with several tables: one global fit in which P is common (repeatable); "
                   "reports shared vs separate (F-test, dAIC)")
    p.add_argument("--conf", action="store_true",
                   help="also compute profile confidence intervals (lmfit conf_interval, 1 and 2 sigma)")
    p.add_argument("--absolute-sigma", action="store_true",
                   help="treat sigma as absolute errors (covariance not scaled by reduced chi-square)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write a figure (data, fit, residuals): .png, .pdf or .svg")
    p.set_defaults(func=run)


def _pairs(items: list[str], what: str, numeric: bool) -> dict[str, Any]:
    from ftlab.errors import InputError

    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise InputError(f"--{what} {item!r}: expected P=VALUE, e.g. --{what} tau=3.5")
        k, v = item.split("=", 1)
        k, v = k.strip(), v.strip()
        if not k or not v:
            raise InputError(f"--{what} {item!r}: expected P=VALUE, e.g. --{what} tau=3.5")
        value: str | float = v
        if numeric:
            try:
                value = float(v)
            except ValueError:
                raise InputError(f"--{what} {item}: '{v}' is not a number") from None
        if k in out:
            raise InputError(f"--{what}: parameter '{k}' given twice")
        out[k] = value
    return out


def _check_plot_path(path: str) -> None:
    import os

    from ftlab.errors import InputError

    ext = os.path.splitext(path)[1].lower()
    if ext not in (".png", ".pdf", ".svg"):
        raise InputError(f"--plot {path}: unknown figure type '{ext or '(none)'}'; use .png, .pdf or .svg")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise InputError(f"--plot {path}: folder {parent} does not exist")
    if os.path.isdir(path):
        raise InputError(f"--plot {path}: is a folder; give a file name")
    from ftlab.outputs import check_writable

    check_writable(parent, f"--plot {path}")


def _save(fig: Figure, path: str) -> None:
    import io
    import os

    from ftlab.provenance import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format=os.path.splitext(path)[1][1:].lower(), dpi=150)
    atomic_write_bytes(path, buf.getvalue())


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from ftlab.errors import InputError
    from ftlab.fit import compare_laws, fit_global, fit_law
    from ftlab.fit.io import read_tables

    fix = _pairs(args.fix, "fix", True)
    tie = _pairs(args.tie, "tie", False)
    init = _pairs(args.init, "init", True)
    if args.plot:
        _check_plot_path(args.plot)
    data, labels, tables, ycols = [], [], [], []
    for t in args.tables:
        for lab, series, ycol in read_tables(t, x_col=args.x_col, y_col=args.y_col, sigma_col=args.sigma_col):
            data.append(series)
            labels.append(lab)
            tables.append(t)
            ycols.append(ycol)
    if len(set(labels)) < len(labels):
        labels = [f"{t}:{lab}" if ":" in lab else str(t) for t, lab in zip(tables, labels)]
    from ftlab.mpltext import literal

    # user text goes into the figure as typed (no mathtext)
    xlabel = literal(args.x_col) or "cycle n"
    ylabel = literal(ycols[0]) if args.y_col and args.y_col != "eta" else r"packing fraction $\eta$"
    out = sys.stdout

    if args.share:
        if len(data) < 2:
            raise InputError("--share needs at least two tables (or an ensemble table of several scenes): one global fit over several series")
        if args.law == "all":
            raise InputError("--share with --law all is not supported; choose one law")
        if init:
            raise InputError("--init is not supported with --share (start values come from the separate fits)")
        if args.conf:
            print("ftlab fit: note: --conf is ignored for a global fit", file=sys.stderr)
        rep = fit_global(data, law=args.law, share=args.share, labels=labels, fix=fix, tie=tie,
                         absolute_sigma=args.absolute_sigma)
        d = rep.to_dict()
        d["tables"] = [str(t) for t in tables]
        d["y_cols"] = ycols
        if args.json:
            print(json.dumps(d, indent=2), file=out)
        else:
            print(rep.table(), file=out)
        if args.plot:
            from ftlab.fit.plot import plot_global

            ax = plot_global(rep, data, xlabel=xlabel, ylabel=ylabel)
            _save(cast("Figure", ax.figure), args.plot)
            print(f"ftlab fit: wrote {args.plot}", file=sys.stderr)
        return 0

    results = []
    for (x, y, s), lab, table in zip(data, labels, tables):
        if args.law == "all":
            if init:
                raise InputError("--init is not supported with --law all (parameters differ between laws)")
            reps = compare_laws(x, y, s, absolute_sigma=args.absolute_sigma, label=lab, fix=fix, tie=tie)
            if args.conf:
                from ftlab.fit.core import _add_ci

                for r in reps:
                    _add_ci(r)
            results.append((table, reps))
        else:
            r = fit_law(x, y, s, law=args.law, fix=fix, tie=tie, conf_interval=args.conf,
                        init=init or None, absolute_sigma=args.absolute_sigma, label=lab)
            results.append((table, [r]))

    objs = []
    for (table, reps), ycol, lab in zip(results, ycols, labels):
        d = reps[0].to_dict()
        d["table"] = str(table)
        d["series"] = lab
        d["y_col"] = ycol
        if args.law == "all":
            d["ranking"] = _ranking(reps)
            d["fits"] = [r.to_dict() for r in reps]
        objs.append(d)
    if args.json:
        print(json.dumps(objs[0] if len(objs) == 1 else {"fits": objs}, indent=2), file=out)
    else:
        blocks = []
        for (table, reps), ycol, lab in zip(results, ycols, labels):
            text = [f"{lab}: y = {ycol}"]
            if args.law == "all":
                text.append(_ranking_table(table, reps))
            text += [r.table() for r in reps]
            blocks.append("\n".join(text))
        print("\n\n".join(blocks), file=out)
    if args.plot:
        from ftlab.fit.plot import plot_fit, plot_many

        if len(results) == 1:
            x, y, s = data[0]
            ax = plot_fit(results[0][1], x, y, s, xlabel=xlabel, ylabel=ylabel, title=labels[0])
        else:
            ax = plot_many([r[1][0] for r in results], data, labels, xlabel=xlabel, ylabel=ylabel)
        _save(cast("Figure", ax.figure), args.plot)
        print(f"ftlab fit: wrote {args.plot}", file=sys.stderr)
    return 0


def _ranking(reps: list[FitReport]) -> list[dict[str, Any]]:
    import math

    best = reps[0].aic
    rows = []
    aics = [r.aic for r in reps]
    finite = [a for a in aics if a is not None]
    weights = None
    if finite and best is not None:
        z = sum(math.exp(-(a - best) / 2) for a in finite)
        weights = [None if a is None else math.exp(-(a - best) / 2) / z for a in aics]
    for i, r in enumerate(reps):
        rows.append(
            {
                "rank": i + 1,
                "law": r.law,
                "model": r.model,
                "aic": r.aic,
                "bic": r.bic,
                "delta_aic": None if (r.aic is None or best is None) else r.aic - best,
                "akaike_weight": None if weights is None else weights[i],
                "identifiable": r.identifiable,
                "nvarys": r.nvarys,
            }
        )
    return rows


def _ranking_table(table: str, reps: list[FitReport]) -> str:
    rows = _ranking(reps)
    lines = [f"{table}: laws ranked by AIC (lower is better)",
             f"  {'rank':<5}{'law':<8}{'AIC':>10}{'dAIC':>8}{'BIC':>10}{'weight':>8}  identifiable"]
    for r in rows:
        aic = "—" if r["aic"] is None else f"{r['aic']:.2f}"
        bic = "—" if r["bic"] is None else f"{r['bic']:.2f}"
        da = "—" if r["delta_aic"] is None else f"{r['delta_aic']:.2f}"
        w = "—" if r["akaike_weight"] is None else f"{r['akaike_weight']:.2f}"
        ident = "yes" if r["identifiable"] else ("no (constant)" if r["model"] == "constant" else "no")
        lines.append(f"  {r['rank']:<5}{r['law']:<8}{aic:>10}{da:>8}{bic:>10}{w:>8}  {ident}")
    return "\n".join(lines)
