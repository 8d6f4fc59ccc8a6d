"""``build_report``: experiment series and simulation runs -> one HTML page.

The page (``DIR/report.html``) is self-contained; its figures are also in
``DIR/figures/`` (PNG, PDF) and its numbers in ``DIR/tables/`` (CSV), and
``DIR/report.json`` records the inputs' checksums. Sections whose input or
module is missing are left out with a note.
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
from ftlab.report import html as H
from ftlab.report.inputs import (
    MEHTA_PARAMS,
    ExperimentInput,
    MissingStage,
    SimulationInput,
    load_experiment,
    load_simulation,
    need,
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
        self.fit_objs: dict[str, object] = {}
        self.global_fits: dict[str, dict] = {}
        self.computed_from: list[tuple[str, str]] = []

    def fig(self, fig, name, caption) -> str:
        b64 = F.save(fig, self.figdir, name)
        self.figures.append(name)
        return H.figure(b64, name, caption)

    def table(self, df: pd.DataFrame, name: str) -> None:
        self.tabdir.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.tabdir / f"{name}.csv", df.to_csv(index=False, float_format="%.17g"))
        self.tables.append(name)

    def note(self, text: str) -> str:
        self.notes.append(text)
        return H.note(text)


# --------------------------------------------------------------------------- sections
def _series_xy(kind, s):
    if kind == "experiment":
        sig = s.eta["eta_err"].to_numpy(float) if "eta_err" in s.eta.columns else None
        if sig is not None and not np.all(sig > 0):
            sig = None  # a zero or negative error bar cannot weight a fit
        return s.eta["cycle"].to_numpy(float), s.eta["eta"].to_numpy(float), sig
    return s.cycles["cycle"].to_numpy(float), s.cycles[s.eta_col].to_numpy(float), None


def _fit_all(R: _Report, exps, sims) -> str:
    """Mehta fit of every series, and a global fit sharing eta_inf per kind."""
    try:
        fit = need("ftlab.fit", "the Mehta fits", ("fit_law", "fit_global", "plot_global"))
    except MissingStage as exc:
        return R.note(f"Fits left out: {exc}.")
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


def _eta_section(R: _Report, exps, sims) -> str:
    parts = []
    for kind, group, where in (("experiment", exps, "top"), ("simulation", sims, "bottom")):
        if not group:
            parts.append(R.note(f"No {kind} series given: Fig. 3 ({where}) left out."))
            continue
        data = []
        for s in group:
            x, y, sig = _series_xy(kind, s)
            data.append({"label": s.label, "start": s.start, "n": x, "eta": y, "sigma": sig,
                         "fit": R.fit_objs.get(s.label)})
        what = "η from the pile height (imaging)" if kind == "experiment" else f"{group[0].eta_col} per cycle"
        fig = F.eta_vs_cycle(data, f"{kind}: packing fraction against cycle")
        parts.append(R.fig(fig, f"eta_{kind}", f"Fig. 3 ({where}), {kind}: {what}, with Mehta fits "
                           "η(n) = η∞ − Δη·exp(−n/τ) (lines). Squares: loose start, circles: dense start, "
                           "triangles: start near η_BRLP = 0.60 (dotted)."))
    parts = ['<div class="figs">' + "".join(p for p in parts if p.startswith("<figure")) + "</div>"] + \
        [p for p in parts if not p.startswith("<figure")]
    rows = []
    for kind, group in (("experiment", exps), ("simulation", sims)):
        for s in group:
            x, y, sig = _series_xy(kind, s)
            rep = R.fit_objs.get(s.label)
            fitted = rep.eval(x) if rep is not None else np.full_like(y, np.nan)
            for i in range(len(x)):
                rows.append({"kind": kind, "series": s.label, "cycle": int(x[i]), "eta": y[i],
                             "eta_err": sig[i] if sig is not None else np.nan, "eta_fit": fitted[i]})
    if rows:
        R.table(pd.DataFrame(rows), "eta_series")
    return "".join(parts)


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
    for kind, group in (("experiment", exps), ("simulation", sims)):
        for s in group:
            d = R.fits.get(s.label)
            if d is None:
                continue
            cells = _param_cells(d)
            row = {"kind": kind, "series": s.label, "start": s.start,
                   "n_cycles": int(len(_series_xy(kind, s)[0]))}
            for p in MEHTA_PARAMS:
                row[p], row[f"{p}_stderr"] = cells[p]
            for k in ("redchi", "aic", "bic", "identifiable"):
                row[k] = d.get(k)
            row["warnings"] = "; ".join(map(str, d.get("warnings") or []))
            refs = dict(_reference_for(R, kind, s))
            for src in ("rendered", "paper"):
                for p in MEHTA_PARAMS:
                    v, e = refs.get(src, {}).get(p, (None, None))
                    row[f"{src}_{p}"] = v
                    if src == "paper":
                        row[f"paper_{p}_stderr"] = e
            rows.append(row)
            hr = [kind, s.label]
            for p in MEHTA_PARAMS:
                cell = _pcell((d.get("params") or {}).get(p))
                for src in ("rendered", "paper"):
                    if src in refs:
                        v, e = refs[src][p]
                        cell += f"\n[{src}: {H.fmt_pm(v, e) if e else H.fmt_num(v)}]"
                hr.append(H.Raw(escape(cell).replace("\n", "<br>")))
            hr.append(H.fmt_num(d.get("redchi")))
            ok = bool(d.get("identifiable"))
            flag = "yes" if ok else '<span class="flag-bad">no</span>'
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
    parts = [H.table(["kind", "series", "η∞", "Δη", "τ (cycles)", "reduced χ²", "identifiable", "warnings"],
                     html_rows, num_cols={2, 3, 4, 5})]
    legend = "Fitted value ± standard error (lmfit). "
    if any_rendered:
        legend += "[rendered: …] the parameters the synthetic frames were rendered from. "
    if R.paper_reference:
        legend += f"[paper: …] {PAPER}, Fig. 3. "
    legend += ("identifiable (ftlab.fit, docs/fit.md): the law beats a constant η (F-test, p < 0.05) and "
               "τ has a finite error bar smaller than its value; otherwise the constant model is reported.")
    parts.append(f'<p class="muted">{escape(legend)} Table: tables/fits.csv.</p>')
    if any_rendered:
        parts.append(_closing_loop(R, exps))
    R.computed_from.append(("tables/fits.csv", "ftlab.fit.fit_law(law='mehta') on each series' η(n): "
                            "experiment η weighted by eta_err where given, simulation unweighted"))
    # global fits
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
    """Parameters recovered from the pixels against those rendered, in stderrs."""
    rows, csv = [], []
    for s in exps:
        d = R.fits.get(s.label)
        if not s.rendered or d is None:
            continue
        cells = _param_cells(d)
        hr, row = [s.label], {"series": s.label}
        for p in MEHTA_PARAMS:
            v, e = cells[p]
            t = s.rendered.get(p)
            z = (v - t) / e if (v is not None and e and t is not None) else None
            diff = f"{v - t:+.2g} (z {z:+.1f})" if z is not None else "—"
            hr += [H.fmt_num(t), H.fmt_pm(v, e), diff]
            row.update({f"rendered_{p}": t, p: v, f"{p}_stderr": e, f"{p}_z": z})
        rows.append(hr)
        csv.append(row)
    if not rows:
        return ""
    R.table(pd.DataFrame(csv), "closing_loop")
    R.computed_from.append(("tables/closing_loop.csv", "fitted (from frames → heights → η) against the "
                            "parameters the frames were rendered from; z = (fit − rendered)/stderr"))
    head = ["series"] + [f"{sym} {w}" for sym in ("η∞", "Δη", "τ") for w in ("rendered", "recovered", "difference")]
    return ("<h3>Closing the loop: parameters recovered from pixels against those rendered</h3>"
            + H.table(head, rows, num_cols=set(range(1, 10)))
            + '<p class="muted">difference = recovered − rendered, and z = difference/stderr: |z| ≲ 2 means the '
            "imaging chain returns the law it was given within its own error bars; a larger |z| with a tiny "
            "difference is a bias far below any physical resolution (synthetic frames are nearly noise-free).</p>")


def _global_block(R: _Report, kind: str, g: dict) -> str:
    """The shared-eta_inf fit of one kind: figure, per-series table, the test."""
    d, obj = g["dict"], g["obj"]
    fit = need("ftlab.fit", "the global fit figure")
    fig, ax = F.new_figure()
    fit.plot_global(obj, g["data"], ax=ax)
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


def _cycle_section(R: _Report, exps, cycle) -> str:
    with_h = [s for s in exps if s.heights is not None]
    if not with_h:
        return R.note("No heights table given (heights.csv from `ftlab images process`): "
                      "Fig. 2 (bottom) and the frame figure left out.")
    try:
        plots = need("ftlab.imaging.plots", "the one-cycle figure (Fig. 2, bottom)",
                     ("plot_time_series", "plot_overlay"))
    except MissingStage as exc:
        return R.note(f"Time series left out: {exc}.")
    parts = []
    s = with_h[0]
    c = _pick_cycle(s.heights, cycle)
    if "T_pile_C" not in s.heights.columns:
        parts.append(R.note(f"{s.label}: no temperature log (T_pile_C); the figure shows heights only."))
    fig = F.one_cycle(plots, s.heights, c)
    what = f"cycle {c}" if c is not None else "all frames"
    parts.append(R.fig(fig, "one_cycle", f"Fig. 2 (bottom), {s.label}, {what}: temperature in the pile, "
                       "water height and grain height against time."))
    R.computed_from.append(("figures/one_cycle", f"{s.label}: heights.csv columns time_s, h_water_mm, "
                            "h_grain_mm, T_pile_C"))
    try:
        parts.append(_overlay(R, s, c, plots))
    except MissingStage as exc:
        parts.append(R.note(f"Frame figure left out: {exc}."))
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
    io = need("ftlab.imaging.io", "the frame figure", ("read_frame",))
    from ftlab.report.inputs import InputFile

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


def _structure_section(R: _Report, sims) -> str:
    if not sims:
        return R.note("No simulation run given: Figs. 5 and 6 left out.")
    try:
        structure = need("ftlab.structure", "the Voronoi figures (Figs. 5 and 6)",
                         ("bulk_summary", "plot_pdf", "plot_sigma_eta"))
    except MissingStage as exc:
        return R.note(f"Voronoi figures left out: {exc}.")
    parts = []
    cells, labels, summary = [], [], []
    for s in sims:
        if len(s.cells) == 0:
            parts.append(R.note(f"{s.label}: no voronoi/cells_NNN.csv in {s.run_dir}: left out of Fig. 5."))
            continue
        picks = sorted({min(s.cells), max(s.cells)})
        for c in picks:
            df = read_cells(s.cells[c])
            from ftlab.report.inputs import InputFile

            s.files.append(InputFile.of(f"Voronoi cells, cycle {c}", s.cells[c]))
            cells.append(df)
            labels.append(f"{s.label}, {'initial' if c == min(s.cells) and c == 0 else f'cycle {c}'}")
            try:
                b = structure.bulk_summary(df)
            except InputError as exc:
                raise InputError(f"{s.cells[c]}: {exc}") from None
            d3 = (2.0 * float(df["radius"].mean())) ** 3  # bulk_summary needs radius: d = 2 <r>
            summary.append({"series": s.label, "cycle": c, **{k: b.get(k) for k in
                            ("n_bulk", "mu_v", "sigma_v", "eta", "k", "ks")},
                            "mu_v_d3": b.get("mu_v") / d3, "sigma_v_d3": b.get("sigma_v") / d3})
    if cells:
        parts.append(R.fig(F.voronoi_pdfs(structure, cells, labels), "voronoi_pdf",
                           "Fig. 5: PDF of the Voronoi volumes of the bulk cells, normalised as (V − μ_v)/σ_v, "
                           "initial piles and after cycling; the line is the Gamma distribution."))
        df = pd.DataFrame(summary)
        R.table(df, "voronoi_summary")
        parts.append(H.table(["series", "cycle", "bulk cells", "μ_v / d³", "σ_v / d³", "η = V_grain/μ_v", "Gamma k"],
                             [[r["series"], r["cycle"], r["n_bulk"], H.fmt_num(r["mu_v_d3"]), H.fmt_num(r["sigma_v_d3"]),
                               H.fmt_num(r["eta"]), H.fmt_num(r["k"])] for r in summary],
                             num_cols={1, 2, 3, 4, 5, 6}))
        R.computed_from.append(("tables/voronoi_summary.csv",
                                "ftlab.structure.bulk_summary on RUN/voronoi/cells_NNN.csv (bulk cells)"))
    tracks = [(s.cycles["eta_bulk"].to_numpy(float), s.cycles["sigma_v"].to_numpy(float), s.label)
              for s in sims if {"eta_bulk", "sigma_v"} <= set(s.cycles.columns)]
    if tracks:
        parts.append(R.fig(F.sigma_vs_eta(structure, tracks), "sigma_eta",
                           "Fig. 6: standard deviation σ_v of the Voronoi volumes against η along each run "
                           "(one point per cycle); dashed: Aste & Di Matteo's master curve as a guide."))
        R.computed_from.append(("figures/sigma_eta", "RUN/cycles.csv columns eta_bulk, sigma_v"))
    else:
        parts.append(R.note("No run has columns eta_bulk and sigma_v in cycles.csv: Fig. 6 left out."))
    figs = [p for p in parts if p.startswith("<figure")]
    rest = [p for p in parts if not p.startswith("<figure")]
    return '<div class="figs">' + "".join(figs) + "</div>" + "".join(rest)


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
        R.computed_from.append((f"η(n), {s.label}", f"{s.run_dir}/cycles.csv column {s.eta_col}"))
    parts.append(H.table(["result", "computed from"], [[a, b] for a, b in R.computed_from]))
    for s in sims:
        parts.append(f"<h3>Simulation {escape(s.label)}: {escape(str(s.run_dir))}</h3>")
        if s.manifest:
            keep = {k: v for k, v in s.manifest.items()
                    if not isinstance(v, (dict, list)) and not (isinstance(v, str) and "\n" in v)}
            parts.append(H.table(["manifest key", "value"], [[k, v] for k, v in keep.items()]))
        if s.scene:
            parts.append("<details open><summary>scene parameters (resolved scene.toml)</summary>"
                         + H.table(["key", "value"], _flat_toml(s.scene)) + "</details>")
    parts.append("<h3>Versions</h3>")
    parts.append(H.table(["package", "version"], [[k, v] for k, v in versions().items()]))
    return "".join(parts)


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
    sims = [load_simulation(s if isinstance(s, SimulationInput) else SimulationInput(Path(s)))
            for s in simulations]
    if not exps and not sims:
        raise InputError("ftlab report: nothing to report; give --experiment and/or --simulation")
    _disambiguate(experiments, exps, lambda s: f"{s.files[0].path.parent.name}/{s.files[0].path.name}")
    _disambiguate(simulations, sims, lambda s: s.run_dir.name)
    labels = [s.label for s in [*exps, *sims]]
    if len(set(labels)) != len(labels):
        dup = next(lb for lb in labels if labels.count(lb) > 1)
        raise InputError(f"two series share the label {dup!r}; give each its own with --label / --sim-label")
    options = {"paper_reference": paper_reference, "cycle": cycle, "title": title,
               "labels": labels, "rendered": [e.rendered for e in exps]}
    record = _inputs_record(exps, sims, options)
    key = record["digest"]  # what the guard compares: the inputs named, and the options
    _guard_out(out, record, force)
    previous = _previous_outputs(out)
    out.mkdir(parents=True, exist_ok=True)
    R = _Report(out, paper_reference)
    for s in [*exps, *sims]:
        R.notes.extend(s.notes)
    fit_notes = _fit_all(R, exps, sims)
    def safe(fn, *a):
        try:
            return fn(*a)
        except MissingStage as exc:  # a module of another stage is not in this build
            return R.note(f"Left out: {exc}.")

    sections = [
        ("eta", "Packing fraction against cycle (Fig. 3)", fit_notes + safe(_eta_section, R, exps, sims)),
        ("params", "Fitted parameters", safe(_params_section, R, exps, sims)),
        ("cycle", "One freeze–thaw cycle (Fig. 2)", safe(_cycle_section, R, exps, cycle)),
        ("structure", "Voronoi structure (Figs. 5 and 6)", safe(_structure_section, R, sims)),
    ]
    record = _inputs_record(exps, sims, options)  # now with the frames and cells read
    sections.append(("provenance", "Provenance", _provenance_section(R, exps, sims, record)))
    rows = []
    for kind, g in (("experiment", exps), ("simulation", sims)):
        for s in g:
            x, y, _ = _series_xy(kind, s)
            d = R.fits.get(s.label)
            eta_inf = _pcell((d or {}).get("params", {}).get("eta_inf")) if d else "—"
            rows.append([kind, s.label, len(x), H.fmt_num(float(y[0])), H.fmt_num(float(y[-1])), eta_inf])
    verdicts = "".join(f"<li>{escape(k)}: {escape(str(g['dict'].get('comparison', {}).get('verdict', '—')))}</li>"
                       for k, g in R.global_fits.items())
    notes = "".join(f"<li>{escape(n)}</li>" for n in R.notes) or "<li>none: every section is present</li>"
    sections.insert(0, ("summary", "Series and notes",
                        "<p>Series, each labelled by its initial packing:</p>"
                        + H.table(["kind", "series", "points", "η first", "η last", "η∞ (Mehta fit)"], rows,
                                  num_cols={2, 3, 4, 5})
                        + (f"<p>Does η∞ depend on the start? (global fit, shared η∞)</p><ul>{verdicts}</ul>"
                           if verdicts else "")
                        + f"<p>Notes (what is left out and why):</p><ul>{notes}</ul>"))
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    meta = f"ftlab {ftlab.__version__} · generated {now} · reference: {PAPER}"
    atomic_write_text(out / "report.html", H.page(title, meta, sections))
    fits_json = {k: v for k, v in R.fits.items()}
    write_json(out / "report.json", {
        "ftlab": ftlab.__version__, "key": key, "inputs": record, "fits": fits_json,
        "global_fits": {k: v["dict"] for k, v in R.global_fits.items()},
        "figures": R.figures, "tables": R.tables, "notes": R.notes, "versions": versions(),
    })
    _drop_stale(out, previous, R.figures, R.tables)
    return {"html": out / "report.html", "fits": fits_json,
            "global_fits": {k: v["dict"] for k, v in R.global_fits.items()},
            "figures": R.figures, "tables": R.tables, "notes": R.notes}
