"""ftlab demo: stage markers (reuse, redo, refuse), the guard against another
run's folder, a missing stage named, and the whole chain on a reduced setting."""
from __future__ import annotations

import importlib
import json
import sys
from dataclasses import replace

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


def test_missing_stage_is_named(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ftlab.imaging.synth", None)
    with pytest.raises(FtlabError, match=r"ftlab\.imaging\.synth"):
        run_demo(tmp_path / "d", reduced=True, quiet=True)


def _missing_modules():
    need = {"ftlab.imaging.synth": "render_series", "ftlab.imaging.process": "process_frames",
            "ftlab.imaging.cycles": "cycles_from_heights", "ftlab.sim.freeze_thaw": "run_protocol",
            "ftlab.fit": "fit_law", "ftlab.structure": "bulk_summary", "ftlab.imaging.plots": "plot_overlay"}
    out = []
    for mod, attr in need.items():
        try:
            if not hasattr(importlib.import_module(mod), attr):
                out.append(f"{mod}.{attr}")
        except ImportError:
            out.append(mod)
    return out


D_GRAIN = 1e-3  # m
TUBE = 5e-3  # m


def tiny_pile(path, seed):
    """A small static-looking pile, built geometrically (no pour, which costs
    ~1e5 DEM steps): triangular layers of touching 1 mm grains in a 5 mm tube,
    each layer in the hollows of the one below (ABAB, layer pitch d sqrt(2/3)),
    with a 1 % jitter so that the Delaunay tessellation is not degenerate."""
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    rng = np.random.default_rng(seed)
    a = 1.03 * D_GRAIN
    rmax = TUBE / 2 - 0.52 * D_GRAIN
    pts = []
    for layer in range(6):
        off = (0.0, 0.0) if layer % 2 == 0 else (a / 2, a / (2 * np.sqrt(3)))
        z = 0.51 * D_GRAIN + layer * a * np.sqrt(2 / 3)
        for i in range(-4, 5):
            for j in range(-4, 5):
                x = off[0] + a * (i + 0.5 * j)
                y = off[1] + a * np.sqrt(3) / 2 * j
                if np.hypot(x, y) < rmax:
                    pts.append((x, y, z))
    pos = np.array(pts) + rng.normal(0, 0.005 * D_GRAIN, (len(pts), 3))
    save_snapshot(path, State.spheres(pos, D_GRAIN / 2, 2500.0, seed=seed))
    return path, len(pos)


def tiny_scene(folder, name, seed):
    """A scene with one short freeze-thaw cycle on the tiny pile."""
    pile, n = tiny_pile(folder / f"{name}_pile.npz", seed)
    scene = folder / f"{name}.toml"
    scene.write_text(f"""name = "{name}"
seed = {seed}
[container]
kind = "cylinder"
diameter = {TUBE}
[grains]
count = {n}
diameter = {D_GRAIN}
[freeze_thaw]
pile = "{pile}"
cycles = 1
freeze_steps = 1000
hold_steps = 100
thaw_steps = 800
settle_chunk = 1000
settle_ke = 1e-3
settle_max_steps = 2000
bulk_margin = 0.5
""")
    return scene


def test_demo_chain_reduced(tmp_path):
    missing = _missing_modules()
    if missing:
        pytest.skip(f"stages not in this build yet: {', '.join(missing)}")
    out = tmp_path / "demo"
    scenes = {"loose": str(tiny_scene(tmp_path, "tiny_loose", 1)), "dense": str(tiny_scene(tmp_path, "tiny_dense", 2))}
    cfg = replace(config_for(reduced=True), scenes=scenes, scene_overrides={})
    res = run_demo(out, config=cfg, quiet=True)
    assert res["html"].is_file()
    assert all(not s["reused"] for s in res["stages"])
    fits = pd.read_csv(out / "report" / "tables" / "fits.csv")
    assert set(fits["kind"]) == {"experiment", "simulation"}
    # closing the loop: eta_inf recovered from the pixels within 3e-3 of the rendered value
    # (the imaging chain's accuracy on tiny frames; rendered = the paper's experimental fits)
    for start in ("loose", "dense"):
        r = fits[(fits["kind"] == "experiment") & (fits["start"] == start)].iloc[0]
        assert abs(r["eta_inf"] - demo.SERIES[start]["eta_inf"]) < 3e-3
        assert np.sign(r["delta_eta"]) == np.sign(demo.SERIES[start]["delta_eta"])
    # run again: every stage reused, nothing rewritten
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "demo.json"}
    res2 = run_demo(out, config=cfg, quiet=True)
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
