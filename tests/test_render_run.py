"""The virtual camera (``ftlab images render-run``): a pile's frames against
the pile's own geometry, and through the lab's imaging chain."""
from __future__ import annotations

import json

import numpy as np
import pytest

R_TUBE = 4e-3  # m: an 8 mm tube, as the quick scenes
D = 1e-3  # m: grain diameter
SQUEEZE = 0.97  # cycle 1: the same grains with every height times 0.97 (a constructed, known change)


def dem_pile(repo_dir):
    """400 grains poured into the 8 mm tube and settled by the DEM (tests/data/README.md): a real bed top,
    rough at the grain scale, with its wall layer and the gaps one sees through."""
    return np.loadtxt(repo_dir / "tests" / "data" / "camera" / "pile_8mm_pos.csv", delimiter=",", skiprows=1)


@pytest.fixture(scope="module")
def camera_run(tmp_path_factory, repo_dir):
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    run = tmp_path_factory.mktemp("camera") / "run"
    (run / "snapshots").mkdir(parents=True)
    (run / "scene.toml").write_text(f'name = "camera_test"\n[container]\nkind = "cylinder"\ndiameter = {2 * R_TUBE}\n')
    st = State.spheres(dem_pile(repo_dir), D / 2, 2500.0)
    save_snapshot(run / "snapshots" / "cycle_000.npz", st)
    sq = st.copy()
    sq.pos[:, 2] *= SQUEEZE
    save_snapshot(run / "snapshots" / "cycle_001.npz", sq)
    return run, {0: st, 1: sq}


@pytest.fixture(scope="module")
def frames(camera_run, tmp_path_factory):
    from ftlab.imaging.render_run import render_run

    run, _ = camera_run
    out = tmp_path_factory.mktemp("frames") / "frames"
    return out, render_run(run, out, seed=1)


def test_drawn_bed_top_is_the_packing_s_side_view(camera_run, frames):
    # Two independent computations of the same silhouette: the renderer's
    # numba profile of the drawn discs at integer pixel columns (its truth),
    # and measure.side_profile from the 3-D positions (NumPy, d/32 columns).
    # They differ by the column sampling only: the mean of a scalloped
    # profile sampled at 16 px per bead against 32 per bead, < 0.05 px.
    from ftlab.sim.measure import top_height

    _, states = camera_run
    out, res = frames
    cam = res["camera"]
    t = res["truth"]
    z_row0 = None
    for c, st in states.items():
        H_mm = 1e3 * top_height(st, R_TUBE, views=1)
        rows = t.loc[(t["cycle"] == c) & (t["phase"] == "warm"), "grain_row_px"].to_numpy()
        # row = (z_view - z) / mm_per_px: the difference of the two cycles' rows is their height change
        if z_row0 is None:
            z_row0 = rows[0] + H_mm / cam["mm_per_px"]
        assert rows == pytest.approx(z_row0 - H_mm / cam["mm_per_px"], abs=0.05)
    assert json.loads((out / "camera.json").read_text())["h0_mm"] == pytest.approx(
        1e3 * top_height(states[0], R_TUBE, views=1), rel=1e-12)


def test_pixel_eta_is_the_packing_s_eta_height(camera_run, frames):
    # The full chain, frames -> heights -> eta (camera.json's two commands),
    # on a DEM-settled pile (rough top, wall layer, see-through gaps), against
    # eta_height of each packing in the camera's view. Every frame must be
    # accepted (the frames are clear: a flag would be a false reject). Stated
    # error: 0.3 px absolute per bed row (docs/imaging.md), so
    # |delta eta| <= eta * (2 * 0.3 px * mm_per_px) / H for cycle 1 (its height
    # is h0 plus a difference of two rows); cycle 0 is the ruler's h0.
    from ftlab.imaging.render_run import measure_run_frames
    from ftlab.sim.measure import eta_height, top_height

    _, states = camera_run
    out, res = frames
    heights, eta = measure_run_frames(out)
    assert heights["grain_ok"].all(), heights["grain_flag"].unique()
    assert heights["water_ok"].all(), heights["water_flag"].unique()
    mpp = res["camera"]["mm_per_px"]
    for c, st in states.items():
        true = eta_height(st, R_TUBE, views=1)
        H = 1e3 * top_height(st, R_TUBE, views=1)
        got = float(eta.loc[eta["cycle"] == c, "eta"].iloc[0])
        assert got == pytest.approx(true, abs=true * 2 * 0.3 * mpp / H)


def test_cli_renders_and_refuses_a_run_without_snapshots(camera_run, tmp_path, capsys):
    from ftlab.cli import main

    run, _ = camera_run
    rc = main(["images", "render-run", str(run), "--out", str(tmp_path / "f"), "--quiet"])
    assert rc == 0
    assert "ftlab images process" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
    rc = main(["images", "render-run", str(tmp_path / "empty"), "--out", str(tmp_path / "g")])
    assert rc == 2
    assert "snapshots/cycle_NNN.npz" in capsys.readouterr().err
