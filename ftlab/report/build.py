"""``build_report``: experiment series and simulation runs -> one HTML page.

The page (``DIR/report.html``) is self-contained; its figures are also in
``DIR/figures/`` (PNG, PDF) and its numbers in ``DIR/tables/`` (CSV), and
``DIR/report.json`` records the inputs' checksums. Sections whose input is
missing are left out with a note; the flags (capped settles, rejected frames,
undetermined τ) and a verdict per comparison head the page.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
from html import escape
from pathlib import Path

import numpy as np
import pandas as pd

import ftlab
from ftlab.errors import FtlabError, InputError
from ftlab.provenance import atomic_write_text, versions, write_json
from ftlab.reference import PAPER, mehta_reference
from ftlab.report import figures as F
from ftlab.report import flags as FL
from ftlab.report import html as H
from ftlab.report.inputs import (
    MEHTA_PARAMS,
    ExperimentInput,
    InputFile,
    SimulationInput,
    load_experiment,
    load_simulation,
    read_cells,
)

__all__ = ["build_report", "ExperimentInput", "SimulationInput"]


def _inputs_record(exps, sims, options) -> dict:
    files = []
    for s in [*exps, *sims]:
        for f in s.files:
            files.append({"series": s.label, "role": f.role, "path": str(f.path), "sha256": f.sha256,
                          "bytes": f.bytes})
    digest = hashlib.sha256(json.dumps({"files": [(f["role"], f["sha256"]) for f in files],
                                        "options": options}, sort_keys=True).encode()).hexdigest()
    return {"files": files, "options": options, "digest": digest}


def _guard_out(out: Path, record: dict, force: bool) -> None:
    """Never silently overwrite a different run's report."""
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; --out needs a folder")
    prev = out / "report.json"
    if prev.is_file():
        try:
            old = json.loads(prev.read_text()).get("key")
        except json.JSONDecodeError:
            old = None
        if old != record["digest"] and not force:
            raise InputError(f"{out}: holds a report of other inputs (see {prev}); "
                             "choose another --out, or pass --force to replace it")
    elif any(out.iterdir()) and not force:
        raise InputError(f"{out}: exists, is not empty and holds no ftlab report; "
                         "choose another --out, or pass --force to write into it")


def _previous_outputs(out: Path) -> tuple[list[str], list[str]]:
    """The figures and tables a previous report in ``out`` listed (its report.json)."""
    try:
        old = json.loads((out / "report.json").read_text())
    except (FileNotFoundError, NotADirectoryError, json.JSONDecodeError):
        return [], []
    return list(old.get("figures") or []), list(old.get("tables") or [])


def _drop_stale(out: Path, previous: tuple[list[str], list[str]], figures: list[str],
                tables: list[str]) -> None:
    """Remove what an earlier report in ``out`` wrote and this one did not (a
    section now left out must not leave its old figure beside the new page).
    Only files that report listed are touched."""
    old_figs, old_tabs = previous
    for name in set(old_figs) - set(figures):
        for ext in ("png", "pdf"):
            (out / "figures" / f"{name}.{ext}").unlink(missing_ok=True)
    for name in set(old_tabs) - set(tables):
        (out / "tables" / f"{name}.csv").unlink(missing_ok=True)


def _pcell(pd_: dict | None) -> str:
    """A parameter of a fit JSON as 'value ± stderr', '0 (fixed)' or '—'."""
    pd_ = pd_ or {}
    v, e = pd_.get("value"), pd_.get("stderr")
    if v is None:
        return "—"
    if pd_.get("fixed"):
        return f"{H.fmt_num(v)} (fixed)"
    if e is None:
        return f"{H.fmt_num(v)} (no stderr)"
    return H.fmt_pm(v, e)


def _param_cells(d: dict | None, names=MEHTA_PARAMS):
    out = {}
    for p in names:
        pv = (d or {}).get("params", {}).get(p) or {}
        out[p] = pv.get("value"), pv.get("stderr")
    return out


class _Report:
    """The pieces of one report as they are computed."""

    def __init__(self, out: Path, paper_reference: bool):
        self.out = out
        self.figdir = out / "figures"
        self.tabdir = out / "tables"
        self.paper_reference = paper_reference
        self.notes: list[str] = []
        self.figures: list[str] = []
        self.tables: list[str] = []
        self.fits: dict[str, dict] = {}  # label -> FitReport.to_dict()
        self.fits_other: dict[str, dict] = {}  # simulation label -> fit of its second view
        self.fit_objs: dict[str, object] = {}
        self.global_fits: dict[str, dict] = {}
        self.computed_from: list[tuple[str, str]] = []
        self.series: dict[str, list] = {}  # kind -> the loaded series, in order

    def fig(self, fig, name, caption) -> str:
        wide = fig.get_figwidth() > 7.5  # a figure of several panels spans the page
        b64 = F.save(fig, self.figdir, name)
        self.figures.append(name)
        return H.figure(b64, name, caption, wide=wide)

    def table(self, df: pd.DataFrame, name: str) -> None:
        self.tabdir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.tabdir / f"{name}.csv", df.to_csv(index=False, float_format="%.17g"))
        self.tables.append(name)

    def note(self, text: str) -> str:
        self.notes.append(text)
        return H.note(text)


# --------------------------------------------------------------------------- sections
def _series_xy(kind, s, col=None):
    """(n, eta, sigma) of a series; ``col`` picks a simulation's column (default: its eta_col)."""
    if kind == "experiment":
        sig = s.eta["eta_err"].to_numpy(float) if "eta_err" in s.eta.columns else None
        if sig is not None and not np.all(sig > 0):
            sig = None  # a zero or negative error bar cannot weight a fit
        return s.eta["cycle"].to_numpy(float), s.eta["eta"].to_numpy(float), sig
    col = col or s.eta_col
    return s.cycles["cycle"].to_numpy(float), s.cycles[col].to_numpy(float), s.sigma(col)


def _fit_all(R: _Report, exps, sims) -> str:
    """Mehta fit of every series (simulation: both views), and a global fit
    sharing eta_inf per kind (on the compared observable)."""
    from ftlab import fit

    body = []
    for kind, group in (("experiment", exps), ("simulation", sims)):
        for s in group:
            x, y, sig = _series_xy(kind, s)
            if kind == "experiment" and sig is None and "eta_err" in s.eta.columns:
                body.append(R.note(f"{s.label}: eta_err is not > 0 everywhere, so its fit is unweighted"))
            try:
                rep = fit.fit_law(x, y, sigma=sig, law="mehta", label=s.label)
            except FtlabError as exc:
                body.append(R.note(f"{kind} {s.label}: Mehta fit failed: {exc}"))
                continue
            R.fit_objs[s.label] = rep
            R.fits[s.label] = rep.to_dict()
            other = _other_view(s) if kind == "simulation" else None
            if other is not None:
                xo, yo, so = _series_xy(kind, s, other)
                try:
                    repo = fit.fit_law(xo, yo, sigma=so, law="mehta", label=f"{s.label} ({other})")
                except FtlabError as exc:
                    body.append(R.note(f"{kind} {s.label}: Mehta fit of {other} failed: {exc}"))
                    continue
                R.fit_objs[(s.label, other)] = repo
                R.fits_other[s.label] = repo.to_dict()
        if len(group) >= 2:
            series = [_series_xy(kind, s) for s in group]
            try:
                g = fit.fit_global(series, law="mehta", share=("eta_inf",), labels=[s.label for s in group])
            except FtlabError as exc:
                body.append(R.note(f"{kind}: global fit with a shared η∞ failed: {exc}"))
                continue
            except Exception as exc:  # a bug in ftlab.fit must not take the whole report down
                body.append(R.note(f"{kind}: global fit with a shared η∞ left out: ftlab.fit.fit_global raised "
                                   f"{type(exc).__name__}: {exc} (a bug in ftlab.fit; please report it)"))
                continue
            R.global_fits[kind] = {"obj": g, "dict": g.to_dict(), "data": series}
    return "".join(body)


def _other_view(s) -> str | None:
    """The simulation column shown as the second view (eta_bulk beside eta_height, or back)."""
    other = "eta_bulk" if s.eta_col == "eta_height" else "eta_height"
    if other not in s.cycles.columns:
        return None
    v = pd.to_numeric(s.cycles[other], errors="coerce").to_numpy(float)
    return other if np.all(np.isfinite(v)) else None


def _eta_label(s, col) -> str:
    return {"eta_height": "η_height", "eta_bulk": "η_bulk"}.get(col, col)


def _sim_band(s, col):
    if s.ensemble is None or f"{col}_lo" not in s.ensemble.columns:
        return None
    return s.ensemble[f"{col}_lo"].to_numpy(float), s.ensemble[f"{col}_hi"].to_numpy(float)


def _eta_section(R: _Report, exps, sims) -> str:
    parts = []
    starts = [st for st in ("loose", "dense", "near BRLP") if any(s.start == st for s in [*exps, *sims])]
    starts += sorted({s.start for s in [*exps, *sims]} - set(starts))
    panels = {st: [] for st in starts}
    for s in exps:
        x, y, sig = _series_xy("experiment", s)
        panels[s.start].append({"label": f"experiment: {s.label}", "side": "experiment", "n": x, "eta": y,
                                "sigma": sig, "fit": R.fit_objs.get(s.label)})
    for s in sims:
        x, y, sig = _series_xy("simulation", s)
        panels[s.start].append({"label": f"simulation ({_eta_label(s, s.eta_col)}): {s.label}", "side": "simulation",
                                "n": x, "eta": y, "sigma": sig, "band": _sim_band(s, s.eta_col),
                                "fit": R.fit_objs.get(s.label)})
    cols = sorted({s.eta_col for s in sims})
    what = (f"simulation {', '.join(_eta_label(None, c) for c in cols)}" if sims else "")
    if exps and sims:
        title = f"experiment η (bed height) and {what}, per start"
    else:
        title = "experiment η (bed height), per start" if exps else f"{what}, per start"
    fig = F.eta_by_start(panels, title)
    cap = ("Fig. 3: packing fraction against cycle, one panel per start, shared axes. Filled squares: "
           "experiment (η from the bed height); open circles: simulation (" +
           ", ".join(f"{_eta_label(None, c)}: {FL.ETA_DEFINITIONS[c]}" for c in cols) +
           "). Lines: Mehta fits η(n) = η∞ − Δη·exp(−n/τ) (solid: experiment, dashed: simulation); "
           "bands: 95 % interval of an ensemble's mean. Dotted: η_BRLP = 0.60.")
    if not exps:
        parts.append(R.note("No experiment series given: Fig. 3 shows the simulation alone."))
    if not sims:
        parts.append(R.note("No simulation series given: Fig. 3 shows the experiment alone."))
    parts.insert(0, R.fig(fig, "eta_comparison", cap))
    views = [s for s in sims if _other_view(s)]
    if views:
        vp = {st: [] for st in starts if any(s.start == st for s in views)}
        for s in views:
            for col in (s.eta_col, _other_view(s)):
                x, y, sig = _series_xy("simulation", s, col)
                fit = R.fit_objs.get(s.label) if col == s.eta_col else R.fit_objs.get((s.label, col))
                vp[s.start].append({"label": f"{_eta_label(s, col)}: {s.label}",
                                    "side": "simulation" if col == "eta_height" else "camera", "n": x, "eta": y,
                                    "sigma": sig, "band": _sim_band(s, col), "fit": fit})
        margins = ", ".join(sorted({f"{H.fmt_num(s.bulk_margin)} d" for s in views}))
        parts.append(R.fig(F.eta_by_start(vp, "simulation: the two packing fractions of each run"), "eta_views",
                           "Fig. 3b, second view: the simulation's η_height (open circles; the experiment's "
                           f"definition) and η_bulk (open triangles; {FL.ETA_DEFINITIONS['eta_bulk']}; bulk margin "
                           f"{margins}) of the same runs, with their Mehta fits. "
                           "η_bulk leaves out the looser wall and top layers, so it lies above η_height."))
    col_series = []
    for kind, group in (("experiment", exps), ("simulation", sims)):
        for s in group:
            d = R.fits.get(s.label)
            st = FL.tau_status(d)
            p = (d or {}).get("params") or {}
            vals = [(p.get(k) or {}).get("value") for k in MEHTA_PARAMS]
            if not st["ok"] or any(v is None for v in vals) or vals[1] == 0:
                continue
            x, y, _ = _series_xy(kind, s)
            col_series.append({"label": f"{kind}: {s.label}", "start": s.start, "side": kind, "n": x, "eta": y,
                               "eta_inf": vals[0], "delta_eta": vals[1], "tau": vals[2]})
    if col_series:
        parts.append(R.fig(F.collapse(col_series), "collapse",
                           "Collapse: (η − η∞)/Δη against n/τ with each series' own Mehta fit. Where the law "
                           "holds, both sides fall on −exp(−n/τ), as the paper's four fits do by construction. "
                           "Series whose τ is not identifiable are left out."))
    else:
        parts.append(R.note("Collapse plot left out: no series has an identifiable τ."))
    rows = []
    for kind, group in (("experiment", exps), ("simulation", sims)):
        for s in group:
            x, y, sig = _series_xy(kind, s)
            rep = R.fit_objs.get(s.label)
            fitted = rep.eval(x) if rep is not None else np.full_like(y, np.nan)
            for i in range(len(x)):
                row = {"kind": kind, "series": s.label, "cycle": int(x[i]), "eta": y[i],
                       "eta_definition": "experiment" if kind == "experiment" else s.eta_col,
                       "eta_err": sig[i] if sig is not None else np.nan, "eta_fit": fitted[i]}
                if kind == "simulation" and _other_view(s):
                    row[f"sim_{_other_view(s)}"] = float(s.cycles[_other_view(s)].iloc[i])
                rows.append(row)
    if rows:
        R.table(pd.DataFrame(rows), "eta_series")
    figs = [p for p in parts if p.startswith("<figure")]
    return '<div class="figs">' + "".join(figs) + "</div>" + "".join(p for p in parts if not p.startswith("<figure"))


def _reference_for(R: _Report, kind, s):
    refs = []
    if getattr(s, "rendered", None):
        refs.append(("rendered", {p: (s.rendered.get(p), None) for p in MEHTA_PARAMS}))
    if R.paper_reference:
        ref = mehta_reference(kind, s.start)
        if ref is not None:
            refs.append(("paper", ref))
    return refs


def _params_section(R: _Report, exps, sims) -> str:
    if not R.fits:
        return R.note("No fitted parameters (see the notes above).")
    rows, html_rows = [], []
    any_rendered = any(getattr(s, "rendered", None) for s in exps)
    entries = [("experiment", s, R.fits.get(s.label), "η (bed height)") for s in exps]
    for s in sims:
        entries.append(("simulation", s, R.fits.get(s.label), _eta_label(s, s.eta_col)))
        if s.label in R.fits_other:
            entries.append(("simulation", s, R.fits_other[s.label], f"{_eta_label(s, _other_view(s))} (second view)"))
    for kind, s, d, view in entries:
        if d is None:
            continue
        cells = _param_cells(d)
        tau = FL.tau_status(d)
        row = {"kind": kind, "series": s.label, "eta": view, "start": s.start,
               "n_cycles": int(len(_series_xy(kind, s)[0]))}
        for p in MEHTA_PARAMS:
            row[p], row[f"{p}_stderr"] = cells[p]
        for k in ("redchi", "aic", "bic"):
            row[k] = d.get(k)
        row["identifiable"] = bool(d.get("identifiable")) and tau["ok"]
        row["tau_shown"] = tau["text"]
        row["tau_reason"] = tau["reason"]
        row["warnings"] = "; ".join(map(str, d.get("warnings") or []))
        refs = dict(_reference_for(R, kind, s)) if "second view" not in view else {}
        for src in ("rendered", "paper"):
            for p in MEHTA_PARAMS:
                v, e = refs.get(src, {}).get(p, (None, None))
                row[f"{src}_{p}"] = v
                if src == "paper":
                    row[f"paper_{p}_stderr"] = e
        rows.append(row)
        hr = [kind, s.label, view]
        for p in MEHTA_PARAMS:
            cell = tau["text"] if p == "tau" else _pcell((d.get("params") or {}).get(p))
            for src in ("rendered", "paper"):
                if src in refs:
                    v, e = refs[src][p]
                    cell += f"\n[{src}: {H.fmt_pm(v, e) if e else H.fmt_num(v)}]"
            hr.append(H.Raw(escape(cell).replace("\n", "<br>")))
        hr.append(H.fmt_num(d.get("redchi")))
        flag = "yes" if row["identifiable"] else f'<span class="flag-bad">no</span>: {escape(tau["reason"])}'
        if d.get("model") == "constant":
            flag += " (constant η reported)"
        hr.append(H.Raw(flag))
        hr.append(row["warnings"] or "—")
        html_rows.append(hr)
    df = pd.DataFrame(rows)
    if not R.paper_reference:
        df = df.drop(columns=[c for c in df.columns if c.startswith("paper_")])
    if not any_rendered:
        df = df.drop(columns=[c for c in df.columns if c.startswith("rendered_")])
    R.table(df, "fits")
    parts = [H.table(["kind", "series", "η", "η∞", "Δη", "τ (cycles)", "reduced χ²", "τ identifiable", "warnings"],
                     html_rows, num_cols={3, 4, 5, 6}, cls="wide", col_class={8: "warn"})]
    legend = "Fitted value ± standard error (lmfit). "
    if any_rendered:
        legend += "[rendered: …] the parameters the synthetic frames were rendered from. "
    if R.paper_reference:
        legend += f"[paper: …] {PAPER}, Fig. 3. "
    legend += (f"τ identifiable: the fit is identifiable (ftlab.fit: the law beats a constant η, F-test p < 0.05), "
               f"τ is not at a bound and its relative error is at most {100 * FL.TAU_REL_MAX:.0f} %; otherwise "
               "τ is shown as a bound, τ ≤ τ̂ + 2σ.")
    parts.append(f'<p class="muted">{escape(legend)} Table: tables/fits.csv.</p>')
    if any_rendered:
        parts.append(_closing_loop(R, exps))
    R.computed_from.append(("tables/fits.csv", "ftlab.fit.fit_law(law='mehta') on each series' η(n): "
                            "experiment η weighted by eta_err where given, a simulation ensemble by the "
                            "standard error of its mean, a single run unweighted"))
    if R.global_fits:
        parts.append("<h3>Global fit: one η∞ shared by the starts of each kind</h3>")
        parts.append('<div class="figs">' + "".join(f"<div>{_global_block(R, kind, g)}</div>"
                                                    for kind, g in R.global_fits.items()) + "</div>")
        rows = []
        for kind, g in R.global_fits.items():
            c = g["dict"].get("comparison", {})
            sh = (g["dict"].get("shared") or {}).get("eta_inf") or {}
            rows.append([kind, H.fmt_pm(sh.get("value"), sh.get("stderr")), H.fmt_num(c.get("F")),
                         H.fmt_num(c.get("p_value")), H.fmt_num(c.get("delta_aic")), c.get("verdict", "—")])
        parts.append("<p>The test, shared against separate η∞ (F-test on the nested models, and AIC):</p>"
                     + H.table(["kind", "shared η∞", "F", "p", "ΔAIC (shared − separate)", "verdict"], rows,
                               num_cols={1, 2, 3, 4}))
    elif len(exps) >= 2 or len(sims) >= 2:
        parts.append(R.note("Global fit left out (see the notes above)."))
    else:
        parts.append(R.note("Global fit left out: it needs two or more series of one kind."))
    return "".join(parts)


def _closing_loop(R: _Report, exps) -> str:
    """Parameters recovered from the pixels against those rendered, in stderrs
    (one row per series and parameter, so that the table fits the page)."""
    rows, csv = [], []
    for s in exps:
        d = R.fits.get(s.label)
        if not s.rendered or d is None:
            continue
        cells = _param_cells(d)
        row = {"series": s.label}
        for p, sym in zip(MEHTA_PARAMS, ("η∞", "Δη", "τ (cycles)")):
            v, e = cells[p]
            t = s.rendered.get(p)
            z = (v - t) / e if (v is not None and e and t is not None) else None
            rows.append([s.label, sym, H.fmt_num(t), H.fmt_pm(v, e),
                         f"{v - t:+.2g}" if (v is not None and t is not None) else "—",
                         f"{z:+.1f}" if z is not None else "—"])
            row.update({f"rendered_{p}": t, p: v, f"{p}_stderr": e, f"{p}_z": z})
        csv.append(row)
    if not rows:
        return ""
    R.table(pd.DataFrame(csv), "closing_loop")
    R.computed_from.append(("tables/closing_loop.csv", "fitted (from frames → heights → η) against the "
                            "parameters the frames were rendered from; z = (fit − rendered)/stderr"))
    return ("<h3>Closing the loop: parameters recovered from pixels against those rendered</h3>"
            + H.table(["series", "parameter", "rendered", "recovered", "difference", "z"], rows,
                      num_cols={2, 3, 4, 5})
            + '<p class="muted">difference = recovered − rendered, and z = difference/stderr: |z| ≲ 2 means the '
            "imaging chain returns the law it was given within its own error bars; a larger |z| with a tiny "
            "difference is a bias far below any physical resolution (synthetic frames are nearly noise-free).</p>")


def _global_block(R: _Report, kind: str, g: dict) -> str:
    """The shared-eta_inf fit of one kind: figure, per-series table, the test."""
    d, obj = g["dict"], g["obj"]
    group = [s for s in R.series[kind]]
    fig = F.global_fit(obj, g["data"], [s.start for s in group], kind)
    parts = [R.fig(fig, f"global_{kind}", f"{kind}: Mehta law fitted to all starts at once with one shared "
                   "η∞ (dashed line, band ±1 stderr); title: the test of shared against separate η∞.")]
    rows, csv = [], []
    c = d.get("comparison", {})
    for srs in d.get("series", []):
        pr = srs.get("params", {})
        cells = [_pcell(pr.get(p)) for p in MEHTA_PARAMS]
        rows.append([srs.get("label", "")] + cells)
        row = {"kind": kind, "series": srs.get("label")}
        for p in MEHTA_PARAMS:
            row[p] = (pr.get(p) or {}).get("value")
            row[f"{p}_stderr"] = (pr.get(p) or {}).get("stderr")
        for k in ("F", "p_value", "delta_aic", "shared_rejected", "verdict"):
            row[k] = c.get(k)
        csv.append(row)
    parts.append(H.table(["series (global fit)", "η∞ (shared)", "Δη", "τ (cycles)"], rows, num_cols={1, 2, 3}))
    R.table(pd.DataFrame(csv), f"global_fit_{kind}")
    R.computed_from.append((f"tables/global_fit_{kind}.csv",
                            f"ftlab.fit.fit_global(law='mehta', share=('eta_inf',)) over the {kind} series; "
                            "F-test and AIC of shared against separate η∞"))
    return "".join(parts)


def _pick_cycle(heights: pd.DataFrame, cycle):
    if cycle is not None:
        return cycle
    if "cycle" in heights.columns:
        c = sorted(set(pd.to_numeric(heights["cycle"], errors="coerce").dropna().astype(int)))
        c = [k for k in c if k >= 1] or c
        return c[0] if c else None
    return None


def _temperature_log(s):
    """The experiment's temperature log (every row), when one was given."""
    from ftlab.imaging import io

    path = next((f.path for f in s.files if f.role == "temperature log"), None)
    return io.read_temperature(path) if path is not None else None


def _cycle_section(R: _Report, exps, cycle) -> str:
    from ftlab.imaging import plots

    with_h = [s for s in exps if s.heights is not None]
    if not with_h:
        return R.note("No heights table given (heights.csv from `ftlab images process`): "
                      "Fig. 2 (bottom) and the frame figure left out.")
    parts = []
    s = with_h[0]
    c = _pick_cycle(s.heights, cycle)
    log = _temperature_log(s)
    if "T_pile_C" not in s.heights.columns and log is None:
        parts.append(R.note(f"{s.label}: no temperature log (T_pile_C); the figure shows heights only."))
    fig = F.one_cycle(plots, s.heights, c, log=log)
    what = f"cycle {c}" if c is not None else "all frames"
    parts.append(R.fig(fig, "one_cycle", f"Fig. 2 (bottom), {s.label}, {what}: temperature in the pile "
                       f"({'every row of the log' if log is not None else 'at the frame times'}), water height "
                       "and grain height against time."))
    R.computed_from.append(("figures/one_cycle", f"{s.label}: heights.csv columns time_s, h_water_mm, "
                            "h_grain_mm" + ("; the temperature log" if log is not None else ", T_pile_C")))
    parts.append(_overlay(R, s, c, plots))
    return "".join(parts)


def _overlay(R: _Report, s, c, plots) -> str:
    """One frame of the chosen cycle with its detected interfaces."""
    parts = []
    if s.frames is None:
        parts.append(R.note(f"{s.label}: no frames folder given: the frame figure left out."))
        return "".join(parts)
    rows = s.heights
    if c is not None and "cycle" in rows.columns:
        rows = rows[rows["cycle"] == c]
    if "file" not in rows.columns or len(rows) == 0:
        parts.append(R.note(f"{s.label}: heights table names no frame file: the frame figure left out."))
        return "".join(parts)
    picks = [0]
    if "h_grain_mm" in rows.columns and len(rows) > 1:
        picks.append(int(np.argmax(rows["h_grain_mm"].to_numpy(float))))
    from ftlab.imaging import io

    frames, shown, titles = [], [], []
    for i in dict.fromkeys(picks):
        row = rows.iloc[i]
        path = Path(s.frames) / str(row["file"])
        if not path.is_file():
            parts.append(R.note(f"{s.label}: frame {row['file']} not found in {s.frames}: left out of the frame figure."))
            continue
        frame, why = io.read_frame(path)
        if frame is None:
            raise InputError(f"{path}: not a readable frame ({why})")
        s.files.append(InputFile.of("frame shown", path))
        frames.append(frame)
        shown.append(row)
        what = "start of the cycle" if i == 0 else "highest grain level"
        titles.append(f"{path.name}, t = {float(row['time_s']):.0f} s ({what})")
    if frames:
        parts.append(R.fig(F.frame_overlay(plots, frames, shown, titles, tube=s.tube), "frame_interfaces",
                           f"{s.label}, cycle {c}: frames with their detected grain and water interfaces "
                           "(heights.csv rows), at the start of the cycle and at the highest grain level."))
    return "".join(parts)


def _ks_of(s) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-cycle KS distance of a run: the ``ks`` column of cycles.csv, else
    bulk_summary of the cells files it has."""
    c = s.cycles
    if "ks" in c.columns:
        v = pd.to_numeric(c["ks"], errors="coerce").to_numpy(float)
        ok = np.isfinite(v)
        if ok.any():
            return c["cycle"].to_numpy(float)[ok], v[ok]
    return None


def _structure_section(R: _Report, sims) -> str:
    from ftlab import structure

    if not sims:
        return R.note("No simulation run given: Figs. 5 and 6 left out.")
    parts = []
    cells, labels, colors, summary = [], [], [], []
    for s in sims:
        if len(s.cells) == 0:
            parts.append(R.note(f"{s.label}: no voronoi/cells_NNN.csv in {s.run_dir}: left out of Fig. 5."))
            continue
        picks = sorted({min(s.cells), max(s.cells)})
        for c in picks:
            df = read_cells(s.cells[c])
            s.files.append(InputFile.of(f"Voronoi cells, cycle {c}", s.cells[c]))
            cells.append(df)
            colors.append(F.color_of(s.start) if c == max(s.cells) else "0.45")
            labels.append(f"{s.label}, {'initial' if c == min(s.cells) and c == 0 else f'cycle {c}'}")
            try:
                b = structure.bulk_summary(df)
            except InputError as exc:
                raise InputError(f"{s.cells[c]}: {exc}") from None
            d3 = (2.0 * float(df["radius"].mean())) ** 3  # bulk_summary needs radius: d = 2 <r>
            summary.append({"series": s.label, "cycle": c, "bulk_margin_d": s.bulk_margin,
                            **{k: b.get(k) for k in ("n_bulk", "mu_v", "sigma_v", "eta", "k", "ks")},
                            "mu_v_d3": b.get("mu_v") / d3, "sigma_v_d3": b.get("sigma_v") / d3})
    if cells:
        parts.append(R.fig(F.voronoi_pdfs(structure, cells, labels, colors=colors), "voronoi_pdf",
                           "Fig. 5: PDF of the Voronoi volumes of the bulk cells, normalised as (V − μ_v)/σ_v, "
                           "initial piles (grey) and after cycling (the start's colour); the line is the k-Gamma "
                           "distribution. KS: Kolmogorov–Smirnov distance of each set to its k-Gamma (table)."))
        df = pd.DataFrame(summary)
        R.table(df, "voronoi_summary")
        parts.append(H.table(["series", "cycle", "bulk margin", "bulk cells", "μ_v (d³)", "σ_v (d³)",
                              "η_bulk = V_grain/μ_v", "Gamma k", "KS to k-Gamma"],
                             [[r["series"], r["cycle"], f"{H.fmt_num(r['bulk_margin_d'])} d", r["n_bulk"],
                               H.fmt_num(r["mu_v_d3"]), H.fmt_num(r["sigma_v_d3"]), H.fmt_num(r["eta"]),
                               H.fmt_num(r["k"]), H.fmt_num(r["ks"], 3)] for r in summary],
                             num_cols={1, 3, 4, 5, 6, 7, 8}))
        R.computed_from.append(("tables/voronoi_summary.csv",
                                "ftlab.structure.bulk_summary on RUN/voronoi/cells_NNN.csv (bulk cells: the run's "
                                "bulk margin from wall, floor and top)"))
    ks = [(*k, s.label, s.start) for s in sims if (k := _ks_of(s)) is not None]
    if ks:
        parts.append(R.fig(F.ks_vs_cycle(ks), "ks_cycle",
                           "KS distance of each cycle's reduced Voronoi-volume PDF to the k-Gamma (cycles.csv "
                           "column ks): how well the Gamma shape holds as the packing is cycled."))
        rows = []
        for s in sims:
            k = _ks_of(s)
            if k is None:
                continue
            sub = s.cycles.set_index("cycle")
            for n, v in zip(*k):
                sv = sub.loc[int(n)].get("sigma_v") if "sigma_v" in sub.columns else None
                kk = sub.loc[int(n)].get("k") if "k" in sub.columns else None
                rows.append([s.label, int(n), H.fmt_num(float(sv)) if sv is not None else "—",
                             H.fmt_num(float(kk)) if kk is not None and np.isfinite(float(kk)) else "—",
                             H.fmt_num(float(v), 3)])
        parts.append("<details><summary>KS distance, σ_v and k per cycle</summary>"
                     + H.table(["series", "cycle", "σ_v (d³)", "Gamma k", "KS"], rows, num_cols={1, 2, 3, 4})
                     + "</details>")
    else:
        parts.append(R.note("No run has a ks column in cycles.csv (runs made before it was added): the KS "
                            "distance per cycle is left out; Fig. 5's table has it for the cycles with cells."))
    tracks = [(s.cycles["eta_bulk"].to_numpy(float), s.cycles["sigma_v"].to_numpy(float), s.label)
              for s in sims if {"eta_bulk", "sigma_v"} <= set(s.cycles.columns)]
    if tracks:
        cols = [F.color_of(s.start) for s in sims if {"eta_bulk", "sigma_v"} <= set(s.cycles.columns)]
        margins = ", ".join(sorted({f"{H.fmt_num(s.bulk_margin)} d" for s in sims}))
        parts.append(R.fig(F.sigma_vs_eta(structure, tracks, colors=cols), "sigma_eta",
                           "Fig. 6: standard deviation σ_v of the bulk Voronoi volumes (in d³) against η_bulk "
                           f"along each run (bulk margin {margins}), one point per cycle, arrows in cycle order, "
                           "the start filled; dashed: constant Aste–Di Matteo k as a guide."))
        R.computed_from.append(("figures/sigma_eta", "RUN/cycles.csv columns eta_bulk, sigma_v (sigma_v in d³)"))
    else:
        parts.append(R.note("No run has columns eta_bulk and sigma_v in cycles.csv: Fig. 6 left out."))
    figs = [p for p in parts if p.startswith("<figure")]
    rest = [p for p in parts if not p.startswith("<figure")]
    return '<div class="figs">' + "".join(figs) + "</div>" + "".join(rest)


def _camera_section(R: _Report, sims) -> str:
    """Pixel-eta of the virtual camera against the true eta of the packing."""
    with_cam = [s for s in sims if s.camera is not None]
    if not with_cam:
        return R.note("No virtual-camera frames given (--sim-camera FRAMES: `ftlab images render-run RUN` then "
                      "its two `ftlab images` commands): the end-to-end accuracy of the imaging method is left out.")
    rows, table, csv = [], [], []
    for s in with_cam:
        tr = s.camera["truth"]
        tr = tr[tr["phase"].astype(str) == "warm"].groupby("cycle", as_index=False)["eta_true"].mean()
        eta = s.camera["eta"]
        err = eta["eta_err"].to_numpy(float) if "eta_err" in eta.columns else None
        rows.append({"label": s.label, "start": s.start, "n": eta["cycle"].to_numpy(float),
                     "eta_pixel": eta["eta"].to_numpy(float), "eta_pixel_err": err,
                     "n_true": tr["cycle"].to_numpy(float), "eta_true": tr["eta_true"].to_numpy(float)})
        true = dict(zip(tr["cycle"].astype(int), tr["eta_true"]))
        for i, c in enumerate(eta["cycle"].astype(int)):
            t = true.get(int(c))
            d = float(eta["eta"].iloc[i]) - t if t is not None else None
            table.append([s.label, int(c), H.fmt_num(t), H.fmt_num(float(eta["eta"].iloc[i])),
                          H.fmt_num(d, 2) if d is not None else "—"])
            csv.append({"series": s.label, "cycle": int(c), "eta_true": t, "eta_pixel": float(eta["eta"].iloc[i]),
                        "eta_pixel_err": err[i] if err is not None else None, "difference": d})
        missing = sorted(set(true) - set(eta["cycle"].astype(int)))
        if missing:
            R.note(f"{s.label}: virtual camera: cycles {missing} have no pixel-η (no good end-of-thaw frame: "
                   "the bed interface was flagged in every one)")
    R.table(pd.DataFrame(csv), "camera")
    R.computed_from.append(("tables/camera.csv", "render-run truth.csv (eta_true: η_height of each cycle's packing "
                            "in the camera's one view) against its eta.csv (frames → heights → η)"))
    return (R.fig(F.camera_vs_truth(rows), "camera",
                  "The virtual camera: each cycle's simulated packing rendered as back-lit frames "
                  "(ftlab images render-run) and measured by the lab's chain (images process, images cycles), "
                  "against η_height of the same packing seen from the same side. Below: pixel-η − η.")
            + H.table(["series", "cycle", "η_height (packing)", "pixel-η", "difference"], table,
                      num_cols={1, 2, 3, 4}))


def _flags_section(R: _Report, exps, sims) -> tuple[str, list[str]]:
    """Per series: its η definition and bulk margin, capped settles, rejected
    frames, whether τ is determined. Returns (html, one-line warnings)."""
    rows, warn = [], []
    for s in exps:
        rej = FL.rejected_frames(s)
        tau = FL.tau_status(R.fits.get(s.label))
        rej_txt = f"{rej[0]} of {rej[1]}" if rej else "— (no heights table)"
        if rej and rej[0]:
            warn.append(f"experiment {s.label}: {rej[0]} of {rej[1]} frames rejected (bed interface flagged)")
        if not tau["ok"]:
            warn.append(f"experiment {s.label}: τ not identifiable ({tau['reason']}); shown as {tau['text']}")
        rows.append(["experiment", s.label, FL.ETA_DEFINITIONS["experiment"], "—", "—", rej_txt,
                     H.Raw(_ok_cell(tau))])
    for s in sims:
        capped, total, which = FL.unsettled(s)
        tau = FL.tau_status(R.fits.get(s.label))
        what = "(realisation, cycle) settles" if s.is_ensemble else "cycles"
        cap_txt = (f"{capped} of {total} {what}" + (f" (cycles {_ranges(which)})" if which else "")) if total else "—"
        if capped:
            warn.append(f"simulation {s.label}: {capped} of {total} {what} ended at the settle cap "
                        "(static = 0; raise freeze_thaw.settle_max_steps or settle_ke)")
        if not tau["ok"]:
            warn.append(f"simulation {s.label}: τ not identifiable ({tau['reason']}); shown as {tau['text']}")
        defin = FL.ETA_DEFINITIONS[s.eta_col]
        margin = f"{H.fmt_num(s.bulk_margin)} d (η_bulk, σ_v)"
        rows.append(["simulation", s.label, defin, margin,
                     H.Raw(f'<span class="flag-bad">{escape(cap_txt)}</span>' if capped else escape(cap_txt)),
                     "—", H.Raw(_ok_cell(tau))])
    html = H.table(["kind", "series", "η compared (definition)", "bulk margin", "settle cap hit",
                    "frames rejected", "τ determined?"], rows, cls="wide", col_class={2: "def"})
    return html, warn


def _ok_cell(tau: dict) -> str:
    if tau["ok"]:
        return f"yes: {escape(tau['text'])}"
    return f'<span class="flag-bad">no</span>: {escape(tau["text"])} ({escape(tau["reason"])})'


def _ranges(v: list[int]) -> str:
    """[1, 2, 3, 5] -> '1–3, 5'."""
    out, i = [], 0
    while i < len(v):
        j = i
        while j + 1 < len(v) and v[j + 1] == v[j] + 1:
            j += 1
        out.append(f"{v[i]}–{v[j]}" if j > i else f"{v[i]}")
        i = j + 1
    return ", ".join(out)


def _verdicts(R: _Report, exps, sims) -> list[str]:
    """One sentence per comparison, with its numbers."""
    out = []
    for st in dict.fromkeys(s.start for s in [*exps, *sims]):
        e = [s for s in exps if s.start == st]
        m = [s for s in sims if s.start == st]
        for a in e:
            for b in m:
                fa, fb = R.fits.get(a.label), R.fits.get(b.label)
                if not fa or not fb:
                    continue
                pa, pb = _param_cells(fa), _param_cells(fb)
                if pa["eta_inf"][0] is None or pb["eta_inf"][0] is None:
                    continue
                d, z = FL.compare(pa["eta_inf"], pb["eta_inf"])
                ta, tb = FL.tau_status(fa), FL.tau_status(fb)
                out.append(f"{st} start, η∞: experiment {H.fmt_pm(*pa['eta_inf'])} against simulation "
                           f"({_eta_label(b, b.eta_col)}) {H.fmt_pm(*pb['eta_inf'])}: difference {d:+.4f}, they "
                           f"{FL.agreement(z)}. τ (cycles): experiment {ta['text']}, simulation {tb['text']} "
                           "(the simulation's D/d differs from the experiment's, so τ is not expected to match).")
    for kind, g in R.global_fits.items():
        c = g["dict"].get("comparison", {})
        sh = (g["dict"].get("shared") or {}).get("eta_inf") or {}
        if c.get("verdict"):
            out.append(f"{kind}: does η∞ depend on the start? {c['verdict']} (shared η∞ "
                       f"{H.fmt_pm(sh.get('value'), sh.get('stderr'))}, F-test p = {H.fmt_num(c.get('p_value'))}).")
    for s in sims:
        if s.summary and isinstance(s.summary.get("eta_inf_map"), dict):
            a, b = s.summary.get("eta_inf_mehta") or {}, s.summary["eta_inf_map"]
            out.append(f"simulation {s.label}: ensemble η∞ from the Mehta fit {H.fmt_num(a.get('value'))} "
                       f"[{H.fmt_num(a.get('lo'))}, {H.fmt_num(a.get('hi'))}], from the one-cycle map's fixed "
                       f"point {H.fmt_num(b.get('value'))} [{H.fmt_num(b.get('lo'))}, {H.fmt_num(b.get('hi'))}].")
    return out


def _flat_toml(d: dict, prefix="") -> list[list]:
    rows = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            rows += _flat_toml(v, key + ".")
        else:
            rows.append([key, json.dumps(v) if not isinstance(v, str) else v])
    return rows


def _provenance_section(R: _Report, exps, sims, record) -> str:
    parts = ["<h3>Inputs</h3>"]
    rows = [[f["series"], f["role"], H.Raw(f'<span class="path">{escape(f["path"])}</span>'),
             H.Raw(f"<code>{f['sha256']}</code>"), f["bytes"]]
            for f in record["files"]]
    parts.append(H.table(["series", "role", "path", "sha256", "bytes"], rows, num_cols={4}))
    R.table(pd.DataFrame(record["files"]), "inputs")
    parts.append("<h3>What each number was computed from</h3>")
    for s in exps:
        R.computed_from.append((f"η(n), {s.label}", s.eta_source))
    for s in sims:
        src = (f"{s.run_dir}/ensemble.csv column {s.eta_col}_mean (scene {s.scene_name})" if s.is_ensemble
               else f"{s.run_dir}/cycles.csv column {s.eta_col}")
        R.computed_from.append((f"η(n), {s.label}", f"{src}: {FL.ETA_DEFINITIONS[s.eta_col]}"))
    parts.append(H.table(["result", "computed from"], [[a, b] for a, b in R.computed_from]))
    for s in sims:
        parts.append(f"<h3>Simulation {escape(s.label)}: {escape(str(s.run_dir))}</h3>")
        if s.manifest:
            keep = {k: v for k, v in s.manifest.items()
                    if not isinstance(v, (dict, list)) and not (isinstance(v, str) and "\n" in v)}
            parts.append(H.table(["manifest key", "value"], [[k, v] for k, v in keep.items()]))
        if s.scene:
            parts.append("<details><summary>scene parameters (resolved scene.toml)</summary>"
                         + H.table(["key", "value"], _flat_toml(s.scene)) + "</details>")
    parts.append("<h3>Versions</h3>")
    parts.append(H.table(["package", "version"], [[k, v] for k, v in versions().items()]))
    return ("<details><summary>Inputs, checksums, what each number was computed from, run manifests, "
            "scenes and versions (click to open)</summary>" + "".join(parts) + "</details>")


def _disambiguate(given, loaded, tag) -> None:
    """Default labels (from eta0) that collide get the file or run name added."""
    auto = [s for g, s in zip(given, loaded) if getattr(g, "label", None) is None]
    clash = {s.label for s in auto if sum(o.label == s.label for o in loaded) > 1}
    for s in auto:
        if s.label in clash:
            s.label = f"{s.label} [{tag(s)}]"
    # a second pass in case the tags collide too
    for i, s in enumerate(auto):
        if sum(o.label == s.label for o in loaded) > 1:
            s.label = f"{s.label} #{i + 1}"


# --------------------------------------------------------------------------- entry point
def build_report(experiments=(), simulations=(), out=".", *, paper_reference: bool = False,
                 cycle: int | None = None, title: str = "Freeze–thaw compaction: experiment and simulation",
                 force: bool = False) -> dict:
    """Write ``out/report.html`` with its figures and tables.

    Parameters
    ----------
    experiments : sequence of ExperimentInput
    simulations : sequence of SimulationInput
    out : path
        Output folder (created). A folder holding a report of other inputs,
        or anything that is not an ftlab report, is refused unless ``force``.
    paper_reference : bool
        Add the paper's fitted values (``ftlab.reference``) beside ours.
    cycle : int, optional
        The cycle shown in the one-cycle figure (default: the first full one).

    Returns
    -------
    dict
        ``html`` (path), ``fits`` (label -> ``FitReport.to_dict()``),
        ``global_fits`` (kind -> dict), ``figures``, ``tables``, ``notes``.
    """
    out = Path(out)
    exps = [load_experiment(e if isinstance(e, ExperimentInput) else ExperimentInput(Path(e)))
            for e in experiments]
    sim_inputs = [s if isinstance(s, SimulationInput) else SimulationInput(Path(s)) for s in simulations]
    loaded = [load_simulation(s) for s in sim_inputs]
    sims = [r for group in loaded for r in group]
    if not exps and not sims:
        raise InputError("ftlab report: nothing to report; give --experiment and/or --simulation")
    _disambiguate(experiments, exps, lambda s: f"{s.files[0].path.parent.name}/{s.files[0].path.name}")
    _disambiguate([g for g, grp in zip(sim_inputs, loaded) for _ in grp], sims, lambda s: s.run_dir.name)
    labels = [s.label for s in [*exps, *sims]]
    if len(set(labels)) != len(labels):
        dup = next(lb for lb in labels if labels.count(lb) > 1)
        raise InputError(f"two series share the label {dup!r}; give each its own with --label / --sim-label")
    options = {"paper_reference": paper_reference, "cycle": cycle, "title": title,
               "labels": labels, "rendered": [e.rendered for e in exps],
               "sim_eta": [s.eta_col for s in sims]}
    record = _inputs_record(exps, sims, options)
    key = record["digest"]  # what the guard compares: the inputs named, and the options
    _guard_out(out, record, force)
    previous = _previous_outputs(out)
    out.mkdir(parents=True, exist_ok=True)
    R = _Report(out, paper_reference)
    R.series = {"experiment": exps, "simulation": sims}
    for s in [*exps, *sims]:
        R.notes.extend(s.notes)
    fit_notes = _fit_all(R, exps, sims)
    sections = [
        ("eta", "Packing fraction against cycle (Fig. 3), on one observable", fit_notes + _eta_section(R, exps, sims)),
        ("params", "Fitted parameters", _params_section(R, exps, sims)),
    ]
    if sims:
        sections.append(("camera", "The virtual camera: pixel-η against the packing's η", _camera_section(R, sims)))
    sections += [
        ("cycle", "One freeze–thaw cycle (Fig. 2)", _cycle_section(R, exps, cycle)),
        ("structure", "Voronoi structure (Figs. 5 and 6)", _structure_section(R, sims)),
    ]
    flags_html, warns = _flags_section(R, exps, sims)
    record = _inputs_record(exps, sims, options)  # now with the frames and cells read
    sections.append(("provenance", "Provenance", _provenance_section(R, exps, sims, record)))
    rows = []
    for kind, g in (("experiment", exps), ("simulation", sims)):
        for s in g:
            x, y, _ = _series_xy(kind, s)
            d = R.fits.get(s.label)
            eta_inf = _pcell((d or {}).get("params", {}).get("eta_inf")) if d else "—"
            view = "η (bed height)" if kind == "experiment" else _eta_label(s, s.eta_col)
            rows.append([kind, s.label, view, len(x), H.fmt_num(float(y[0])), H.fmt_num(float(y[-1])), eta_inf,
                         FL.tau_status(d)["text"]])
    verdicts = _verdicts(R, exps, sims)
    box = ('<div class="verdict"><h3>Verdict</h3><ul>'
           + ("".join(f"<li>{escape(v)}</li>" for v in verdicts) or
              "<li>No comparison: give an experiment and a simulation series of the same start.</li>")
           + "</ul>"
           + ("<p><b>Flags</b></p><ul>" + "".join(f'<li class="flag-bad">{escape(w)}</li>' for w in warns) + "</ul>"
              if warns else "<p><b>Flags</b>: none (every settle static, no frame rejected, every τ determined).</p>")
           + "</div>")
    notes = "".join(f"<li>{escape(n)}</li>" for n in R.notes) or "<li>none: every section is present</li>"
    sections.insert(0, ("summary", "Summary",
                        box + "<p>Series, each labelled by its initial packing, and what each η is:</p>"
                        + H.table(["kind", "series", "η", "points", "η first", "η last", "η∞ (Mehta fit)",
                                   "τ (cycles)"], rows, num_cols={3, 4, 5, 6, 7})
                        + flags_html
                        + f"<p>Notes (what is left out and why):</p><ul>{notes}</ul>"))
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    meta = f"ftlab {ftlab.__version__} · generated {now} · reference: {PAPER}"
    atomic_write_text(out / "report.html", H.page(title, meta, sections))
    fits_json = {k: v for k, v in R.fits.items()}
    write_json(out / "report.json", {
        "ftlab": ftlab.__version__, "key": key, "inputs": record, "fits": fits_json,
        "fits_second_view": R.fits_other, "global_fits": {k: v["dict"] for k, v in R.global_fits.items()},
        "figures": R.figures, "tables": R.tables, "notes": R.notes, "flags": warns, "verdicts": verdicts,
        "versions": versions(),
    })
    _drop_stale(out, previous, R.figures, R.tables)
    return {"html": out / "report.html", "fits": fits_json,
            "global_fits": {k: v["dict"] for k, v in R.global_fits.items()},
            "figures": R.figures, "tables": R.tables, "notes": R.notes, "flags": warns, "verdicts": verdicts}
