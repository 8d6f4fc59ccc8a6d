"""Imaging: frames -> interface rows -> heights -> eta(n).

References: the synthetic renderer's truth is computed from the geometry it
draws (bead discs, meniscus curve), independently of the detector; eta
checks use hand-computed geometry (eta = M / (rho * A * H)).
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pytest

from ftlab.errors import InputError
from ftlab.imaging import cycles_from_heights, process_frames, synth
from ftlab.imaging._synth_kernels import bead_top_profile
from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube

SIZE = (640, 512)  # small frames keep the default run fast; full size is in the slow tests
SHIFTS = [(0.37 * k, 0.23 * k) for k in range(6)]  # (grain, water) upward shifts, px


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def _measure_series(seed=3, **kw):
    cfg = synth.SceneConfig(image_size=SIZE, **kw)
    scene = synth.make_scene(cfg, seed=seed, max_rise_px=5)
    rng = np.random.default_rng(seed + 10)
    meas, truth = [], []
    geo = None
    for g, w in SHIFTS:
        img, tr = synth.render_frame(scene, g, w, rng=rng)
        grey, why = decode(img)
        assert why == ""
        geo = geo or detect_tube(grey)
        meas.append(measure_interfaces(grey, geo))
        truth.append(tr)
    return pd.DataFrame(meas), pd.DataFrame(truth), geo


# ---------------------------------------------------------------- the renderer's truth
def test_bead_top_profile_is_the_circle():
    # one disc of radius 5 centred at (10, 20): top at column x is 20 - sqrt(25 - (x-10)^2)
    prof = bead_top_profile(np.array([10.0]), np.array([20.0]), np.array([5.0]), 21)
    x = np.arange(5, 16)
    np.testing.assert_allclose(prof[5:16], 20 - np.sqrt(25 - (x - 10.0) ** 2), atol=1e-12)
    assert np.isinf(prof[:5]).all() and np.isinf(prof[16:]).all()


def test_truth_moves_exactly_with_the_shifts():
    # a rigid upward shift of the bed / water by s px lowers the truth rows by exactly s (no tilt)
    cfg = synth.SceneConfig(image_size=SIZE, noise=0.0)
    scene = synth.make_scene(cfg, seed=1, max_rise_px=5)
    _, a = synth.render_frame(scene, 0.0, 0.0)
    _, b = synth.render_frame(scene, 1.3, 0.7)
    assert b["grain_row_px"] == pytest.approx(a["grain_row_px"] - 1.3, abs=1e-9)
    assert b["water_row_px"] == pytest.approx(a["water_row_px"] - 0.7, abs=1e-9)
    # the contact line sits meniscus_rise_mm above the apex
    assert a["water_row_px"] - a["contact_left_px"] == pytest.approx(1.5 / scene.mpp, abs=1e-9)


# ---------------------------------------------------------------- accuracy against truth
@pytest.mark.parametrize("kw", [
    dict(noise=0.005, blur_px=0.6),
    dict(noise=0.01, blur_px=0.8),
    dict(noise=0.02, blur_px=1.5),
    dict(noise=0.01, blur_px=1.0, tilt_deg=0.8),
    dict(noise=0.01, blur_px=1.0, tilt_deg=-0.5, gradient=(0.3, -0.2), vignetting=0.3),
    dict(noise=0.01, blur_px=1.0, jpeg_quality=90, hot_pixels=2e-4),
])
def test_rows_match_truth(kw):
    m, t, _ = _measure_series(**kw)
    assert m.grain_ok.all() and m.water_ok.all(), (m.grain_flag.tolist(), m.water_flag.tolist())
    eg = m.grain_row_px - t.grain_row_px
    ew = m.water_row_px - t.water_row_px
    # issue 3: absolute row error <= 0.3 px, frame-to-frame displacement error <= 0.05 px RMS
    assert eg.abs().max() <= 0.3 and ew.abs().max() <= 0.3
    assert math.sqrt((eg.diff().dropna() ** 2).mean()) <= 0.05
    assert math.sqrt((ew.diff().dropna() ** 2).mean()) <= 0.05
    # contact lines: the rows where the drawn surface meets the walls, within 0.5 px
    assert (m.water_contact_left_px - t.contact_left_px).abs().max() < 0.5
    assert (m.water_contact_right_px - t.contact_right_px).abs().max() < 0.5


def test_tube_geometry_matches_truth():
    cfg = synth.SceneConfig(image_size=SIZE, tilt_deg=0.6)
    scene = synth.make_scene(cfg, seed=2)
    img, tr = synth.render_frame(scene)
    geo = detect_tube(decode(img)[0])
    assert geo.tilt_deg == pytest.approx(-0.6, abs=0.05)  # image rotation +0.6 -> edges lean left
    y = tr["grain_row_px"]
    # outer edges are drawn at r_out from the axis: within 0.1 px
    assert float(geo.col("outer_left", y)) == pytest.approx(tr["outer_left_px"], abs=0.1)
    assert float(geo.col("outer_right", y)) == pytest.approx(tr["outer_right_px"], abs=0.1)
    # inner edges border a thin dark band of the wall, which pulls the gradient peak: 0.5 px
    assert float(geo.col("inner_left", y)) == pytest.approx(tr["inner_left_px"], abs=0.5)
    assert float(geo.col("inner_right", y)) == pytest.approx(tr["inner_right_px"], abs=0.5)
    # calibration from the outer diameter: 22 mm over the outer width
    assert 22.0 / geo.outer_width_px == pytest.approx(scene.mpp, rel=2e-4)


@pytest.mark.parametrize("bits,colour", [(16, False), (8, True), (16, True)])
def test_bit_depths_and_colour(bits, colour):
    m, t, _ = _measure_series(bit_depth=bits, colour=colour)
    assert m.grain_ok.all() and m.water_ok.all()
    assert (m.grain_row_px - t.grain_row_px).abs().max() <= 0.3
    assert (m.water_row_px - t.water_row_px).abs().max() <= 0.3


def test_options_trade_but_stay_accurate():
    cfg = synth.SceneConfig(image_size=SIZE, noise=0.01)
    scene = synth.make_scene(cfg, seed=4)
    img, tr = synth.render_frame(scene, rng=np.random.default_rng(0))
    grey = decode(img)[0]
    geo = detect_tube(grey)
    for opts in (DetectOptions(col_step=4), DetectOptions(subpixel="parabola"), DetectOptions(subpixel="centroid"),
                 DetectOptions(smooth_px=0.0), DetectOptions(roi_rows=(40, 500))):
        m = measure_interfaces(grey, geo, opts)
        assert abs(m["grain_row_px"] - tr["grain_row_px"]) <= 0.35, opts
        assert abs(m["water_row_px"] - tr["water_row_px"]) <= 0.35, opts


# ---------------------------------------------------------------- degraded frames: flagged, not wrong
@pytest.mark.parametrize("kw,what", [
    (dict(ice_cloudiness=0.8), "cloudy"),
    (dict(ice_cracks=4), "cracks"),
    (dict(blur_px=7.0), "defocus"),
    (dict(noise=0.25), "noise"),
])
def test_degraded_frames_are_flagged_or_right(kw, what):
    cfg = synth.SceneConfig(image_size=SIZE, **kw)
    scene = synth.make_scene(cfg, seed=5)
    img, tr = synth.render_frame(scene, frozen=True, rng=np.random.default_rng(1))
    grey = decode(img)[0]
    geo = detect_tube(grey)
    m = measure_interfaces(grey, geo)
    # never a confident wrong number: either flagged, or within the 0.3 px budget
    assert (not m["grain_ok"]) or abs(m["grain_row_px"] - tr["grain_row_px"]) <= 0.3, (what, m)
    assert (not m["water_ok"]) or abs(m["water_row_px"] - tr["water_row_px"]) <= 0.3, (what, m)
    if what in ("cloudy", "cracks"):
        assert not m["grain_ok"] and m["grain_flag"], m


def test_missing_interfaces_are_flagged():
    cfg = synth.SceneConfig(image_size=SIZE)
    scene = synth.make_scene(cfg, seed=6)
    img, tr = synth.render_frame(scene, rng=np.random.default_rng(2))
    grey = decode(img)[0]
    geo = detect_tube(grey)
    # crop away the meniscus: the bed is still measured (rows shift by the crop)
    top = int(tr["water_row_px"]) + 40
    m = measure_interfaces(np.ascontiguousarray(grey[top:]), _shift_geo(geo, top))
    assert not m["water_ok"] and "no_meniscus" in m["water_flag"]
    assert m["grain_ok"] and abs(m["grain_row_px"] + top - tr["grain_row_px"]) <= 0.3
    # crop away the bed: grain flagged, meniscus still measured
    bot = int(tr["grain_row_px"]) - 30
    m = measure_interfaces(np.ascontiguousarray(grey[:bot]), geo)
    assert not m["grain_ok"] and m["grain_flag"]
    assert m["water_ok"] and abs(m["water_row_px"] - tr["water_row_px"]) <= 0.3


def _shift_geo(geo, top):
    from dataclasses import replace

    return replace(geo, yc=geo.yc - top)


def test_no_tube_in_view():
    rng = np.random.default_rng(0)
    img = (128 + 10 * rng.standard_normal((256, 320))).clip(0, 255).astype(np.uint8)
    with pytest.raises(InputError, match="no tube in view"):
        process_frames([img, img], mm_per_px=0.1)


# ---------------------------------------------------------------- series, files, bad input
@pytest.fixture(scope="module")
def series(tmp_path_factory):
    out = tmp_path_factory.mktemp("series")
    eta = [0.573, 0.580, 0.585, 0.588]
    r = synth.render_series(out, eta, frames_per_cycle=8, image_size=(320, 256), seed=2)
    return out, eta, r


def test_series_to_eta_end_to_end(series):
    out, eta, r = series
    df = process_frames(out, times=r["times_csv"], temperature=r["temperature_csv"], tube_outer_mm=22.0)
    truth = r["truth"]
    assert list(df["file"]) == list(truth["file"])
    assert df.grain_ok.all() and df.water_ok.all()
    assert (df.grain_row_px - truth.grain_row_px).abs().max() <= 0.3
    # heights: relative to frame 0, up positive; truth heights in mm from the history
    dh_true = truth.h_grain_mm - truth.h_grain_mm.iloc[0]
    assert (df.h_grain_mm - dh_true).abs().max() < 0.3 * 0.1 + 1e-3
    assert np.isfinite(df.T_pile_C).all() and set(df.cycle) == {0, 1, 2, 3}
    e = cycles_from_heights(df, eta0=eta[0], h0_mm=60.0)
    # the renderer's end-of-thaw heights are 60 * eta0 / eta_n, so eta comes back
    np.testing.assert_allclose(e.eta, eta, atol=2e-4)
    assert (e.eta_err > 0).all() and (e.eta_err < 1e-3).all()
    assert (e.water_flag == "").all()
    # without the temperature log the cycles come from the water height
    df2 = df.drop(columns=["T_pile_C", "T_air_C", "cycle", "phase"])
    e2 = cycles_from_heights(df2, eta0=eta[0], h0_mm=60.0)
    np.testing.assert_allclose(e2.eta, eta, atol=2e-4)


def test_bad_frames_are_flagged_rows(series, tmp_path):
    out, _, r = series
    files = sorted(out.glob("frame_*.png"))[:5]
    dst = []
    for i, f in enumerate(files):
        d = tmp_path / f.name
        d.write_bytes(f.read_bytes())
        dst.append(d)
    data = dst[2].read_bytes()
    dst[2].write_bytes(data[: len(data) // 3])  # truncated PNG
    cv2.imwrite(str(tmp_path / "frame_00003.tif"), np.zeros((256, 320), np.float32))  # wrong pixel type
    dst[3].unlink()
    df = process_frames(tmp_path, mm_per_px=0.1, fps=1.0)
    assert len(df) == 5
    assert list(df.frame_ok) == [True, True, False, False, True]
    assert "truncated" in df.frame_flag[2] and "pixel type" in df.frame_flag[3]
    assert df.grain_ok[[0, 1, 4]].all() and not df.grain_ok[[2, 3]].any()
    assert np.isfinite(df.grain_row_px[[0, 1, 4]]).all()


def test_input_errors(tmp_path, series):
    out, _, r = series
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no PNG/TIFF"):
        process_frames(tmp_path / "empty", mm_per_px=0.1)
    bad = tmp_path / "t.csv"
    bad.write_text("file,seconds\nframe_00000.png,0\n")
    with pytest.raises(InputError, match="column 'time_s' is missing"):
        process_frames(out, times=bad, mm_per_px=0.1)
    bad.write_text("time_s,T_air_C\n0,1\n")
    with pytest.raises(InputError, match="column 'T_pile_C' is missing"):
        process_frames(out, fps=1, temperature=bad, mm_per_px=0.1)
    with pytest.raises(InputError, match="calibration missing"):
        process_frames(out, fps=1)
    f = tmp_path / "junk"
    f.mkdir()
    (f / "a.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="no frame of the series could be read"):
        process_frames(f, mm_per_px=0.1, fps=1)


def test_cli_one_line_exit_2(tmp_path, capsys, series):
    from ftlab.cli import main

    out, _, r = series
    (tmp_path / "e").mkdir()
    assert main(["images", "process", str(tmp_path / "e"), "--out", str(tmp_path / "h.csv"), "--mm-per-px", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ftlab: error:")
    h = tmp_path / "h.csv"
    assert main(["images", "process", str(out), "--out", str(h), "--tube-outer-mm", "22", "--times",
                 str(r["times_csv"]), "--temperature", str(r["temperature_csv"]), "--quiet"]) == 0
    assert main(["images", "cycles", str(h), "--out", str(tmp_path / "eta.csv"), "--eta0", "0.573",
                 "--h0-mm", "60"]) == 0
    e = pd.read_csv(tmp_path / "eta.csv")
    assert list(e.columns[:5]) == ["cycle", "time_s", "h_grain_mm", "eta", "eta_err"]
    # an existing output is not overwritten silently
    assert main(["images", "cycles", str(h), "--out", str(tmp_path / "eta.csv"), "--eta0", "0.573",
                 "--h0-mm", "60"]) == 2
    capsys.readouterr()
    h.write_text("frame,file\n0,a.png\n")
    assert main(["images", "cycles", str(h), "--out", str(tmp_path / "eta2.csv"), "--eta0", "0.573"]) == 2
    assert "column 'time_s' is missing" in capsys.readouterr().err


# ---------------------------------------------------------------- eta from rows, by hand
def _table(h_rel, hw=None, T=24.0):
    """Heights table with 3 warm plateau frames per cycle at the given relative heights."""
    rows = []
    for c, h in enumerate(h_rel):
        for k in range(3):
            rows.append(dict(frame=len(rows), time_s=100.0 * len(rows), h_grain_mm=h, grain_ok=True,
                             h_water_mm=0.0 if hw is None else hw[c], water_ok=True, cycle=c, phase="warm",
                             T_pile_C=T))
    return pd.DataFrame(rows)


def test_eta_by_hand_from_mass():
    # M = 20 g of glass (2.5e-3 g/mm^3) in an 18.4 mm tube, bed 60 mm then 59 mm:
    # eta = M / (rho * pi * 9.2^2 * H)
    e = cycles_from_heights(_table([0.0, -1.0]), grain_mass_g=20.0, h0_mm=60.0)
    A = math.pi * 9.2 ** 2
    assert e.eta[0] == pytest.approx(20.0 / (2.5e-3 * A * 60.0), rel=1e-12)
    assert e.eta[1] == pytest.approx(20.0 / (2.5e-3 * A * 59.0), rel=1e-12)
    assert e.h_grain_mm[1] == pytest.approx(59.0)


def test_eta_by_hand_from_eta0():
    # eta_n = eta0 * H0 / H_n; H0 from the mass when both eta0 and M are given
    e = cycles_from_heights(_table([0.0, 0.6]), eta0=0.60, h0_mm=50.0)
    assert e.eta[1] == pytest.approx(0.60 * 50.0 / 50.6, rel=1e-12)
    A = math.pi * 9.2 ** 2
    M = 0.6 * 2.5e-3 * A * 50.0
    e2 = cycles_from_heights(_table([0.0, 0.6]), eta0=0.60, grain_mass_g=M)
    assert e2.h_grain_mm[0] == pytest.approx(50.0, rel=1e-12)
    with pytest.raises(InputError, match="--h0-mm"):
        cycles_from_heights(_table([0.0, 0.6]), eta0=0.60)


def test_thermal_expansion_size():
    # plateau at 24 C, reference 20 C: factor (1 + 25.5e-6 * 4) / (1 + 2/3 * 9.9e-6 * 4) = 1 + 7.56e-5
    a = cycles_from_heights(_table([0.0, -0.5]), eta0=0.58, h0_mm=60.0)
    b = cycles_from_heights(_table([0.0, -0.5]), eta0=0.58, h0_mm=60.0, thermal_expansion=True)
    f = (1 + 25.5e-6 * 4) / (1 + 2 / 3 * 9.9e-6 * 4)
    np.testing.assert_allclose(b.eta / a.eta, f, rtol=1e-12)


def test_water_volume_check_flags_a_leak():
    # the water plateau drops by 0.2 mm at cycle 2: A * 0.2 mm^3 = 53.2 uL lost
    e = cycles_from_heights(_table([0.0, -0.1, -0.2], hw=[0.0, 0.0, -0.2]), eta0=0.58, h0_mm=60.0)
    assert list(e.water_flag) == ["", "", "water_loss"]
    assert e.water_dV_uL[2] == pytest.approx(-math.pi * 9.2 ** 2 * 0.2, rel=1e-12)


def test_eta_error_from_plateau_scatter():
    # plateau heights -1.0, -1.1, -0.9 mm: standard error 0.1/sqrt(3); eta_err = eta * sqrt(s^2 + (c*dH)^2) / H
    t = _table([0.0, -1.0])
    t.loc[3:5, "h_grain_mm"] = [-1.0, -1.1, -0.9]
    e = cycles_from_heights(t, eta0=0.58, h0_mm=60.0, calib_rel_err=0.0)
    s = 0.1 / math.sqrt(3)
    assert e.eta_err[1] == pytest.approx(e.eta[1] * s / 59.0, rel=1e-9)


# ---------------------------------------------------------------- shipped sample, video, times, determinism
def test_sample_frames_match_their_truth(repo_dir):
    # sample_data/frames_loose: 1280x1024 frames rendered with a recorded seed (see sample_data/README.md)
    d = repo_dir / "sample_data" / "frames_loose"
    if not d.is_dir():
        pytest.skip("sample_data/frames_loose not in this checkout")
    truth = pd.read_csv(d / "truth.csv")
    import json

    cal = json.loads((d / "calibration.json").read_text())
    df = process_frames(d, times=d / "times.csv", temperature=d / "temperature.csv", tube_outer_mm=22.0)
    assert df.attrs["mm_per_px"] == pytest.approx(cal["mm_per_px"], rel=5e-4)
    assert df.grain_ok.all() and df.water_ok.all()
    assert (df.grain_row_px - truth.grain_row_px).abs().max() <= 0.3
    assert (df.water_row_px - truth.water_row_px).abs().max() <= 0.3
    e = cycles_from_heights(df, grain_mass_g=cal["grain_mass_g"], h0_mm=cal["h0_mm"])
    np.testing.assert_allclose(e.eta, cal["eta_per_cycle"], atol=2e-4)


def test_video_input(tmp_path):
    cfg = synth.SceneConfig(image_size=(320, 256), noise=0.005)
    scene = synth.make_scene(cfg, seed=8, max_rise_px=5)
    vid = tmp_path / "v.avi"
    wr = cv2.VideoWriter(str(vid), cv2.VideoWriter_fourcc(*"MJPG"), 2.0, (320, 256), isColor=False)
    if not wr.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    truth = []
    rng = np.random.default_rng(0)
    for k in range(4):
        img, tr = synth.render_frame(scene, 0.5 * k, 0.3 * k, rng=rng)
        wr.write(img)
        truth.append(tr)
    wr.release()
    df = process_frames(vid, mm_per_px=scene.mpp)
    assert len(df) == 4 and list(df.file) == [f"v.avi#{k}" for k in range(4)]
    np.testing.assert_allclose(df.time_s, [0.0, 0.5, 1.0, 1.5])  # from the container's 2 fps
    # MJPG is lossy: rows within 0.5 px of the drawn geometry
    assert (df.grain_row_px - [t["grain_row_px"] for t in truth]).abs().max() < 0.5
    assert (df.water_row_px - [t["water_row_px"] for t in truth]).abs().max() < 0.5


def test_times_from_fps_and_file_times(tmp_path, series):
    out, _, r = series
    files = sorted(out.glob("frame_*.png"))[:3]
    for i, f in enumerate(files):
        d = tmp_path / f.name
        d.write_bytes(f.read_bytes())
        import os

        os.utime(d, (1000.0 + 7.5 * i, 1000.0 + 7.5 * i))
    df = process_frames(tmp_path, mm_per_px=0.1, fps=4.0, segment=False)
    np.testing.assert_allclose(df.time_s, [0.0, 0.25, 0.5])
    with pytest.warns(UserWarning, match="modification times"):
        df = process_frames(tmp_path, mm_per_px=0.1, segment=False)
    np.testing.assert_allclose(df.time_s, [0.0, 7.5, 15.0])


def test_synth_is_deterministic(tmp_path):
    a = synth.render_series(tmp_path / "a", [0.58, 0.585], frames_per_cycle=6, image_size=(160, 128), seed=9)
    b = synth.render_series(tmp_path / "b", [0.58, 0.585], frames_per_cycle=6, image_size=(160, 128), seed=9)
    assert [p.read_bytes() for p in a["frames"]] == [p.read_bytes() for p in b["frames"]]
    pd.testing.assert_frame_equal(a["truth"].drop(columns="file"), b["truth"].drop(columns="file"))
    # a different series is not written over an existing one
    with pytest.raises(InputError, match="different synthetic series"):
        synth.render_series(tmp_path / "a", [0.58, 0.59], frames_per_cycle=6, image_size=(160, 128), seed=9)


def test_segmentation_follows_the_protocol(series):
    out, _, r = series
    truth = r["truth"]
    df = process_frames(out, times=r["times_csv"], temperature=r["temperature_csv"], tube_outer_mm=22.0)
    # every end-of-thaw plateau frame of the history (phase 'warm') is labelled warm, in its cycle
    w = truth.phase == "warm"
    assert (df.phase[w] == "warm").all() and (df.cycle[w] == truth.cycle[w]).all()
    # frozen frames (cold ramp) are never taken as plateau
    assert not (df.phase[truth.phase == "cold"] == "warm").any()


# ---------------------------------------------------------------- other looks of the same scene
@pytest.mark.parametrize("kw", [
    dict(wall_style="plain"), dict(wall_style="soft"),
    dict(bead_rim_power=1.5), dict(bead_t_rim=0.35, bead_t_centre=0.8),
    dict(bead_t_centre=1.0, bead_t_rim=0.1, bead_rim_power=6),
    dict(band_style="line", band_mm=0.3), dict(panel_level=0.3, noise=0.02),
    dict(bead_mm=0.9), dict(meniscus_rise_mm=0.4), dict(axis_offset_px=30),
])
def test_other_renderer_styles(kw):
    # the detector must not depend on one look of the scene: walls, bead rims, band shape, light,
    # bead size. Displacements keep the 0.05 px RMS budget; the absolute bed row depends on how
    # thin a bead's dark rim is (docs/imaging.md, styles table), so 0.5 px here.
    m, t, geo = _measure_series(**kw)
    assert m.grain_ok.all() and m.water_ok.all(), (m.grain_flag.tolist(), m.water_flag.tolist())
    eg = m.grain_row_px - t.grain_row_px
    ew = m.water_row_px - t.water_row_px
    assert eg.abs().max() <= 0.5 and ew.abs().max() <= 0.3
    assert math.sqrt((eg.diff().dropna() ** 2).mean()) <= 0.05
    assert math.sqrt((ew.diff().dropna() ** 2).mean()) <= 0.05
    assert float(geo.axis(t.grain_row_px[0])) == pytest.approx(t.axis_col_px[0], abs=0.3)


def test_nonpositive_bed_height_is_refused():
    # h0 = 3 mm and a measured drop of 3 mm gives H = 0 (eta = inf), 2 mm gives H < 0 (eta < 0):
    # both must be a one-line InputError, never inf/negative eta in eta.csv
    for h0 in (3.0, 2.0):
        with pytest.raises(InputError, match="bed height .* is not positive"):
            cycles_from_heights(_table([0.0, -3.0]), eta0=0.60, h0_mm=h0)


@pytest.mark.parametrize("kw,flag", [
    (dict(tube_inner_mm=0.0), "--tube-inner-mm"),   # area 0: eta = M / (rho * 0 * H) = inf
    (dict(tube_inner_mm=-18.4), "--tube-inner-mm"),  # squared away silently before
    (dict(n_last=0), "--n-last"),                    # [-0:] silently averaged every plateau frame
    (dict(n_last=-1), "--n-last"),                   # [-(-1):] silently dropped the first frame
    (dict(calib_rel_err=-0.005), "--calib-rel-err"),
])
def test_cycles_settings_refused_by_name(kw, flag):
    with pytest.raises(InputError, match=flag):
        cycles_from_heights(_table([0.0, -1.0]), grain_mass_g=20.0, h0_mm=60.0, **kw)


def test_bad_roi_and_reference_heights_refused():
    # --roi-rows 200 10 (reversed) crashed inside OpenCV's boxFilter on an empty slice
    for roi in ((200, 10), (-5, 100), (50, 50)):
        with pytest.raises(InputError, match="roi_rows"):
            DetectOptions(roi_rows=roi)
    # a ROI wholly below the frame: one InputError line instead of an OpenCV assertion
    cfg = synth.SceneConfig(image_size=SIZE)
    img, _ = synth.render_frame(synth.make_scene(cfg, seed=4), rng=np.random.default_rng(0))
    grey = decode(img)[0]
    with pytest.raises(InputError, match="outside the frame"):
        measure_interfaces(grey, detect_tube(grey), DetectOptions(roi_rows=(grey.shape[0] + 10, grey.shape[0] + 90)))
    # --h-grain0-mm nan wrote an empty h_grain_mm column with grain_ok = True
    for kw in (dict(h_grain0_mm=float("nan")), dict(h_water0_mm=float("inf"))):
        with pytest.raises(InputError, match="finite height"):
            process_frames([grey], mm_per_px=0.05, fps=1.0, **kw)


def test_frames_outside_the_temperature_log_are_not_a_plateau():
    # warm 0 mm, cold spell (heave +0.25), thaw plateau at -1.0 mm, then 3 frames after the log ended
    # (T NaN) still heaved at -0.75 mm. They were labelled 'warm' and averaged as cycle 1's plateau
    # (eta0 * 60 / 59.25); the plateau is the 3 logged warm frames: eta = 0.6 * 60 / 59 (by hand).
    T = [24.0] * 3 + [-4.0] * 3 + [24.0] * 3 + [float("nan")] * 3
    h = [0.0] * 3 + [0.25] * 3 + [-1.0] * 3 + [-0.75] * 3
    df = pd.DataFrame(dict(frame=range(12), time_s=np.arange(12) * 100.0, h_grain_mm=h, grain_ok=True, T_pile_C=T))
    e = cycles_from_heights(df, eta0=0.6, h0_mm=60.0)
    assert list(e.cycle) == [0, 1]
    assert e.eta[1] == pytest.approx(0.6 * 60.0 / 59.0, rel=1e-12)


def test_single_frame_plateau_without_a_scale_in_the_metadata():
    # a heights.json without 'mm_per_px' gives attrs mm_per_px = None (ftlab/imaging/cli.py _read_heights);
    # a one-frame plateau then crashed with TypeError float * None. Without a scale the frame's own
    # error cannot be converted: s_n = 0, so eta_err is the calibration term c*|dH|*eta/H only.
    df = pd.DataFrame(dict(frame=[0, 1], time_s=[0.0, 100.0], h_grain_mm=[0.0, -1.0], grain_ok=True,
                           grain_err_px=[0.01, 0.01], cycle=[0, 1], phase="warm"))
    df.attrs["mm_per_px"] = None
    e = cycles_from_heights(df, eta0=0.6, h0_mm=60.0, calib_rel_err=0.005)
    assert e.eta[1] == pytest.approx(0.6 * 60 / 59, rel=1e-12)
    assert e.eta_err[1] == pytest.approx(e.eta[1] * 0.005 * 1.0 / 59.0, rel=1e-12)
    assert e.eta_err[0] == 0.0
