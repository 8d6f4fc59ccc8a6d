"""The report's comparison (issue 19): one observable on both sides, the flags
on the page, units on every axis, ensemble folders with bands, and the
virtual camera's pixel-eta against the packing's eta. Inputs are written here
with known ground truth."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from ftlab.report import figures as F
from ftlab.report.build import ExperimentInput, SimulationInput, build_report
from test_report_fixtures import LOOSE, SIM_DENSE, SIM_LOOSE, mehta, write_eta, write_run

UNIT = re.compile(r"\((?:[^()]|\([^()]*\))+\)\s*$")  # a label ending in "(unit)"


def _unsettled_run(path, capped=(2, 3, 5)):
    """A run whose cycles in ``capped`` ended at the settle cap (static = 0),
    and whose scene says bulk_margin = 1.5 d."""
    run = write_run(path, SIM_LOOSE, cycles=10, seed=7)
    c = pd.read_csv(run / "cycles.csv")
    c["static"] = [0 if n in capped else 1 for n in c["cycle"]]
    c.to_csv(run / "cycles.csv", index=False)
    text = (run / "scene.toml").read_text() + "\n[freeze_thaw]\nbulk_margin = 1.5\n"
    (run / "scene.toml").write_text(text)
    return run


def _tau_undetermined_run(path):
    """A dense run whose whole change happens in the first cycle (tau = 0.3
    cycles) under noise 3 times the step's tail: the Mehta fit cannot pin tau
    (constructed: relative error of tau well over 50 %, or a bound)."""
    run = write_run(path, SIM_DENSE, cycles=10, seed=8)
    c = pd.read_csv(run / "cycles.csv")
    rng = np.random.default_rng(3)
    n = c["cycle"].to_numpy(float)
    c["eta_bulk"] = 0.6 + 0.004 * np.exp(-n / 0.3) + rng.normal(0, 1e-3, n.size)
    c["eta_height"] = c["eta_bulk"] - 0.01
    c.to_csv(run / "cycles.csv", index=False)
    return run


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    eta = write_eta(d / "eta_loose.csv", LOOSE, seed=21)
    runs = [_unsettled_run(d / "run_loose"), _tau_undetermined_run(d / "run_dense")]
    figs = {}
    real_save = F.save

    def keep(fig, figdir, name):  # the figures as matplotlib objects, before they are closed
        figs[name] = [(ax.get_xlabel(), ax.get_ylabel(), ax.get_visible(), len(ax.images), ax)
                      for ax in fig.get_axes()]
        figs[name + ":collections"] = [type(c).__name__ for ax in fig.get_axes() for c in ax.collections]
        return real_save(fig, figdir, name)

    F.save = keep
    try:
        res = build_report([ExperimentInput(eta)], [SimulationInput(r) for r in runs], d / "rep",
                           paper_reference=True)
    finally:
        F.save = real_save
    return d, res, figs, (d / "rep" / "report.html").read_text()


def test_unsettled_cycles_are_flagged_on_the_page(report):
    # constructed: cycles 2, 3, 5 of 10 have static = 0
    _, res, _, html = report
    assert "3 of 10 cycles (cycles 2–3, 5)" in html
    assert any("3 of 10 cycles ended at the settle cap" in w for w in res["flags"])
    assert "Flags</b>: none" not in html


def test_undetermined_tau_is_not_identifiable_and_shown_as_a_bound(report):
    d, res, _, html = report
    fits = pd.read_csv(d / "rep" / "tables" / "fits.csv")
    dense = fits[(fits["kind"] == "simulation") & (fits["start"] == "dense") & (fits["eta"] == "η_height")].iloc[0]
    # the rule (ftlab.report.flags): relative error > 50 %, a bound hit, or the constant model
    rel = dense["tau_stderr"] / dense["tau"] if np.isfinite(dense["tau_stderr"]) else math.inf
    assert rel > 0.5 or "bound" in dense["tau_shown"] or "constant" in dense["tau_shown"]
    assert not bool(dense["identifiable"])
    assert "not identifiable" in dense["tau_shown"]
    assert dense["tau_shown"] in html
    assert any("τ not identifiable" in w for w in res["flags"])
    # the loose experiment (tau = 3.5, noise 5e-4) is determined: its value +- error, no flag
    exp = fits[fits["kind"] == "experiment"].iloc[0]
    assert bool(exp["identifiable"]) and exp["tau_stderr"] / exp["tau"] < 0.5


def test_each_eta_says_its_definition_and_bulk_margin(report):
    _, _, _, html = report
    from ftlab.report.flags import ETA_DEFINITIONS

    for k in ("experiment", "eta_height", "eta_bulk"):
        assert ETA_DEFINITIONS[k].replace("'", "&#x27;") in html
    # the scene's bulk margin (1.5 d) and the default of the run without one (2 d)
    assert "1.5 d (η_bulk, σ_v)" in html and "2 d (η_bulk, σ_v)" in html


def test_verdict_sentence_with_numbers(report):
    d, res, _, html = report
    v = [s for s in res["verdicts"] if s.startswith("loose start, η∞")]
    assert len(v) == 1
    fits = pd.read_csv(d / "rep" / "tables" / "fits.csv")
    e = fits[fits["kind"] == "experiment"].iloc[0]
    s = fits[(fits["kind"] == "simulation") & (fits["start"] == "loose") & (fits["eta"] == "η_height")].iloc[0]
    # reference: the two fitted eta_inf and their difference in combined stderrs, computed here
    z = (e["eta_inf"] - s["eta_inf"]) / math.hypot(e["eta_inf_stderr"], s["eta_inf_stderr"])
    assert f"difference {e['eta_inf'] - s['eta_inf']:+.4f}" in v[0]
    assert (f"agree ({abs(z):.1f} σ)" if abs(z) <= 2 else f"differ ({abs(z):.1f} σ)") in v[0]
    assert 'class="verdict"' in html and html.index('class="verdict"') < html.index('id="eta"')


def test_every_figure_has_axis_labels_with_units(report):
    _, res, figs, _ = report
    assert set(res["figures"]) <= {k for k in figs if ":" not in k}
    for name in res["figures"]:
        for xl, yl, visible, n_img, ax in figs[name]:
            if not visible or not (ax.lines or ax.collections or ax.images):
                continue
            assert UNIT.search(yl), f"{name}: y label {yl!r} has no unit"
            # a shared x axis labels only its bottom panel
            if xl or not ax.get_shared_x_axes().get_siblings(ax)[1:]:
                assert UNIT.search(xl), f"{name}: x label {xl!r} has no unit"


def test_cycle_ticks_are_integers(report):
    _, _, figs, _ = report
    for xl, _, _, _, ax in figs["eta_comparison"]:
        ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks)


def test_one_colour_per_start_in_every_figure(report):
    _, _, figs, _ = report
    # the loose series is drawn in the loose colour in Fig. 3, the global fit... wherever it appears
    from matplotlib.colors import to_hex

    for name in ("eta_comparison", "eta_views", "sigma_eta"):
        for _, _, _, _, ax in figs[name]:
            for line in ax.lines:
                if line.get_label().startswith(("experiment: loose", "simulation (η_height): loose", "loose")):
                    assert to_hex(line.get_color()) == F.START_COLORS["loose"]


# --------------------------------------------------------------------------- ensembles
def write_ensemble(folder, scenes=(("quick_loose", SIM_LOOSE), ("quick_dense", SIM_DENSE)), n_real=4, cycles=8,
                   seed=5):
    """An ensemble folder in the agreed format (realisations.csv, ensemble.csv,
    summary.json, ensemble.toml), from n_real noisy realisations of a Mehta law
    per scene; the statistics are computed here, by their definitions."""
    from scipy import stats

    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    real, ens = [], []
    for scene, p in scenes:
        for r in range(n_real):
            for n in range(cycles + 1):
                eb = float(mehta(n, p) + rng.normal(0, 1e-3))
                real.append({"scene": scene, "realisation": r, "seed": 100 + r, "cycle": n, "eta_bulk": eb,
                             "eta_height": eb - 0.01, "eta_core": eb + 0.002, "sigma_v": 0.05 - 0.2 * (eb - 0.57),
                             "static": 0 if (r == 0 and n == 3) else 1, "cpu_s": 1.0})
    df = pd.DataFrame(real)
    for (scene, n), g in df.groupby(["scene", "cycle"], sort=False):
        row = {"scene": scene, "cycle": n, "n": len(g)}
        for col in ("eta_bulk", "eta_height", "sigma_v"):
            v = g[col].to_numpy(float)
            m, sd = v.mean(), v.std(ddof=1)
            sem = sd / math.sqrt(v.size)
            h = stats.t.ppf(0.975, v.size - 1) * sem
            row.update({f"{col}_mean": m, f"{col}_sd": sd, f"{col}_sem": sem, f"{col}_lo": m - h,
                        f"{col}_hi": m + h})
        ens.append(row)
    df.to_csv(folder / "realisations.csv", index=False)
    pd.DataFrame(ens).to_csv(folder / "ensemble.csv", index=False)
    iv = {"value": 0.6, "lo": 0.59, "hi": 0.61}
    json.dump({"scenes": {s: {"eta_inf_mehta": iv, "eta_inf_map": iv, "tau": iv, "n_realisations": n_real,
                              "cycles": cycles} for s, _ in scenes}, "common_eta_inf": {}},
              open(folder / "summary.json", "w"))
    (folder / "ensemble.toml").write_text(f'scenes = ["quick_loose", "quick_dense"]\nrealisations = {n_real}\n'
                                          f'cycles = {cycles}\nseed = "base + realisation"\n')
    return folder


def test_an_ensemble_folder_gives_one_series_per_scene_with_bands(tmp_path):
    from ftlab.fit import fit_law

    ens = write_ensemble(tmp_path / "ens")
    figs = {}
    real_save = F.save

    def keep(fig, figdir, name):
        figs[name] = [type(c).__name__ for ax in fig.get_axes() for c in ax.collections]
        return real_save(fig, figdir, name)

    F.save = keep
    try:
        res = build_report([], [SimulationInput(ens)], tmp_path / "rep")
    finally:
        F.save = real_save
    labels = sorted(res["fits"])
    assert len(labels) == 2 and all("realisations]" in lb for lb in labels)
    # bands: the 95 % interval of the mean drawn as filled regions (one per scene)
    assert figs["eta_comparison"].count("FillBetweenPolyCollection") + \
        figs["eta_comparison"].count("PolyCollection") >= 2
    # the fit is weighted by the standard error of the ensemble mean: the same call made here
    e = pd.read_csv(ens / "ensemble.csv")
    g = e[e["scene"] == "quick_loose"]
    ref = fit_law(g["cycle"].to_numpy(float), g["eta_height_mean"].to_numpy(float),
                  sigma=g["eta_height_sem"].to_numpy(float), law="mehta").to_dict()
    lab = next(lb for lb in labels if "quick_loose" in lb)
    assert res["fits"][lab]["params"]["eta_inf"]["value"] == pytest.approx(ref["params"]["eta_inf"]["value"],
                                                                          rel=1e-12)
    # realisation 0 of each scene hit the settle cap at cycle 3: 1 of 4 x 8 protocol settles per scene
    assert sum("1 of 32 (realisation, cycle) settles ended at the settle cap" in w for w in res["flags"]) == 2


# --------------------------------------------------------------------------- the virtual camera
def test_camera_section_sets_pixel_eta_beside_the_packing_s(tmp_path):
    run = write_run(tmp_path / "run", SIM_LOOSE, cycles=4, seed=9)
    cam = tmp_path / "frames"
    cam.mkdir()
    n = np.arange(5)
    true = mehta(n, SIM_LOOSE) - 0.01
    rows = [{"frame": 3 * c + j, "cycle": c, "phase": "warm", "eta_true": true[c]} for c in n for j in range(3)]
    pd.DataFrame(rows).to_csv(cam / "truth.csv", index=False)
    pix = true + np.array([0.0, 2e-4, -1e-4, 3e-4, 1e-4])  # constructed pixel errors
    pd.DataFrame({"cycle": n, "eta": pix, "eta_err": 2e-4}).to_csv(cam / "eta.csv", index=False)
    res = build_report([], [SimulationInput(run, camera=cam)], tmp_path / "rep")
    assert "camera" in res["figures"]
    t = pd.read_csv(tmp_path / "rep" / "tables" / "camera.csv")
    np.testing.assert_allclose(t["difference"], pix - true, atol=1e-15)
