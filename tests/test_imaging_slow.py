"""Imaging at full size and over whole series (``pytest -m slow``).

References: the renderer's truth from the geometry it draws; the rendered
eta(n) is the paper's Mehta law, so eta from pixels must return it.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from ftlab.imaging import cycles_from_heights, process_frames, synth
from ftlab.imaging.interfaces import measure_interfaces
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("raise_on_fp")]  # conftest: FP trouble raises, per test




@pytest.mark.parametrize("noise", [0.005, 0.01, 0.02])
@pytest.mark.parametrize("blur", [0.6, 1.0, 1.5])
@pytest.mark.parametrize("tilt", [0.0, 0.9])
def test_full_size_accuracy(noise, blur, tilt):
    cfg = synth.SceneConfig(image_size=(1280, 1024), noise=noise, blur_px=blur, tilt_deg=tilt)
    scene = synth.make_scene(cfg, seed=11, max_rise_px=5)
    rng = np.random.default_rng(3)
    geo, m, t = None, [], []
    for k in range(6):
        img, tr = synth.render_frame(scene, 0.41 * k, 0.29 * k, rng=rng)
        g = decode(img)[0]
        geo = geo or detect_tube(g)
        m.append(measure_interfaces(g, geo))
        t.append(tr)
    m, t = pd.DataFrame(m), pd.DataFrame(t)
    assert m.grain_ok.all() and m.water_ok.all()
    for col in ("grain_row_px", "water_row_px"):
        e = m[col] - t[col]
        # issue 3: absolute <= 0.3 px, frame-to-frame displacement <= 0.05 px RMS
        assert e.abs().max() <= 0.3, (col, e.tolist())
        assert math.sqrt((e.diff().dropna() ** 2).mean()) <= 0.05, (col, e.tolist())


@pytest.mark.parametrize("start,params", [("loose", (0.592, 0.019, 3.5)), ("dense", (0.596, -0.021, 3.4))])
def test_twenty_cycles_return_the_rendered_law(tmp_path, start, params):
    inf, d, tau = params
    n = np.arange(21)
    eta = inf - d * np.exp(-n / tau)
    r = synth.render_series(tmp_path, eta, frames_per_cycle=10, image_size=(640, 512), seed=5,
                            ice_cloudiness=0.8)
    df = process_frames(tmp_path, times=r["times_csv"], temperature=r["temperature_csv"], tube_outer_mm=22.0)
    truth = r["truth"]
    # cloudy ice on every frozen frame: flagged, never a confident wrong row
    assert not df.grain_ok[truth.degraded].any()
    ok = df.grain_ok
    assert (df.grain_row_px[ok] - truth.grain_row_px[ok]).abs().max() <= 0.3
    e = cycles_from_heights(df, grain_mass_g=r["calibration"]["grain_mass_g"], h0_mm=60.0)
    np.testing.assert_allclose(e.eta, eta, atol=2e-4)
