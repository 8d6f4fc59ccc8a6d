"""Imaging on hard frames: JPEG, noise, roll, drift, hot pixels, bubbles,
condensation; calibrated per-frame errors; tube tracking; TIFF stacks;
odd-sized frames; the imaging CLI's input checks.

References: the renderer's truth (geometry it draws, independent of the
detector), camera shifts and roll the test itself applies, arrays the test
writes into a TIFF stack, and hand-computed plateau statistics.
"""
from __future__ import annotations

import math

import numpy as np
import cv2
import pandas as pd
import pytest

from ftlab.imaging import cycles_from_heights, process_frames, synth
from ftlab.imaging.interfaces import measure_interfaces
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube, track_tube

SIZE = (640, 512)
MPP = 0.05  # beads 10 px across, as in the demo frames


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def _hard_series(n, seed, drift=0.3, **kw):
    """Frames with random bed/water shifts and a drifting camera; (frames, truths)."""
    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, **kw)
    scene = synth.make_scene(cfg, seed=seed, max_rise_px=8)
    rng = np.random.default_rng(seed + 1)
    walk = np.random.default_rng(seed + 2)
    shift = np.zeros(2)
    frames, truths = [], []
    for _ in range(n):
        img, tr = synth.render_frame(scene, walk.uniform(0, 5), walk.uniform(0, 3), rng=rng,
                                     camera_shift_px=tuple(shift), after_thaw=True)
        frames.append(img)
        truths.append(tr)
        shift = shift + drift * walk.standard_normal(2)
    return frames, pd.DataFrame(truths)


HARD = dict(noise=0.03, blur_px=1.35, jpeg_quality=(72, 88), hot_pixels=3e-4, tilt_deg=-0.41,
            wall_bubbles=10, condensation=0.3)


def test_hard_clear_frames_are_accepted_and_errors_calibrated():
    # JPEG q72-88, 3 % noise, defocus 1.35 px, roll -0.41 deg, hot pixels, drift, bubbles, droplets:
    # every frame is clear (nothing hides an interface), so none may be flagged; the z-scores
    # (error minus the series' mean error, over the frame's own error estimate) must spread like
    # a unit normal: over 3 x 10 frames the sample sd of 30 N(0,1) draws lies in [0.6, 1.5] with
    # probability > 0.999 (chi-square, 29 dof), leaving room for a modest mis-calibration.
    z = {"grain": [], "water": []}
    for seed in (11, 12, 13):
        frames, truth = _hard_series(10, seed, **HARD)
        df = process_frames(frames, mm_per_px=MPP, fps=1.0, segment=False)
        assert df.grain_ok.all(), df.grain_flag.unique()
        assert df.water_ok.all(), df.water_flag.unique()
        for key in z:
            e = df[f"{key}_row_px"].to_numpy() - truth[f"{key}_row_px"].to_numpy()
            # debiased RMS far inside the goals for the hard series (0.2 px bed, 0.12 px water)
            assert e.std() < {"grain": 0.1, "water": 0.08}[key]
            # the constant offset of the bed top stays inside the +-0.3 px budget
            assert abs(e.mean()) < 0.3
            z[key] += list((e - e.mean()) / df[f"{key}_err_px"].to_numpy())
    for key, v in z.items():
        assert 0.6 < np.std(v) < 1.5, (key, np.std(v))


def _drift_z(frames, truth, **opts):
    from ftlab.imaging.interfaces import DetectOptions

    df = process_frames(frames, mm_per_px=MPP, fps=1.0, segment=False, options=DetectOptions(**opts))
    assert df.grain_ok.all(), df.grain_flag.unique()
    e = df["grain_row_px"].to_numpy() - truth["grain_row_px"].to_numpy()
    return list((e - e.mean()) / df["grain_err_px"].to_numpy()), df


def test_bed_error_bar_under_a_drifting_camera():
    # a rolled camera (-0.41 deg) drifting by a random walk of 0.3 px per frame in x and y, truth heights
    # from the renderer: the columns' sub-pixel phase in x changes from frame to frame, which moves the
    # bed's kept-column mean (steep flanks of the top beads); grain_err_px must carry it. Pooled over
    # 4 x 16 frames the z-scores' sd must lie in [0.8, 1.25] (the sample sd of 64 unit-normal draws lies
    # there with probability ~0.98); without the phase term (grain_phase_k=0) it was 1.8.
    z, z0, shifts = [], [], []
    for seed in (31, 32, 33, 34):
        frames, truth = _hard_series(16, seed, drift=0.3, noise=0.015, blur_px=1.0, tilt_deg=-0.41)
        zz, df = _drift_z(frames, truth)
        z += zz
        z0 += _drift_z(frames, truth, grain_phase_k=0.0, grain_yphase_k=0.0)[0]
        shifts += list(df["tube_shift_px"])
    assert np.ptp(shifts) > 1.0  # the camera did move sideways, over more than a pixel
    assert 0.8 < np.std(z) < 1.25, np.std(z)
    assert np.std(z0) > 1.4, np.std(z0)  # the gap the two phase terms close


def test_bed_error_bar_carries_the_beds_row_phase():
    # a still camera, the bed at random heights 0-5 px (every series: the bed compacts): each column's
    # top edge at a new sub-pixel row phase, which moves the kept-column mean on the steep flanks of the
    # top beads even on a noiseless frame (benchmarks/imaging/yphase_calibration.py, calibrated on other
    # beds at another scale: seeds 4, 31-37, 1280x1024). Pooled over 4 beds x 2 blurs x 16 frames the
    # z-scores' sd must lie in [0.8, 1.25] (a unit-normal sample of 128 lies there with probability
    # > 0.99; the beds' own spread, 0.5-2.3 one by one, is the larger part of the tolerance); without the
    # term it is 1.5 here (1.9 at defocus 0.55 px)
    z, z0 = [], []
    for blur in (0.55, 1.0):
        for seed in (41, 42, 43, 44):
            frames, truth = _hard_series(16, seed, drift=0.0, noise=0.015, blur_px=blur)
            z += _drift_z(frames, truth)[0]
            z0 += _drift_z(frames, truth, grain_yphase_k=0.0)[0]
    assert 0.8 < np.std(z) < 1.25, np.std(z)
    assert np.std(z0) > 1.3, np.std(z0)


def test_still_camera_gets_no_phase_term():
    # a still camera: the tracked shift is tracking noise (~0.003 px), the x phase is the same in every frame
    # (an offset, not a scatter), so the bed's error bar is the same as without the phase term (to 1 %)
    frames, truth = _hard_series(6, 51, drift=0.0, noise=0.015, blur_px=1.0, tilt_deg=-0.41)
    _, df = _drift_z(frames, truth)
    _, df0 = _drift_z(frames, truth, grain_phase_k=0.0)
    assert np.abs(df["tube_shift_px"]).max() < 0.03
    np.testing.assert_allclose(df["grain_err_px"], df0["grain_err_px"], rtol=0.01)


@pytest.mark.parametrize("kw", [dict(grain_phase_k=-0.1), dict(grain_phase_k=float("nan")),
                                dict(grain_yphase_k=-1e-3), dict(grain_yphase_k=float("inf")),
                                dict(grain_phase_ramp_px=0.0), dict(grain_phase_ramp_px=float("inf"))])
def test_phase_options_are_checked(kw):
    from ftlab.errors import InputError
    from ftlab.imaging.interfaces import DetectOptions

    with pytest.raises(InputError, match=next(iter(kw))):
        DetectOptions(**kw)


def test_jpeg_blocks_and_hot_pixels_are_not_texture():
    # JPEG q72 blocks, 3 % noise and 1e-3 hot pixels in clear water: nothing there is texture or an edge,
    # so no frame may carry a texture note (let alone a flag), and the rows stay on the truth
    frames, truth = _hard_series(6, 51, drift=0.0, noise=0.03, blur_px=1.0, jpeg_quality=72, hot_pixels=1e-3)
    df = process_frames(frames, mm_per_px=MPP, fps=1.0, segment=False)
    assert df.grain_ok.all() and df.water_ok.all()
    assert not df.grain_note.str.contains("textured_water").any()
    assert (df.grain_row_px - truth.grain_row_px).abs().max() < 0.3


def test_tracking_follows_drift_and_roll():
    # the camera moves by shifts the test applies; the axis must follow within 0.05 px and the
    # tube's angle in the image is -roll (x = x0 - tan(roll) (y - yc) for a rolled camera)
    frames, truth = _hard_series(6, 21, drift=1.0, noise=0.02, blur_px=1.0, tilt_deg=-0.41, jpeg_quality=80)
    ref = detect_tube(decode(frames[0])[0])
    for img, (_, tr) in zip(frames, truth.iterrows()):
        geom, info = track_tube(decode(img)[0], ref)
        assert info["tube_tracked"]
        assert geom.axis(tr["water_row_px"]) == pytest.approx(tr["axis_col_px"], abs=0.05)
        assert info["tube_tilt_deg"] == pytest.approx(0.41, abs=0.03)


@pytest.mark.parametrize("blur", [0.8, 1.0, 1.5])
def test_blur_from_the_wall_edge(blur):
    # the renderer blurs with a Gaussian of sigma = blur; the wall edge must give it back within 0.1 px
    # wherever the edge falls on the pixel grid (camera shifts of 0, 1/4, 1/2, 3/4 px): the pixel's area
    # widens the sampled edge by f (1 - f), f the edge's place in its pixel (0 on a pixel boundary),
    # which track_tube takes from the edge's position (a constant 1/6 read 0.9 for 1.0 at f = 0)
    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.01, blur_px=blur)
    scene = synth.make_scene(cfg, seed=3, max_rise_px=2)
    for dx in (0.0, 0.25, 0.5, 0.75):
        img, _ = synth.render_frame(scene, rng=np.random.default_rng(0), camera_shift_px=(dx, 0.0))
        g = decode(img)[0]
        assert track_tube(g, detect_tube(g))[1]["blur_px"] == pytest.approx(blur, abs=0.1), dx


@pytest.mark.parametrize("tilt", [0.41, -0.9])
@pytest.mark.parametrize("blur", [0.8, 1.5])
def test_blur_from_a_rolled_wall_edge(tilt, blur):
    # under a roll each band's rows cross several pixel phases (0.9 deg: 1 px over a 64-row band); the blur
    # from the phase-corrected band widths must stay within 0.07 px of the renderer's sigma at each camera
    # shift (the constant-1/6 reading, which a roll averages towards, gave the same within 0.015 px)
    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.01, blur_px=blur, tilt_deg=tilt)
    scene = synth.make_scene(cfg, seed=3, max_rise_px=2)
    for dx in (0.0, 0.25, 0.5, 0.75):
        img, _ = synth.render_frame(scene, rng=np.random.default_rng(0), camera_shift_px=(dx, 0.0))
        g = decode(img)[0]
        assert track_tube(g, detect_tube(g))[1]["blur_px"] == pytest.approx(blur, abs=0.07), dx


@pytest.mark.parametrize("phase", [0.0, 0.25, 0.5, 0.75])
@pytest.mark.parametrize("band_px", [3.8, 7.2, None])
def test_blur_from_a_narrow_wall_band(phase, band_px):
    # a wall drawn by hand: a step from 1 to 0.2 at column 60 + phase (pixel area: linear coverage), and
    # band_px further in a lighter step to 0.6 (the wall's dark outer band ends; None: a plain wall), blurred
    # by a Gaussian of sigma 1.0 (cv2), noise 1 %. The lighter step's tail reaches the outer edge's peak when
    # the band is narrow (3.8 px: 0.3 of a 12.8 px wall, the virtual camera's at 16 px beads); track_tube
    # fits it and takes it off: the blur within 0.08 px (the one-Gaussian width with a constant 1/6 pixel term
    # read 0.0-0.78 on the 3.8 px band, 0.91 on the others at phase 0.5)
    import cv2

    from ftlab.imaging.tube import TubeGeometry

    W, H, blur = 220, 256, 1.0
    x = np.arange(W, dtype=np.float64)
    xl, xr = 60.0 + phase, 160.0 + phase
    t = 1.0 - 0.8 * np.clip(x - xl + 0.5, 0, 1) - 0.8 * np.clip(xr - x + 0.5, 0, 1) + 0.8
    t = np.minimum(t, 1.0)
    if band_px is not None:
        t += 0.4 * (np.clip(x - (xl + band_px) + 0.5, 0, 1) * np.clip((xr - band_px) - x + 0.5, 0, 1))
    img = cv2.GaussianBlur(np.tile(t.astype(np.float32), (H, 1)), (0, 0), blur)
    img += np.random.default_rng(1).normal(0.0, 0.01, img.shape).astype(np.float32)
    ref = TubeGeometry(xl, xr, xl + 14.0, xr - 14.0, 0.0, H / 2.0, 1.0)
    assert track_tube(img, ref)[1]["blur_px"] == pytest.approx(blur, abs=0.08)


@pytest.mark.parametrize("bead_px,blur", [(8, 0.5), (8, 1.5), (30, 0.5), pytest.param(30, 1.5, marks=pytest.mark.xfail(
    strict=True, reason="known: -0.36 px, the blurred thin-rim bias of large beads (docs/imaging.md)"))])
def test_bed_top_offset_within_budget(bead_px, blur):
    # grain_row_px estimates the mean top-surface row of the bed (docs/imaging.md); its offset from the
    # drawn geometry must stay within +-0.3 px across defocus 0.5-1.5 px and beads 8-30 px
    cfg = synth.SceneConfig(image_size=(1280, 1024), mm_per_px=0.037, bead_mm=bead_px * 0.037, noise=0.015,
                            blur_px=blur)
    scene = synth.make_scene(cfg, seed=5, max_rise_px=4)
    rng = np.random.default_rng(1)
    geo, err = None, []
    for k in range(3):
        img, tr = synth.render_frame(scene, 0.7 * k, 0.4 * k, rng=rng)
        g = decode(img)[0]
        geo = geo or detect_tube(g)
        m = measure_interfaces(g, geo)
        assert m["grain_ok"]
        err.append(m["grain_row_px"] - tr["grain_row_px"])
    assert abs(np.mean(err)) < 0.3


def test_something_in_front_of_the_bed_is_flagged():
    # a dark opaque band across the bore, 6 px above the bed top, hides the bed's edges in most columns:
    # the value cannot be trusted, so the bed interface must be flagged (not just noted)
    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.01)
    scene = synth.make_scene(cfg, seed=4, max_rise_px=2)
    img, tr = synth.render_frame(scene, rng=np.random.default_rng(0))
    g = decode(img)[0]
    geo = detect_tube(g)
    y = int(tr["grain_row_px"]) - 10
    x0, x1 = int(tr["inner_left_px"]) + 20, int(tr["inner_right_px"]) - 20
    g[y:y + 4, x0:x1] *= 0.3
    m = measure_interfaces(g, geo)
    assert not m["grain_ok"]


def test_frost_over_the_bed_is_flagged():
    # frost specks on the outer glass (10 % of the silhouette) sit on the bed's top as often as in the water
    # above it; the renders show they pull the bed top up by ~1 px, so the value is wrong and must be flagged
    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.015, blur_px=1.0, frost=0.1)
    scene = synth.make_scene(cfg, seed=6, max_rise_px=2)
    rng = np.random.default_rng(0)
    geo = None
    for k in range(3):
        img, _ = synth.render_frame(scene, 0.5 * k, 0.0, rng=rng, frozen=True)
        g = decode(img)[0]
        geo = geo or detect_tube(g)
        m = measure_interfaces(g, geo)
        assert not m["grain_ok"] and ("cluttered" in m["grain_flag"] or "ambiguous_bed" in m["grain_flag"])


# ---------------------------------------------------------------- TIFF stacks, odd sizes
@pytest.mark.parametrize("bits", [8, 12, 16])
def test_tiff_stack_gives_one_frame_per_page(tmp_path, bits):
    import tifffile

    frames, truth = _hard_series(20, 31, drift=0.0, noise=0.01, blur_px=0.8, bit_depth=8 if bits == 8 else 16)
    if bits == 12:
        frames = [(f >> 4).astype(np.uint16) for f in frames]  # a 12-bit camera in a 16-bit container
    stack = tmp_path / "stack.tif"
    tifffile.imwrite(stack, np.stack(frames))
    df = process_frames(stack, mm_per_px=MPP, fps=2.0, segment=False)
    # 20 pages -> 20 frames, named by page, each measured as the same page given as an array
    assert len(df) == 20 and df.file[3] == "stack.tif#3"
    ref = process_frames(list(frames), mm_per_px=MPP, fps=2.0, segment=False)
    np.testing.assert_allclose(df.grain_row_px, ref.grain_row_px, atol=1e-9)
    np.testing.assert_allclose(df.water_row_px, ref.water_row_px, atol=1e-9)
    assert (df.grain_row_px - truth.grain_row_px).abs().max() < 0.3


def test_odd_sized_first_frame_is_rejected_by_name(tmp_path):
    import cv2

    frames, truth = _hard_series(7, 41, drift=0.0, noise=0.01, blur_px=0.8)
    small = cv2.resize(frames[0], (320, 256), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(tmp_path / "f000.png"), small)
    for i, f in enumerate(frames[1:], start=1):
        cv2.imwrite(str(tmp_path / f"f{i:03d}.png"), f)
    df = process_frames(tmp_path, mm_per_px=MPP, fps=1.0, segment=False)
    # the series' size is the majority's (640x512): frame 0 is the odd one, named; the rest are measured
    assert not df.frame_ok[0] and "320x256" in df.frame_flag[0] and "640x512" in df.frame_flag[0]
    assert df.frame_ok[1:].all() and df.grain_ok[1:].all() and df.water_ok[1:].all()
    assert (df.grain_row_px[1:] - truth.grain_row_px[1:]).abs().max() < 0.3


# ---------------------------------------------------------------- plateau errors
def test_plateau_error_from_frame_errors():
    # three identical plateau frames with err 0.01 mm each: weighted mean = the height, its error
    # 0.01 / sqrt(3) (no excess scatter); eta_err = eta * s / H exactly (no calibration term at cycle 0)
    h = [0.0, 0.0, 0.0, -0.2, -0.2, -0.2]
    df = pd.DataFrame(dict(time_s=np.arange(6.0), h_grain_mm=h, grain_ok=True, cycle=[0, 0, 0, 1, 1, 1],
                           phase="warm", grain_err_mm=0.01))
    e = cycles_from_heights(df, eta0=0.58, h0_mm=60.0, calib_rel_err=0.0)
    s = 0.01 / math.sqrt(3)
    assert e.eta_err[0] == pytest.approx(0.58 * s / 60.0, rel=1e-9)
    assert e.eta_err[1] == pytest.approx(e.eta[1] * s / 59.8, rel=1e-9)
    # scatter beyond the error bars widens s by the Birge ratio sqrt(chi2 / (k - 1))
    df.loc[3:5, "h_grain_mm"] = [-0.19, -0.2, -0.21]
    e = cycles_from_heights(df, eta0=0.58, h0_mm=60.0, calib_rel_err=0.0)
    birge = math.sqrt((0.01 ** 2 + 0.01 ** 2) / 0.01 ** 2 / 2)
    assert e.eta_err[1] == pytest.approx(e.eta[1] * s * birge / 59.8, rel=1e-9)


# ---------------------------------------------------------------- CLI input checks
@pytest.mark.parametrize("args,what", [
    (["--law", "loose", "--size", "0x0"], "64x64"),
    (["--law", "loose", "--size", "200000x200000"], "Mpx"),
    (["--eta", "0.58"], "at least two"),
    (["--law", "loose", "--noise", "-0.1"], "noise"),
    (["--law", "loose", "--jpeg", "high"], "--jpeg"),
])
def test_synth_refuses_bad_settings(tmp_path, capsys, args, what):
    from ftlab.cli import main

    rc = main(["images", "synth", str(tmp_path / "o"), "--quiet", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and what in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_synth_out_that_is_a_file(tmp_path, capsys):
    from ftlab.cli import main

    f = tmp_path / "f"
    f.write_text("x")
    rc = main(["images", "synth", str(f), "--quiet", "--law", "loose", "--cycles", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "is a file" in err[0] and f.read_text() == "x"


def test_cycles_options_agree_with_the_advice(tmp_path, capsys):
    from ftlab.cli import main

    h = tmp_path / "h.csv"
    pd.DataFrame(dict(time_s=np.arange(6.0), h_grain_mm=[0, 0, 0, -0.2, -0.2, -0.2], grain_ok=True,
                      cycle=[0, 0, 0, 1, 1, 1], phase="warm", grain_err_mm=0.01)).to_csv(h, index=False)
    rc = main(["images", "cycles", str(h), "--out", str(tmp_path / "e.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--eta0" in err[0] and "--grain-mass-g" in err[0]
    # the combination the message offers is accepted: H0 = M / (rho A eta0)
    m = 2.5e-3 * 0.58 * math.pi * 9.2 ** 2 * 60.0  # g: rho (g/mm^3) * eta0 * A (mm^2) * 60 mm
    rc = main(["images", "cycles", str(h), "--out", str(tmp_path / "e.csv"), "--eta0", "0.58",
               "--grain-mass-g", f"{m:.9g}"])
    assert rc == 0
    e = pd.read_csv(tmp_path / "e.csv")
    assert e.h_grain_mm[0] == pytest.approx(60.0, rel=1e-6)


def test_every_images_option_has_help_and_default(capsys):
    # every option of `images process|cycles|synth` has a help text, and the help shows the default of
    # every option that has one (argparse's formatter fills '%(default)s' in from the parser itself)
    import argparse

    from ftlab.cli import main
    from ftlab.imaging.cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    images = parser._subparsers._group_actions[0].choices["images"]
    for action in ("process", "cycles", "synth"):
        sub = images._subparsers._group_actions[0].choices[action]
        fmt = sub._get_formatter()
        for a in sub._actions:
            if not a.option_strings or a.dest == "help":
                continue
            assert a.help, (action, a.option_strings)
            if a.default not in (None, False):
                assert "%(default)" in fmt._get_help_string(a), (action, a.option_strings)
        with pytest.raises(SystemExit):
            main(["images", action, "--help"])
        assert "(default: " in capsys.readouterr().out


def test_first_peak_of_a_band_with_no_edge_of_that_sign():
    # a wall band whose gradient never turns positive (a blurred, low-contrast
    # wall) used to raise IndexError; the least negative sample is returned and
    # the band fits judge it. A band with edges: the first local maximum above
    # half the largest, scanning from the given end.
    from ftlab.imaging.tube import _first_peak

    assert _first_peak(np.array([-3.0, -1.0, -2.0, -5.0]), 0, 4, 1) == 1
    q = np.array([0.0, 1.0, 3.0, 2.0, 5.0, 4.0])
    assert _first_peak(q, 0, 6, 1) == 2
    assert _first_peak(q, 0, 6, -1) == 4


# ---------------------------------------------------------------- rough bed tops
def _window_edges_np(resp, lo, hi, tau, kappa):
    """Plain twin of _kernels.window_edges (parabola refinement): per column, the first local maximum above
    tau within [lo, hi) whose value is at least kappa times the largest such maximum."""
    n, m = resp.shape
    out = np.full(m, np.nan)
    for c in range(m):
        if lo[c] < 0:
            continue
        ii = [i for i in range(max(lo[c], 1), min(hi[c], n - 1))
              if resp[i, c] > tau and resp[i, c] >= resp[i - 1, c] and resp[i, c] >= resp[i + 1, c]]
        if not ii:
            continue
        best = max(resp[i, c] for i in ii)
        i = next(i for i in ii if resp[i, c] >= kappa * best)
        a, b, d = resp[i - 1, c], resp[i, c], resp[i + 1, c]
        out[c] = i + np.clip(0.5 * (a - d) / (a - 2 * b + d), -0.5, 0.5)
    return out


def test_window_edges_passes_a_weak_flank_for_the_column_s_own_edge():
    # constructed responses: Gaussian peaks (sigma 1 row) at known sub-pixel rows; the log-parabola of the
    # kernel is exact for a Gaussian, so the rows come back to 1e-6 (the far peak adds < 1e-3 of overlap)
    from ftlab.imaging import _kernels as K

    y = np.arange(24.0)[:, None]
    g = lambda c, a: a * np.exp(-0.5 * (y - c) ** 2)  # noqa: E731
    resp = np.hstack([g(5.2, 0.3) + g(11.3, 1.0),  # weak flank above a strong edge: the edge
                      g(5.2, 0.6) + g(11.3, 1.0),  # a peak over half the strongest: it is the first edge
                      g(5.2, 1.0),  # skipped column (lo = -1)
                      0.01 * g(11.3, 1.0)])  # nothing above tau
    lo, hi = np.array([1, 1, -1, 1]), np.array([20, 20, 20, 20])
    rows, curv, width, peak = (np.empty(4) for _ in range(4))
    K.window_edges(resp, lo, hi, 0.05, 0.5, 1, rows, curv, width, peak)
    assert rows[0] == pytest.approx(11.3, abs=1e-3)
    assert rows[1] == pytest.approx(5.2, abs=1e-3)
    assert np.isnan(rows[2]) and np.isnan(rows[3])
    assert width[0] == pytest.approx(1.0, abs=1e-3)  # the Gaussian's sigma, from the same three samples
    # against the plain twin on random responses (parabola refinement, method 0)
    rng = np.random.default_rng(3)
    r = rng.standard_normal((40, 60)).cumsum(axis=0) * 0.1 + rng.uniform(0, 1, (40, 60))
    lo = rng.integers(-1, 20, 60)
    hi = lo + rng.integers(2, 25, 60)
    K.window_edges(r, lo, hi, 0.3, 0.5, 0, *(a := [np.empty(60) for _ in range(4)]))
    np.testing.assert_allclose(a[0], _window_edges_np(r, lo, hi, 0.3, 0.5), rtol=0, atol=1e-12)


def test_grains_standing_on_the_bed_are_read_not_rejected():
    # three beads set on the 2-D bed's top, each resting on it (its centre 0.9 r above the local top, so its
    # silhouette overlaps the bed's): they stand a bead diameter above their neighbours, are part of the
    # drawn truth (the renderer's own top profile), and move the mean by ~0.6 px; the detector must follow
    # them within the 0.3 px budget and call nothing texture in the water (the texture is the bed's own)
    from ftlab.imaging import _synth_kernels as SK

    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.01, blur_px=0.8)
    scene = synth.make_scene(cfg, seed=8, max_rise_px=2)
    rb = 0.5 * cfg.bead_mm / MPP
    prof = SK.bead_top_profile(scene.bead_x, scene.bead_y, scene.bead_r, SIZE[0])
    for u in (-0.5, 0.1, 0.6):
        xc = scene.xa0 + u * scene.r_in
        top = float(np.min(prof[int(xc - rb):int(xc + rb) + 1]))
        scene.bead_x = np.append(scene.bead_x, xc)
        scene.bead_y = np.append(scene.bead_y, top - 0.9 * rb)
        scene.bead_r = np.append(scene.bead_r, rb)
    plain = synth.make_scene(cfg, seed=8, max_rise_px=2)
    img, tr = synth.render_frame(scene, rng=np.random.default_rng(0))
    _, tr0 = synth.render_frame(plain, rng=np.random.default_rng(0))
    assert tr0["grain_row_px"] - tr["grain_row_px"] > 0.4  # the standing beads matter at this tolerance
    g = decode(img)[0]
    m = measure_interfaces(g, detect_tube(g))
    assert m["grain_ok"], m["grain_flag"]
    assert "textured_water" not in m["grain_note"]
    assert m["grain_row_px"] == pytest.approx(tr["grain_row_px"], abs=0.3)


def _pile_frames(repo_dir, tmp, bead_px, blurs, monkeypatch):
    """The DEM-settled pile of tests/data/camera (400 grains of 1 mm in an 8 mm tube) through the virtual
    camera at beads `bead_px` across, one frame per blur; with each frame the renderer's drawn top profile
    (its truth, independent of the detector)."""
    from ftlab.imaging import _synth_kernels as SK
    from ftlab.imaging.render_run import render_run
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    run = tmp / "run"
    (run / "snapshots").mkdir(parents=True)
    (run / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
    pos = np.loadtxt(repo_dir / "tests" / "data" / "camera" / "pile_8mm_pos.csv", delimiter=",", skiprows=1)
    save_snapshot(run / "snapshots" / "cycle_000.npz", State.spheres(pos, 0.5e-3, 2500.0))
    cap = []
    orig = synth.render_frame

    def keep_profile(scene, *a, **k):
        img, tr = orig(scene, *a, **k)
        bx, by = synth._to_image(scene.cfg, scene.bead_x, scene.bead_y, (0.0, 0.0))
        cap.append((img, tr, SK.bead_top_profile(bx, by, scene.bead_r, scene.cfg.image_size[0])))
        return img, tr

    monkeypatch.setattr(synth, "render_frame", keep_profile)
    out = []
    for blur in blurs:
        cap.clear()
        render_run(run, tmp / f"frames_{blur}", mm_per_px=1.0 / bead_px, frames_per_cycle=1, noise=0.015,
                   blur_px=blur, seed=1)
        out.append(cap[0])
    return out


def test_small_blurred_grains_on_a_3d_bed_are_read_not_rejected(repo_dir, tmp_path, monkeypatch):
    # beads 8 px across on the DEM pile, blur 0.5-1.5 px: a lone grain standing at the wall is lighter than a
    # third of the bed's (many-grain) contrast once blurred; it must join the bed's silhouette (not be read
    # as clutter in the water: `cluttered`, a false reject) and the mean over the columns the detector reads
    # must match the drawn profile's mean over the same columns within the 0.3 px budget (the silhouette
    # search at one third of the contrast read these frames +0.4 / +0.8 px low at blur 1.0 / 1.5)
    from ftlab.imaging.interfaces import DetectOptions

    margin = DetectOptions().wall_margin_px
    for img, tr, prof in _pile_frames(repo_dir, tmp_path, 8, (0.5, 1.0, 1.5), monkeypatch):
        g = decode(img)[0]
        m = measure_interfaces(g, detect_tube(g))
        assert m["grain_ok"], m["grain_flag"]
        cols = np.arange(int(math.floor(tr["inner_left_px"] + margin)) + 1, int(math.ceil(tr["inner_right_px"] - margin)))
        assert m["grain_row_px"] == pytest.approx(float(prof[cols].mean()), abs=0.3)


def test_bedtop_pieces_as_stated():
    # the correction's pieces against hand computation from the table itself: top_bias at a node is the
    # node's value, with no blur the mean over the blurs; whole_width_mean is the mean over the integer
    # columns strictly inside the edges, a column without an edge taking its nearest read neighbour's row on
    # its own side of the axis (never one across the axis)
    from ftlab.imaging import _bedtop_table as T
    from ftlab.imaging.bedtop import inner_columns, top_bias, whole_width_mean

    d = T.BEAD_PX[2]
    assert top_bias(d, T.BLUR_PX[1]) == pytest.approx(T.BIAS_PX[2][1], rel=1e-12)
    assert top_bias(d, None) == pytest.approx(np.mean(T.BIAS_PX[2]), rel=1e-12)
    assert top_bias(d, float("nan")) == pytest.approx(np.mean(T.BIAS_PX[2]), rel=1e-12)
    assert list(inner_columns(10.5, 20.2)) == list(range(11, 21))
    assert list(inner_columns(10.0, 13.0)) == [11, 12]
    # columns 11..20; read: 12 (row 5), 13 (7), 18 (20), 19 (30); 11 takes 12's, 14-15 take 13's
    # (left of the axis at 15.35), 16-17 take 18's, 20 takes 19's
    rows = [5, 5, 7, 7, 7, 20, 20, 20, 30, 30]
    assert whole_width_mean(10.5, 20.2, [12, 13, 18, 19], [5.0, 7.0, 20.0, 30.0]) == pytest.approx(np.mean(rows))
    assert np.isnan(whole_width_mean(10.5, 20.2, [40], [1.0]))  # no read column inside the edges


@pytest.mark.parametrize("bead_px", [8, 16, 30])
def test_grain_top_is_the_bed_top_over_the_whole_width(repo_dir, tmp_path, monkeypatch, bead_px):
    # the DEM pile seen from azimuth 0 (the bedtop table comes from its views at 10-170 degrees, not this
    # one), beads 8-30 px, defocus 0.5-1.5 px: grain_row_px (the columns more than 3 px from the walls) reads
    # 0.26-1.9 px above the definition (the mean over every inner column of the renderer's drawn top, its
    # grain_row_px); grain_top_px, given the bead size and the blur track_tube reads at the wall edge of the
    # same frame, within the 0.3 px budget (issue 18). No bead size, no grain_top_px.
    from ftlab.imaging.interfaces import DetectOptions

    for img, tr, _ in _pile_frames(repo_dir, tmp_path, bead_px, (0.5, 1.0, 1.5), monkeypatch):
        g = decode(img)[0]
        geo = detect_tube(g)
        _, info = track_tube(g, geo)
        m = measure_interfaces(g, geo, DetectOptions(bead_px=float(bead_px)), blur_px=info["blur_px"])
        assert m["grain_ok"], m["grain_flag"]
        assert m["grain_top_flag"] == ""
        assert tr["grain_row_px"] - m["grain_row_px"] > 0.2  # the correction is needed
        assert m["grain_top_px"] == pytest.approx(tr["grain_row_px"], abs=0.3)
    plain = measure_interfaces(g, geo)
    assert np.isnan(plain["grain_top_px"]) and plain["grain_top_flag"] == ""


def test_bead_mm_is_bead_px_through_the_scale(repo_dir, tmp_path, monkeypatch, capsys):
    # --bead-mm D with the scale is --bead-px D / (mm per px): the same table, bit for bit, with grain_top_px
    # read (beads 1 mm at 1/16 mm per px: 16 px); both given, or an impossible diameter, is one clear line
    from ftlab.cli import main
    from ftlab.errors import InputError

    frames = [img for img, _, _ in _pile_frames(repo_dir, tmp_path, 16, (1.0, 1.0, 1.0), monkeypatch)]
    kw = dict(mm_per_px=1.0 / 16, fps=1.0, segment=False)
    by_mm = process_frames(frames, bead_mm=1.0, **kw)
    by_px = process_frames(frames, bead_px=16.0, **kw)
    pd.testing.assert_frame_equal(by_mm, by_px)
    assert by_mm.attrs["options"]["bead_px"] == 16.0
    assert np.isfinite(by_mm["grain_top_px"]).all()
    with pytest.raises(InputError, match="give one"):
        process_frames(frames, bead_mm=1.0, bead_px=16.0, **kw)
    with pytest.raises(InputError, match="bead-mm"):
        process_frames(frames, bead_mm=-1.0, **kw)
    d = tmp_path / "frames"
    d.mkdir()
    for k, img in enumerate(frames):
        cv2.imwrite(str(d / f"f{k:03d}.png"), img)
    out = tmp_path / "h.csv"
    assert main(["images", "process", str(d), "--out", str(out), "--mm-per-px", "0.0625", "--fps", "1",
                 "--bead-mm", "1.0", "--bead-px", "16", "--quiet"]) == 2
    assert "give one" in capsys.readouterr().err
    assert main(["images", "process", str(d), "--out", str(out), "--mm-per-px", "0.0625", "--fps", "1",
                 "--bead-mm", "1.0", "--quiet"]) == 0
    assert np.isfinite(pd.read_csv(out)["grain_top_px"]).all()


def test_blur_from_the_virtual_cameras_wall(repo_dir, tmp_path, monkeypatch):
    # the virtual camera's tube wall is 0.1 of the bore: 12.8 px at 16 px beads, its dark outer band 3.8 px;
    # the blur read at its outer edge within 0.1 px of the renderer's sigma at 0.5-1.5 px (the renderer's
    # 0.5 px kernel, sampled, has sigma 0.46)
    for blur, (img, _, _) in zip((0.5, 1.0, 1.5), _pile_frames(repo_dir, tmp_path, 16, (0.5, 1.0, 1.5), monkeypatch)):
        g = decode(img)[0]
        assert track_tube(g, detect_tube(g))[1]["blur_px"] == pytest.approx(blur, abs=0.1)


def test_grain_top_is_refused_on_a_smooth_top():
    # the renderer's 2-D bed is one layer of beads, its top smoother (roughness 0.13-0.17 d) than any 3-D
    # bed's the table was made from (0.22-0.39 d): grain_top_px is NaN with grain_top_flag 'smooth_top', not
    # a number off by +0.3-0.6 px (the 3-D table applied to it); grain_row_px is untouched by --bead-px
    from ftlab.imaging import _bedtop_table as T
    from ftlab.imaging.interfaces import DetectOptions

    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.01, blur_px=1.0)
    scene = synth.make_scene(cfg, seed=4, max_rise_px=2)
    img, tr = synth.render_frame(scene, rng=np.random.default_rng(0))
    g = decode(img)[0]
    geo = detect_tube(g)
    m = measure_interfaces(g, geo, DetectOptions(bead_px=cfg.bead_mm / MPP), blur_px=1.0)
    assert m["grain_ok"]
    assert m["grain_roughness_px"] / (cfg.bead_mm / MPP) < T.MIN_ROUGHNESS_D
    assert np.isnan(m["grain_top_px"]) and m["grain_top_flag"] == "smooth_top"
    assert m["grain_row_px"] == measure_interfaces(g, geo)["grain_row_px"]


def test_bead_px_must_be_positive():
    from ftlab.errors import InputError
    from ftlab.imaging.interfaces import DetectOptions

    with pytest.raises(InputError, match="bead_px"):
        DetectOptions(bead_px=0.0)


# ---- the bead size from the frame (bead_px='auto', ftlab.imaging.beadsize) ----

def _match_curve_plain(k, logs):
    """Plain twin of beadsize.match_curve: for every candidate d, sample log S at u/d, take a least-squares
    straight line in log u off, and correlate (cosine) with the template."""
    from ftlab.imaging import _beadsize_table as BT
    from ftlab.imaging import beadsize as BS

    u = np.exp(np.linspace(math.log(BT.U_MIN), math.log(BT.U_MAX), len(BT.TEMPLATE)))
    t = np.asarray(BT.TEMPLATE)
    out = []
    for d in BS.D_GRID:
        y = np.interp(u / d, k, logs)
        a = np.column_stack([np.ones_like(u), np.log(u)])
        r = y - a @ np.linalg.lstsq(a, y, rcond=None)[0]
        out.append(r @ t / np.linalg.norm(r))
    return np.array(out)


@pytest.mark.parametrize("bead_px", [8, 16, 30])
def test_bead_px_estimate_and_auto_grain_top_on_3d_beds(repo_dir, tmp_path, monkeypatch, bead_px):
    # the DEM pile from azimuth 0 (the template, beadsize_calibration.py, and the grain_top table come from
    # its views at 10-170 degrees), blur 0.5-1.5 px: the estimate within 5 % of the drawn bead size
    # (beadsize_accuracy.py: 0.978-1.035 on these frames), sure (no flag); grain_top_px with the estimated
    # size within the 0.3 px budget of the definition (the renderer's grain_row_px: the mean over every
    # inner column of the topmost drawn bead row), and within 0.08 px of grain_top_px with the true size
    # (a 5 % size error moves it by at most 0.075 px, at 8 px beads and blur 1.5: the sensitivity table)
    from ftlab.imaging.interfaces import DetectOptions

    np.seterr(all="raise")
    for img, tr, _ in _pile_frames(repo_dir, tmp_path, bead_px, (0.5, 1.0, 1.5), monkeypatch):
        g = decode(img)[0]
        geo = detect_tube(g)
        _, info = track_tube(g, geo)
        auto = measure_interfaces(g, geo, DetectOptions(bead_px="auto"), blur_px=info["blur_px"])
        given = measure_interfaces(g, geo, DetectOptions(bead_px=float(bead_px)), blur_px=info["blur_px"])
        assert auto["bead_px_flag"] == "" and auto["grain_top_flag"] == ""
        assert auto["bead_px_est"] == pytest.approx(bead_px, rel=0.05)
        assert auto["grain_top_px"] == pytest.approx(tr["grain_row_px"], abs=0.3)
        assert auto["grain_top_px"] == pytest.approx(given["grain_top_px"], abs=0.08)
        assert auto["grain_row_px"] == given["grain_row_px"]  # the size touches grain_top_px only
    np.seterr(all="warn")


def test_bead_px_estimate_survives_jpeg_and_hot_pixels(repo_dir, tmp_path, monkeypatch):
    # 16 px beads at blur 1.0 through JPEG q72 (its 8x8 blocks are a texture at 8 px) and with 1e-4 of the
    # pixels saturated: the estimate within 5 % of the drawn size, sure (measured 0.99-1.00)
    import cv2

    from ftlab.imaging.interfaces import DetectOptions

    (img, _, _), = _pile_frames(repo_dir, tmp_path, 16, (1.0,), monkeypatch)
    jpg = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 72])[1], cv2.IMREAD_UNCHANGED)
    hot = img.copy()
    rng = np.random.default_rng(3)
    n = int(1e-4 * hot.size) + 1
    hot[rng.integers(0, hot.shape[0], n), rng.integers(0, hot.shape[1], n)] = 255
    for im in (jpg, hot):
        g = decode(im)[0]
        geo = detect_tube(g)
        _, info = track_tube(g, geo)
        m = measure_interfaces(g, geo, DetectOptions(bead_px="auto"), blur_px=info["blur_px"])
        assert m["bead_px_flag"] == ""
        assert m["bead_px_est"] == pytest.approx(16.0, rel=0.05)


def test_auto_falls_back_when_the_estimate_is_unsure(repo_dir, tmp_path, monkeypatch):
    # (1) the frame cut 20 rows below the bed's top: too little texture to read a size from (the band needs
    # 24 rows); grain_row_px is still read, grain_top_px is empty with grain_top_flag 'bead_px_unsure', not a
    # number corrected with a guess; (2) white noise has no bead size: its spectrum is its noise floor
    # (power over floor ~1, a bed's 12-30000), flagged whatever the template happens to match in it
    from ftlab.imaging.beadsize import estimate_bead_px
    from ftlab.imaging.interfaces import DetectOptions

    (img, tr, _), = _pile_frames(repo_dir, tmp_path, 16, (1.0,), monkeypatch)
    g = decode(img[: int(tr["grain_row_px"]) + 20])[0]
    geo = detect_tube(g)
    _, info = track_tube(g, geo)
    m = measure_interfaces(g, geo, DetectOptions(bead_px="auto"), blur_px=info["blur_px"])
    assert m["grain_ok"] and np.isfinite(m["grain_row_px"])
    assert m["bead_px_flag"] == "no_bed_texture"
    assert np.isnan(m["grain_top_px"]) and m["grain_top_flag"] == "bead_px_unsure"
    rng = np.random.default_rng(0)
    for _ in range(5):
        e = estimate_bead_px(rng.normal(100.0, 10.0, (300, 300)).astype(np.float32), 10.0, 10.0, 290.0, 1.0, 3.0)
        assert e["bead_px_flag"] == "weak_texture" and e["bead_px_snr"] < 2.0


def test_auto_on_the_renderers_2d_bed_is_refused():
    # the one-layer 2-D bed (its top smoother than a 3-D bed's, 0.13-0.17 d): the estimate reads 5-11 % low
    # there (its grains' arrangement is not the pile's; beadsize_accuracy.py), still well inside what keeps the
    # top "smooth" (grain_roughness_px / estimate < 0.2): grain_top_px empty, as with the size given
    from ftlab.imaging.interfaces import DetectOptions

    cfg = synth.SceneConfig(image_size=SIZE, mm_per_px=MPP, noise=0.01, blur_px=1.0)
    scene = synth.make_scene(cfg, seed=4, max_rise_px=2)
    img, _ = synth.render_frame(scene, rng=np.random.default_rng(0))
    g = decode(img)[0]
    geo = detect_tube(g)
    m = measure_interfaces(g, geo, DetectOptions(bead_px="auto"), blur_px=1.0)
    d = cfg.bead_mm / MPP
    assert 0.85 * d < m["bead_px_est"] < 1.0 * d
    assert np.isnan(m["grain_top_px"]) and m["grain_top_flag"] in ("smooth_top", "bead_px_unsure")


def test_match_curve_against_its_plain_twin(repo_dir, tmp_path, monkeypatch):
    # the production match (sums with the line's orthonormal basis, no per-candidate fit) against the
    # obvious per-candidate least-squares detrend and cosine, on a real band: equal to rounding
    from ftlab.imaging import beadsize as BS

    (img, tr, _), = _pile_frames(repo_dir, tmp_path, 16, (1.0,), monkeypatch)
    g = decode(img)[0]
    r0 = int(tr["grain_row_px"]) + 1
    k, logs, _ = BS.band_spectrum(g[r0:r0 + BS.BAND_ROWS, 30:170], 1.0)
    np.testing.assert_allclose(BS.match_curve(k, logs), _match_curve_plain(k, logs), atol=1e-9)


def test_bead_px_option_values():
    # DetectOptions takes a size > 0 or 'auto'; the CLI also 'none' (no grain_top_px), and defaults to 'auto'
    import argparse

    from ftlab.errors import InputError
    from ftlab.imaging.cli import _bead_px, register
    from ftlab.imaging.interfaces import DetectOptions

    with pytest.raises(InputError, match="auto"):
        DetectOptions(bead_px="guess")
    assert DetectOptions(bead_px="auto").bead_px == "auto"
    assert _bead_px("auto") == "auto" and _bead_px("None") is None and _bead_px("12.5") == 12.5
    with pytest.raises(argparse.ArgumentTypeError):
        _bead_px("big")
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    assert parser.parse_args(["images", "process", "f", "--out", "h.csv"]).bead_px == "auto"


def _pile_series(repo_dir, out, bead_px, blur, n, flatten=()):
    """`n` frames of the DEM pile (one packing, independent noise) through the virtual camera, the frames in
    `flatten` with their bed from one bead diameter under the top down replaced by flat grey plus noise (no
    bead texture: the size is unsure there, so grain_top_px is empty); (folder, truth)."""
    import cv2

    from ftlab.imaging.render_run import render_run
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    run = out.parent / f"{out.name}_run"
    (run / "snapshots").mkdir(parents=True, exist_ok=True)
    (run / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
    pos = np.loadtxt(repo_dir / "tests" / "data" / "camera" / "pile_8mm_pos.csv", delimiter=",", skiprows=1)
    save_snapshot(run / "snapshots" / "cycle_000.npz", State.spheres(pos, 0.5e-3, 2500.0))
    render_run(run, out, mm_per_px=1.0 / bead_px, frames_per_cycle=n, noise=0.015, blur_px=blur, seed=1,
               progress=False)
    truth = pd.read_csv(out / "truth.csv")
    rng = np.random.default_rng(0)
    for k in flatten:
        p = out / truth.file[k]
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        r0 = int(truth.grain_row_px[k] + bead_px)
        band = img[r0:].astype(float)
        img[r0:] = np.clip(np.median(band) + rng.normal(0.0, 0.015 * 255, band.shape), 0, 255).astype(img.dtype)
        cv2.imwrite(str(p), img)
    return out, truth


@pytest.mark.parametrize(("bead_px", "blur"), [(8, 0.5), (16, 1.0), (30, 1.5)])
def test_grain_row_is_the_whole_width_top_over_a_series(repo_dir, tmp_path, bead_px, blur):
    # DESIGN.md's grain_row_px is the mean over the whole inner width; on the DEM pile (3-D, azimuth 0) the
    # series' grain_row_px is grain_top_px in every frame (with --bead-px auto), within the 0.3 px budget of
    # the renderer's truth, where the kept-column mean (grain_row_kept_px, bit for bit the plain run's
    # grain_row_px) reads 0.5-1.9 px above it; h_grain_mm follows grain_row_px. (grain_top_px's own
    # frame-to-frame scatter: one frame of five at 8 px and blur 1.0 reads -0.32, grain_row_series.py.)
    d, truth = _pile_series(repo_dir, tmp_path / "s", bead_px, blur, 3)
    auto = process_frames(d, mm_per_px=1.0 / bead_px, fps=1.0, segment=False, bead_px="auto")
    none = process_frames(d, mm_per_px=1.0 / bead_px, fps=1.0, segment=False)
    assert auto.attrs["grain_row"]["source"] == "whole_width" and none.attrs["grain_row"]["source"] == "kept_columns"
    assert (auto["grain_row_source"] == "whole_width").all() and (none["grain_row_source"] == "kept_columns").all()
    np.testing.assert_array_equal(auto["grain_row_px"].to_numpy(), auto["grain_top_px"].to_numpy())
    np.testing.assert_array_equal(auto["grain_row_kept_px"].to_numpy(), none["grain_row_px"].to_numpy())
    np.testing.assert_array_equal(none["grain_row_kept_px"].to_numpy(), none["grain_row_px"].to_numpy())
    np.testing.assert_array_equal(auto["grain_err_px"].to_numpy(), none["grain_err_px"].to_numpy())
    e = (auto["grain_row_px"] - truth["grain_row_px"]).to_numpy()
    assert np.abs(e).max() <= 0.3
    assert ((truth["grain_row_px"] - none["grain_row_px"]).to_numpy() > 0.3).all()  # the change is needed
    r = auto["grain_row_px"].to_numpy()
    np.testing.assert_allclose(auto["h_grain_mm"].to_numpy(), (r[0] - r) / bead_px, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(("bead_px", "blur"), [(8, 0.5), (16, 1.0), (30, 1.5)])
def test_grain_row_has_no_jump_where_grain_top_is_missing(repo_dir, tmp_path, bead_px, blur):
    # one frame of four without a bead size (its bed texture flattened: bead_px_unsure, or smooth_top when
    # the size read from what is left makes the top look smooth): its grain_row_px is the kept-column mean
    # plus the series' median offset over the other frames (whole_width_offset), no jump from its
    # neighbours (measured 0.01-0.13 px, grain_row_series.py), within 0.35 px of the truth (the
    # 0.3 px budget of grain_top_px plus the offset's frame-to-frame sd, 0.02-0.09 px); its grain_err_px has
    # the offsets' sd added in quadrature
    d, truth = _pile_series(repo_dir, tmp_path / "s", bead_px, blur, 4, flatten=(2,))
    df = process_frames(d, mm_per_px=1.0 / bead_px, fps=1.0, segment=False, bead_px="auto")
    g = df.attrs["grain_row"]
    assert g["source"] == "whole_width" and g["frames_whole_width"] == 3 and g["frames_offset"] == 1
    assert list(df["grain_row_source"]) == ["whole_width", "whole_width", "whole_width_offset", "whole_width"]
    assert np.isnan(df["grain_top_px"][2]) and df["grain_top_flag"][2] in ("bead_px_unsure", "smooth_top")
    kept, top = df["grain_row_kept_px"].to_numpy(), df["grain_top_px"].to_numpy()
    off = np.delete(top - kept, 2)
    assert g["offset_px"] == pytest.approx(float(np.median(off)), abs=1e-12)
    assert g["offset_sd_px"] == pytest.approx(float(np.std(off, ddof=1)), abs=1e-12)
    assert df["grain_row_px"][2] == pytest.approx(kept[2] + g["offset_px"], abs=1e-12)
    plain = process_frames(d, mm_per_px=1.0 / bead_px, fps=1.0, segment=False)
    assert df["grain_err_px"][2] == pytest.approx(math.hypot(plain["grain_err_px"][2], g["offset_sd_px"]), rel=1e-12)
    e = (df["grain_row_px"] - truth["grain_row_px"]).to_numpy()
    assert np.abs(np.delete(e, 2)).max() <= 0.3
    assert abs(e[2]) <= 0.35
    assert abs(e[2] - np.delete(e, 2).mean()) <= 0.15  # no jump (the kept-column mean is 0.5-1.8 px off)
    r = df["grain_row_px"].to_numpy()
    np.testing.assert_allclose(df["h_grain_mm"].to_numpy(), (r[0] - r) / bead_px, rtol=1e-6, atol=1e-9)


def test_grain_row_stays_kept_columns_when_few_frames_have_grain_top(repo_dir, tmp_path):
    # two frames of three without grain_top_px: under MIN_WHOLE_WIDTH_FRAC of the accepted frames, so
    # grain_row_px, grain_err_px and h_grain_mm are the kept-column series, bit for bit as with no bead size
    from ftlab.imaging.process import MIN_WHOLE_WIDTH_FRAC

    d, _ = _pile_series(repo_dir, tmp_path / "s", 16, 1.0, 3, flatten=(0, 2))
    auto = process_frames(d, mm_per_px=1.0 / 16, fps=1.0, segment=False, bead_px="auto")
    none = process_frames(d, mm_per_px=1.0 / 16, fps=1.0, segment=False)
    assert np.isfinite(auto["grain_top_px"]).sum() == 1 < MIN_WHOLE_WIDTH_FRAC * 3
    assert auto.attrs["grain_row"]["source"] == "kept_columns"
    assert (auto["grain_row_source"] == "kept_columns").all()
    for c in ("grain_row_px", "grain_err_px", "h_grain_mm", "grain_err_mm"):
        np.testing.assert_array_equal(auto[c].to_numpy(), none[c].to_numpy())


def test_grain_row_on_the_2d_bed_is_unchanged(tmp_path):
    # the renderer's 2-D bed: grain_top_px refused in every frame (smooth_top), so grain_row_px and
    # h_grain_mm are the kept-column mean's with --bead-px auto, bit for bit as without a bead size
    r = synth.render_series(tmp_path, [0.573, 0.580], frames_per_cycle=6, image_size=(320, 256), seed=2)
    kw = dict(times=r["times_csv"], temperature=r["temperature_csv"], tube_outer_mm=22.0)
    auto = process_frames(tmp_path, bead_px="auto", **kw)
    none = process_frames(tmp_path, **kw)
    assert auto["grain_top_px"].isna().all() and (auto["grain_row_source"] == "kept_columns").all()
    for c in ("grain_row_px", "grain_row_kept_px", "grain_err_px", "h_grain_mm", "grain_err_mm"):
        np.testing.assert_array_equal(auto[c].to_numpy(), none[c].to_numpy())


def test_whole_width_rule_by_hand():
    # the series rule on a hand-made table: >= half the accepted frames with grain_top_px -> those frames
    # take it, the others kept + median offset (err + offsets' sd in quadrature); a flagged frame's offset
    # does not count; a single frame with grain_top_px cannot give the offset's spread (the filled frames
    # would have no error bar), so such a series stays on the kept columns
    from ftlab.imaging.process import _whole_width

    nan = float("nan")
    df = pd.DataFrame(dict(grain_row_px=[10.0, 11.0, 12.0, 13.0, 14.0], grain_err_px=[0.1] * 5,
                           grain_top_px=[11.0, 12.2, nan, 14.1, 20.0],
                           grain_ok=[True, True, True, True, False]))
    info = _whole_width(df)
    assert info["source"] == "whole_width" and info["frames_whole_width"] == 3 and info["frames_accepted"] == 4
    assert info["offset_px"] == pytest.approx(1.1) and info["offset_sd_px"] == pytest.approx(0.1)
    np.testing.assert_allclose(df["grain_row_px"], [11.0, 12.2, 13.1, 14.1, 20.0])
    np.testing.assert_allclose(df["grain_err_px"], [0.1, 0.1, math.hypot(0.1, 0.1), 0.1, 0.1])
    assert list(df["grain_row_source"]) == ["whole_width", "whole_width", "whole_width_offset", "whole_width",
                                           "whole_width"]
    np.testing.assert_array_equal(df["grain_row_kept_px"], [10.0, 11.0, 12.0, 13.0, 14.0])
    one = pd.DataFrame(dict(grain_row_px=[10.0, 11.0], grain_err_px=[0.1, 0.1], grain_top_px=[11.0, nan],
                            grain_ok=[True, True]))
    info = _whole_width(one)
    assert info["source"] == "kept_columns" and info["offset_sd_px"] is None
    np.testing.assert_array_equal(one["grain_row_px"], [10.0, 11.0])
    assert np.isfinite(one["grain_err_px"]).all()
    few = pd.DataFrame(dict(grain_row_px=[10.0, 11.0, 12.0], grain_err_px=[0.1] * 3, grain_top_px=[11.0, nan, nan],
                            grain_ok=[True, True, True]))
    assert _whole_width(few)["source"] == "kept_columns"
    np.testing.assert_array_equal(few["grain_row_px"], [10.0, 11.0, 12.0])
    assert list(few["grain_row_source"]) == ["kept_columns"] * 3


def test_median3_is_np_median():
    # the series' reference frame: the median of its first three frames by min/max, np.median's values and
    # dtype exactly, ties included
    from ftlab.imaging.process import median3

    rng = np.random.default_rng(7)
    for dt in (np.float32, np.float64):
        a, b, c = (rng.random((40, 50)).astype(dt) for _ in range(3))
        a[::5], c[1::7] = b[::5], a[1::7]
        ref = np.median(np.stack([a, b, c]), axis=0)
        m = median3(a, b, c)
        assert m.dtype == ref.dtype and np.array_equal(m, ref)
