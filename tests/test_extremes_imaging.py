"""Numerical stability at the extremes, the imaging chain (exposure, tilt): the rows of
docs/stability.md that no other test pins.

Each test drives ftlab to one extreme and asserts either a number against an
independent reference (analytic, conservation, the renderer's geometric
truth) or the specific error / quality flag ftlab must give there. Tests
marked ``xfail(strict=True)`` state how ftlab *should* behave where it does
not yet (reported to the lead). Small on purpose.
"""
from __future__ import annotations


import numpy as np
import pytest

from ftlab.errors import InputError

SIZE = (320, 256)  # small frames: fast, and the detector's flags still work


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def _measure(**kw):
    from ftlab.imaging import synth
    from ftlab.imaging.interfaces import measure_interfaces
    from ftlab.imaging.io import decode
    from ftlab.imaging.tube import detect_tube

    cfg = synth.SceneConfig(image_size=SIZE, **kw)
    scene = synth.make_scene(cfg, seed=5)
    img, tr = synth.render_frame(scene, rng=np.random.default_rng(1))
    grey, why = decode(img)
    assert why == ""
    geo = detect_tube(grey)
    return measure_interfaces(grey, geo), tr, geo


def test_dark_frame_is_flagged_or_right():
    # panel at 5 % of full scale (underexposed, 8 bit): the meniscus is still
    # within the 0.3 px budget of the renderer's geometric truth (measured
    # 0.12 px); the bed is either within budget or flagged (it is flagged
    # 'textured_water': the dark frame's noise looks like texture).
    m, tr, _ = _measure(panel_level=0.05)
    assert m["water_ok"] and abs(m["water_row_px"] - tr["water_row_px"]) <= 0.3
    assert (not m["grain_ok"]) or abs(m["grain_row_px"] - tr["grain_row_px"]) <= 0.3
    assert m["grain_ok"] or m["grain_flag"]


def test_saturated_frame_is_flagged_or_right():
    # Reference: the renderer's geometric truth; budget 0.3 px as for every
    # degraded frame (tests/test_imaging.py::test_degraded_frames_are_flagged_or_right).
    m, tr, _ = _measure(panel_level=1.5)
    assert "saturated" in m["grain_flag"]  # 65 % of the pixels clipped at 255
    assert (not m["grain_ok"]) or abs(m["grain_row_px"] - tr["grain_row_px"]) <= 0.3, m
    assert (not m["water_ok"]) or abs(m["water_row_px"] - tr["water_row_px"]) <= 0.3, m


def test_tilt_over_one_degree_is_measured_and_over_three_refused():
    # 2 deg: the tube's slope is measured (reference: the renderer rotates
    # the scene by +2 deg, the edges lean by -2 deg) and both interfaces stay
    # within 0.3 px of the truth; 4 deg: refused by name.
    from ftlab.imaging import synth
    from ftlab.imaging.io import decode
    from ftlab.imaging.tube import detect_tube

    m, tr, geo = _measure(tilt_deg=2.0)
    assert geo.tilt_deg == pytest.approx(-2.0, abs=0.05)
    assert m["grain_ok"] and abs(m["grain_row_px"] - tr["grain_row_px"]) <= 0.3
    assert m["water_ok"] and abs(m["water_row_px"] - tr["water_row_px"]) <= 0.3
    scene = synth.make_scene(synth.SceneConfig(image_size=SIZE, tilt_deg=4.0), seed=5)
    img, _ = synth.render_frame(scene, rng=np.random.default_rng(1))
    with pytest.raises(InputError, match=r"the tube looks tilted by -4\.0 deg; straighten the camera"):
        detect_tube(decode(img)[0])
