"""ftlab demo: stage markers (reuse, redo, refuse), the guard against another
run's folder, and the whole chain on a reduced setting."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from ftlab.errors import FtlabError, InputError
from ftlab.report import demo
from ftlab.report.demo import DemoConfig, _Demo, _guard, config_for, mehta_eta, run_demo


def test_mehta_truth_is_the_papers_law():
    # reference: DESIGN.md table, experiment loose 0.592, 0.019, 3.5 -> eta(0) = 0.573, eta(3.5) = 0.592 - 0.019/e
    eta = mehta_eta(demo.SERIES["loose"], 20)
    assert eta.shape == (21,)
    assert eta[0] == pytest.approx(0.573, abs=1e-12)
    assert np.interp(3.5, np.arange(21), eta) == pytest.approx(0.592 - 0.019 / np.e, abs=2e-4)
    assert demo.SERIES["dense"] == {"eta_inf": 0.596, "delta_eta": -0.021, "tau": 3.4}


def test_stage_reuse_redo_and_refuse(tmp_path):
    calls = []

    def fn():
        calls.append(1)
        (tmp_path / "a").mkdir(exist_ok=True)
        (tmp_path / "a" / "x.txt").write_text("payload")

    D = _Demo(tmp_path, DemoConfig(), quiet=True, n_stages=1)
    out1 = D.stage("s", {"k": 1}, [tmp_path / "a"], fn)
    assert calls == [1] and out1 == {"a/x.txt": demo.sha256(tmp_path / "a" / "x.txt")}
    D.stage("s", {"k": 1}, [tmp_path / "a"], fn)  # same inputs, outputs intact: reused
    assert calls == [1] and D.log[-1]["reused"] is True
    (tmp_path / "a" / "x.txt").write_text("edited")  # outputs changed: the stage runs again
    D.stage("s", {"k": 1}, [tmp_path / "a"], fn)
    assert calls == [1, 1] and (tmp_path / "a" / "x.txt").read_text() == "payload"
    with pytest.raises(InputError, match="other inputs"):
        D.stage("s", {"k": 2}, [tmp_path / "a"], fn)  # a different run's stage: refused
    assert calls == [1, 1]


def test_stage_that_writes_nothing_fails(tmp_path):
    D = _Demo(tmp_path, DemoConfig(), quiet=True, n_stages=1)
    with pytest.raises(FtlabError, match="wrote none"):
        D.stage("s", {}, [tmp_path / "missing"], lambda: None)


def test_guard_refuses_other_folders(tmp_path):
    cfg = config_for(reduced=True)
    _guard(tmp_path / "new", cfg)  # absent: fine
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "thesis.tex").write_text("mine")
    with pytest.raises(InputError, match="not a demo folder"):
        _guard(tmp_path / "busy", cfg)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "demo.json").write_text(json.dumps({"mode": "quick", "config": {"cycles": 20}}))
    with pytest.raises(InputError, match="other settings"):
        _guard(tmp_path / "other", cfg)


def test_demo_chain_reduced(tmp_path):
    out = tmp_path / "demo"
    res = run_demo(out, reduced=True, quiet=True)
    assert res["html"].is_file()
    assert all(not s["reused"] for s in res["stages"])
    fits = pd.read_csv(out / "report" / "tables" / "fits.csv")
    assert set(fits["kind"]) == {"experiment", "simulation"}
    # each simulation ran its 3 cycles: 4 rows of eta(n) (cycle 0 = the pile), equal to its cycles.csv
    series = pd.read_csv(out / "report" / "tables" / "eta_series.csv")
    sims = series[series["kind"] == "simulation"]
    labels = list(dict.fromkeys(sims["series"]))  # in the demo's order: loose, dense
    assert len(labels) == 2
    for start, label in zip(("loose", "dense"), labels):
        cyc = pd.read_csv(out / "simulation" / start / "cycles.csv")
        assert list(cyc["cycle"]) == [0, 1, 2, 3]
        # the compared observable is eta_height (the experiment's); eta_bulk rides along as the second view
        got = sims[sims["series"] == label]
        np.testing.assert_allclose(got["eta"].to_numpy(), cyc["eta_height"].to_numpy(), rtol=1e-12)
        np.testing.assert_allclose(got["sim_eta_bulk"].to_numpy(), cyc["eta_bulk"].to_numpy(), rtol=1e-12)
    rep = json.loads((out / "report" / "report.json").read_text())
    assert {"eta_comparison", "eta_views", "one_cycle", "frame_interfaces", "voronoi_pdf",
            "sigma_eta"} <= set(rep["figures"])
    # closing the loop: eta_inf recovered from the pixels within 3e-3 of the rendered value
    # (the imaging chain's accuracy on tiny frames; rendered = the paper's experimental fits)
    for start in ("loose", "dense"):
        r = fits[(fits["kind"] == "experiment") & (fits["start"] == start)].iloc[0]
        assert abs(r["eta_inf"] - demo.SERIES[start]["eta_inf"]) < 3e-3
        assert np.sign(r["delta_eta"]) == np.sign(demo.SERIES[start]["delta_eta"])
    # run again: every stage reused, nothing rewritten
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "demo.json"}
    res2 = run_demo(out, reduced=True, quiet=True)
    assert all(s["reused"] for s in res2["stages"])
    assert {p: p.stat().st_mtime_ns for p in before} == before
    # a different setting into the same folder is refused
    with pytest.raises(InputError, match="other settings"):
        run_demo(out, quick=True, quiet=True)


def test_cli_demo_refuses_a_foreign_folder(tmp_path, capsys):
    from ftlab.cli import main

    (tmp_path / "mine.txt").write_text("not a demo")
    assert main(["demo", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not a demo folder" in err and "Traceback" not in err
    assert (tmp_path / "mine.txt").read_text() == "not a demo"  # untouched
    assert not (tmp_path / "demo.json").exists()


def test_tiny_pile_is_a_valid_packing(tmp_path):
    pytest.importorskip("ftlab.sim.io")
    from scipy.spatial.distance import pdist

    from ftlab.sim.io import load_snapshot

    n = demo.tiny_pile(tmp_path / "p.npz", seed=3)
    st, _ = load_snapshot(tmp_path / "p.npz")
    assert st.n == n > 50
    d = 1e-3
    # no two grains overlap (centres >= d apart, up to the 0.5 % jitter), none crosses the 5 mm tube or the floor
    assert pdist(st.pos).min() > 0.98 * d
    assert np.hypot(st.pos[:, 0], st.pos[:, 1]).max() + d / 2 < 2.5e-3
    assert st.pos[:, 2].min() - d / 2 > -0.02 * d
    # close to touching: each layer sits on the one below (pitch 1.03 d sqrt(2/3))
    z = np.sort(st.pos[:, 2]) / d
    layers = np.split(z, np.flatnonzero(np.diff(z) > 0.4) + 1)
    assert len(layers) == 6
    assert np.allclose(np.diff([m.mean() for m in layers]), 1.03 * np.sqrt(2 / 3), atol=0.01)
