"""ftlab report: figures present, table values equal to the fits, HTML valid and
self-contained, missing pieces left out with a note, no overwrite of another
report. Inputs are built here with known ground truth (test_report_fixtures);
the flags, units, ensembles and the virtual camera: test_report_compare.py."""
from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

from ftlab.cli import main
from ftlab.errors import InputError
from ftlab.reference import MEHTA_FITS
from ftlab.report.build import ExperimentInput, SimulationInput, build_report
from test_report_fixtures import DENSE, LOOSE, SIM_DENSE, SIM_LOOSE, write_eta, write_heights, write_run

PARAMS = ("eta_inf", "delta_eta", "tau")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    return {
        "eta_loose": write_eta(d / "eta_loose.csv", LOOSE, seed=11),
        "eta_dense": write_eta(d / "eta_dense.csv", DENSE, seed=12),
        "heights": write_heights(d / "heights.csv"),
        "run_loose": write_run(d / "run_loose", SIM_LOOSE, seed=3),
        "run_dense": write_run(d / "run_dense", SIM_DENSE, seed=4),
    }


@pytest.fixture(scope="module")
def full(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "rep"
    np.seterr(all="raise")
    try:
        res = build_report(
            [ExperimentInput(inputs["eta_loose"], heights=inputs["heights"]), ExperimentInput(inputs["eta_dense"])],
            [SimulationInput(inputs["run_loose"]), SimulationInput(inputs["run_dense"])],
            out, paper_reference=True)
    finally:
        np.seterr(all="warn")
    return out, res


class _Checker(HTMLParser):
    """Tag balance, and every URL an element could fetch."""

    VOID = {"meta", "img", "br", "hr", "link", "input", "source", "col", "wbr"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors, self.urls, self.imgs, self.tags = [], [], [], [], set()

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        a = dict(attrs)
        for k in ("src", "href", "data", "poster", "action", "srcset"):
            if k in a:
                self.urls.append(a[k])
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes <{self.stack[-1] if self.stack else None}>")
        else:
            self.stack.pop()


def _check_html(text):
    c = _Checker()
    c.feed(text)
    c.close()
    return c


def test_figures_present_and_embedded(full):
    out, res = full
    expected = {"eta_comparison", "eta_views", "collapse", "global_experiment", "global_simulation",
                "one_cycle", "voronoi_pdf", "sigma_eta"}
    assert expected <= set(res["figures"])
    for name in res["figures"]:
        png = (out / "figures" / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / "figures" / f"{name}.pdf").read_bytes()[:5] == b"%PDF-"
    c = _check_html((out / "report.html").read_text())
    # one embedded image per figure, each the very PNG written to figures/
    assert len(c.imgs) == len(res["figures"])
    embedded = {base64.b64decode(s.split(",", 1)[1]) for s in c.imgs}
    assert embedded == {(out / "figures" / f"{n}.png").read_bytes() for n in res["figures"]}


def test_html_valid_and_self_contained(full):
    out, _ = full
    text = (out / "report.html").read_text()
    c = _check_html(text)
    assert c.errors == [] and c.stack == []
    assert {"html", "head", "body", "title", "table", "figure"} <= c.tags
    # nothing to fetch: images are data: URIs, links are in-page anchors
    assert c.urls and all(u.startswith("data:image/png;base64,") or u.startswith("#") for u in c.urls)
    assert "<script" not in text and "@import" not in text and "url(" not in text
    assert not re.search(r"https?://", text)


def test_table_values_equal_the_fits(full, inputs):
    from ftlab.fit import fit_law

    out, res = full
    fits = pd.read_csv(out / "tables" / "fits.csv")
    assert len(fits) == 6  # 2 experiments, 2 simulations x 2 views (eta_height, eta_bulk)
    for path, truth in ((inputs["eta_loose"], LOOSE), (inputs["eta_dense"], DENSE)):
        df = pd.read_csv(path)
        # reference: the same fit called directly on the same table
        ref = fit_law(df["cycle"].to_numpy(float), df["eta"].to_numpy(float), sigma=df["eta_err"].to_numpy(float),
                      law="mehta").to_dict()
        row = fits[(fits["kind"] == "experiment") & (fits["start"] == ("loose" if truth is LOOSE else "dense"))]
        assert len(row) == 1
        row = row.iloc[0]
        for p in PARAMS:
            assert row[p] == pytest.approx(ref["params"][p]["value"], rel=1e-12)
            assert row[f"{p}_stderr"] == pytest.approx(ref["params"][p]["stderr"], rel=1e-12)
            # ground truth: the law the table was drawn from, within 4 standard errors
            assert abs(row[p] - truth[p]) < 4 * row[f"{p}_stderr"]
            # the paper's values as the reference column (DESIGN.md table)
            kind_start = ("experiment", "loose" if truth is LOOSE else "dense")
            assert row[f"paper_{p}"] == MEHTA_FITS[kind_start][p][0]
            assert row[f"paper_{p}_stderr"] == MEHTA_FITS[kind_start][p][1]
        assert bool(row["identifiable"]) is True
        assert row["redchi"] == pytest.approx(ref["redchi"], rel=1e-12)
    # the HTML shows the same numbers, value ± stderr rounded to the stderr's 2 digits
    text = (out / "report.html").read_text()
    from ftlab.report.html import fmt_pm

    for _, r in fits.iterrows():
        for p in PARAMS[:2]:
            assert fmt_pm(r[p], r[f"{p}_stderr"]) in text
        # tau: its value +- stderr where determined, else the bound the table names
        assert (fmt_pm(r["tau"], r["tau_stderr"]) if r["identifiable"] else r["tau_shown"]) in text
    # the JSON record carries the fits verbatim
    rec = json.loads((out / "report.json").read_text())
    assert set(rec["fits"]) == set(fits["series"])


def test_simulation_fit_recovers_law(full):
    out, _ = full
    fits = pd.read_csv(out / "tables" / "fits.csv").set_index(["kind", "start", "eta"])
    # ground truth: cycles.csv eta_bulk drawn from SIM_LOOSE / SIM_DENSE with noise 3e-4, and
    # eta_height = eta_bulk - 0.01 (the fixture): the compared view is eta_height, the second eta_bulk
    for start, truth in (("loose", SIM_LOOSE), ("dense", SIM_DENSE)):
        for view, shift in (("η_height", 0.01), ("η_bulk (second view)", 0.0)):
            r = fits.loc[("simulation", start, view)]
            assert abs(r["eta_inf"] - (truth["eta_inf"] - shift)) < 4 * r["eta_inf_stderr"]
            assert abs(r["delta_eta"] - truth["delta_eta"]) < 4 * r["delta_eta_stderr"]


def test_global_fit_shares_eta_inf(full):
    out, res = full
    g = pd.read_csv(out / "tables" / "global_fit_experiment.csv")
    # one shared value: every series carries the same eta_inf
    assert g["eta_inf"].nunique() == 1
    assert g["eta_inf"].iloc[0] == pytest.approx(res["global_fits"]["experiment"]["shared"]["eta_inf"]["value"],
                                                 rel=1e-12)
    # truth: 0.592 and 0.596 differ by ~20 noise-limited stderrs -> sharing must be rejected
    # (the column is always written; a missing verdict reads back as NaN, and bool(NaN) is True,
    # so require a real boolean True)
    assert g["shared_rejected"].dtype == bool and g["shared_rejected"].iloc[0]
    assert res["global_fits"]["experiment"]["comparison"]["p_value"] < 0.05


def test_labels_by_initial_packing(full, inputs):
    out, _ = full
    text = (out / "report.html").read_text()
    # reference: eta at cycle 0 of each input table; starts by DESIGN's eta0 (loose ~0.57, dense > 0.60)
    # (a simulation's start is classified on eta_bulk: the pile's, whichever eta is compared)
    for key, col, start, sym in (("eta_loose", "eta", "loose", "η0"), ("eta_dense", "eta", "dense", "η0"),
                                 ("run_loose", "eta_bulk", "loose", "η0,bulk"),
                                 ("run_dense", "eta_bulk", "dense", "η0,bulk")):
        p = inputs[key] if key.startswith("eta") else inputs[key] / "cycles.csv"
        eta0 = pd.read_csv(p)[col].iloc[0]
        assert f"{start} start ({sym} = {eta0:.3f})" in text


def test_provenance_checksums(full, inputs):
    from ftlab.provenance import sha256

    out, _ = full
    tab = pd.read_csv(out / "tables" / "inputs.csv")
    want = {str(inputs["eta_loose"]), str(inputs["run_loose"] / "cycles.csv"),
            str(inputs["run_loose"] / "scene.toml"), str(inputs["heights"])}
    assert want <= set(tab["path"])
    for _, r in tab.iterrows():
        assert r["sha256"] == sha256(r["path"])  # reference: hash of the file as it is
    text = (out / "report.html").read_text()
    assert "protocol.dilation" in text  # the scene's parameters are listed
    assert "numpy" in text and "lmfit" in text  # versions


def test_voronoi_summary_from_cells(full, inputs):
    out, _ = full
    v = pd.read_csv(out / "tables" / "voronoi_summary.csv")
    assert len(v) == 4 and set(v["cycle"]) == {0, 20}
    cells = pd.read_csv(inputs["run_loose"] / "voronoi" / "cells_000.csv")
    bulk = cells[cells["bulk"] == 1]["volume"]
    r = v[(v["cycle"] == 0) & v["series"].str.startswith("loose")].iloc[0]
    # reference: mean and std of the bulk cells' volumes, computed here
    assert r["n_bulk"] == len(bulk)
    assert r["mu_v"] == pytest.approx(bulk.mean(), rel=1e-9)
    assert r["sigma_v"] == pytest.approx(bulk.std(ddof=1), rel=1e-9)  # sample std (docs/structure.md)
    assert r["eta"] == pytest.approx(np.pi / 6 / bulk.mean(), rel=1e-9)  # V_grain / mu_v, d = 1


def test_missing_pieces_leave_notes(inputs, tmp_path):
    # no simulation, no heights, no temperature
    res = build_report([ExperimentInput(inputs["eta_loose"])], [], tmp_path / "r")
    notes = " ".join(res["notes"])
    assert "No simulation series given" in notes
    assert "No heights table given" in notes
    assert "global fit" in notes.lower()
    assert "sigma_eta" not in res["figures"] and "eta_comparison" in res["figures"]
    text = (tmp_path / "r" / "report.html").read_text()
    assert "No simulation run given" in text


def test_a_bug_in_a_stage_is_not_a_note(inputs, tmp_path, monkeypatch):
    # issue 21 item 6: no "stage not in this build" scaffolding; a bug in
    # another stage (here a NameError inside fit_law) raises instead of
    # becoming a note on the page
    import ftlab.fit

    def broken(*a, **k):
        raise NameError("name 'x' is not defined")

    monkeypatch.setattr(ftlab.fit, "fit_law", broken)
    with pytest.raises(NameError):
        build_report([ExperimentInput(inputs["eta_loose"])], [SimulationInput(inputs["run_loose"])], tmp_path / "r")


def test_refuses_to_overwrite_a_different_report(inputs, tmp_path):
    out = tmp_path / "r"
    build_report([ExperimentInput(inputs["eta_loose"])], [], out)
    build_report([ExperimentInput(inputs["eta_loose"])], [], out)  # same inputs: rebuilt in place
    with pytest.raises(InputError, match="other inputs"):
        build_report([ExperimentInput(inputs["eta_dense"])], [], out)
    build_report([ExperimentInput(inputs["eta_dense"])], [], out, force=True)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        build_report([ExperimentInput(inputs["eta_loose"])], [], tmp_path / "other")


def test_cli_report_and_errors(inputs, tmp_path, capsys):
    rc = main(["report", "--experiment", str(inputs["eta_loose"]), str(inputs["eta_dense"]),
               "--label", "loose", "dense", "--simulation", str(inputs["run_loose"]), "--out",
               str(tmp_path / "r"), "--paper-reference"])
    assert rc == 0
    assert (tmp_path / "r" / "report.html").is_file()
    fits = pd.read_csv(tmp_path / "r" / "tables" / "fits.csv")
    assert list(fits["series"])[:2] == ["loose", "dense"]
    bad = tmp_path / "bad.csv"
    pd.DataFrame({"cycle": [0, 1], "packing": [0.5, 0.6]}).to_csv(bad, index=False)
    assert main(["report", "--experiment", str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "eta" in err and "Traceback" not in err
    # a label count that does not match the series
    assert main(["report", "--experiment", str(inputs["eta_loose"]), "--label", "a", "b",
                 "--out", str(tmp_path / "c")]) == 2


def test_fractional_cycle_numbers_refused(tmp_path, capsys):
    # cycles 0, 0.5, 1, ... were truncated by astype(int) into duplicate cycles 0, 0, 1, 1, ...
    # and fitted as such; a whole cycle number is the eta.csv contract
    frac = tmp_path / "frac.csv"
    pd.DataFrame({"cycle": [0, 0.5, 1, 1.5, 2, 2.5], "eta": [0.58, 0.59, 0.595, 0.597, 0.598, 0.5985]}).to_csv(
        frac, index=False)
    assert main(["report", "--experiment", str(frac), "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert "frac.csv" in err and "'cycle' row 1: 0.5 is not a whole cycle number" in err and "Traceback" not in err
    assert not (tmp_path / "f" / "report.html").exists()


def test_noise_level_reported(full):
    out, _ = full
    fits = pd.read_csv(out / "tables" / "fits.csv").set_index(["kind", "start"])
    fits = fits[~fits.index.duplicated()]
    # eta_err = NOISE is the true noise: reduced chi^2 ~ 1 (19 dof: 0.3 < chi2/dof < 2.2 at 99.8 %)
    assert 0.3 < fits.loc[("experiment", "loose"), "redchi"] < 2.2


def test_cli_from_frames_heights_and_temperature(tmp_path):
    """heights.csv (no temperature) + a temperature log + frames -> eta(n), Fig. 2, overlay."""
    import json as _json

    from ftlab.imaging import cycles_from_heights, process_frames
    from ftlab.imaging.synth import render_series

    # ground truth: a Mehta law rendered into 320x256 frames, 4 cycles
    truth = 0.592 - 0.019 * np.exp(-np.arange(5) / 3.5)
    fr = tmp_path / "frames"
    render_series(fr, truth, frames_per_cycle=6, image_size=(320, 256), seed=5)
    cal = _json.loads((fr / "calibration.json").read_text())
    df = process_frames(fr, times=fr / "times.csv", mm_per_px=cal["mm_per_px"])
    assert "T_pile_C" not in df.columns
    heights = tmp_path / "heights.csv"
    df.to_csv(heights, index=False)
    rc = main(["report", "--experiment", str(heights), "--temperature", str(fr / "temperature.csv"),
               "--frames", str(fr), "--grain-mass-g", str(cal["grain_mass_g"]), "--h0-mm", str(cal["h0_mm"]),
               "--out", str(tmp_path / "r")])
    assert rc == 0
    res = json.loads((tmp_path / "r" / "report.json").read_text())
    assert {"eta_comparison", "one_cycle", "frame_interfaces"} <= set(res["figures"])
    got = pd.read_csv(tmp_path / "r" / "tables" / "eta_series.csv")
    # reference 1: the imaging stage's own eta(n), called directly on the same table
    ref = cycles_from_heights(pd.read_csv(heights), grain_mass_g=cal["grain_mass_g"], h0_mm=cal["h0_mm"])
    np.testing.assert_allclose(got["eta"].to_numpy(), ref["eta"].to_numpy(), rtol=1e-12)
    # reference 2: the law the frames were rendered from (imaging accuracy ~1e-4 on these frames)
    np.testing.assert_allclose(got["eta"].to_numpy(), truth, atol=1e-3)
    roles = set(pd.read_csv(tmp_path / "r" / "tables" / "inputs.csv")["role"])
    assert {"heights table", "temperature log", "frame shown"} <= roles


def test_colliding_default_labels_get_the_run_name(inputs, tmp_path):
    import shutil

    # two copies of one run: same eta0, so the same default label -> the folder name is added
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(inputs["run_loose"], a)
    shutil.copytree(inputs["run_loose"], b)
    res = build_report([], [SimulationInput(a), SimulationInput(b)], tmp_path / "r")
    labels = sorted(res["fits"])
    assert len(labels) == 2 and labels[0].endswith("[a]") and labels[1].endswith("[b]")
    with pytest.raises(InputError, match="share the label"):  # labels the user chose are not changed
        build_report([], [SimulationInput(a, label="x"), SimulationInput(b, label="x")], tmp_path / "r2")


def test_a_crash_in_fit_global_is_a_note(inputs, tmp_path, monkeypatch):
    import ftlab.fit

    def broken(*a, **k):
        raise AttributeError("'NoneType' object has no attribute 'params'")

    monkeypatch.setattr(ftlab.fit, "fit_global", broken)
    res = build_report([ExperimentInput(inputs["eta_loose"]), ExperimentInput(inputs["eta_dense"])], [],
                       tmp_path / "r")
    assert any("fit_global raised AttributeError" in n for n in res["notes"])
    assert len(res["fits"]) == 2 and res["global_fits"] == {}  # the single fits are still there


def test_rebuild_drops_the_old_report_s_stale_figures(inputs, tmp_path):
    # first with a simulation (its figures and tables), then --force without one
    out = tmp_path / "r"
    first = build_report([ExperimentInput(inputs["eta_loose"])], [SimulationInput(inputs["run_loose"])], out)
    gone_f = sorted(set(first["figures"]) - {"eta_comparison"})
    assert gone_f and all((out / "figures" / f"{n}.png").exists() for n in gone_f)
    (out / "figures" / "mine.png").write_bytes(b"not ftlab's")      # a user's file stays
    second = build_report([ExperimentInput(inputs["eta_loose"])], [], out, force=True)
    stale_f = set(first["figures"]) - set(second["figures"])
    stale_t = set(first["tables"]) - set(second["tables"])
    assert stale_f and stale_t
    for n in stale_f:
        assert not (out / "figures" / f"{n}.png").exists() and not (out / "figures" / f"{n}.pdf").exists()
    for n in stale_t:
        assert not (out / "tables" / f"{n}.csv").exists()
    for n in second["figures"]:
        assert (out / "figures" / f"{n}.png").exists()
    assert (out / "figures" / "mine.png").read_bytes() == b"not ftlab's"
