"""Numerical stability at the extremes, the freeze–thaw protocol (void dilation): the rows of
docs/stability.md that no other test pins.

Each test drives ftlab to one extreme and asserts either a number against an
independent reference (analytic, conservation, the renderer's geometric
truth) or the specific error / quality flag ftlab must give there. Tests
marked ``xfail(strict=True)`` state how ftlab *should* behave where it does
not yet (reported to the lead). Small on purpose.
"""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

from ftlab.errors import InputError, NumericalError

D = 1e-3  # grain diameter, m


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


_FT_SCENE = """
name = "ft_extreme"
seed = 3
[container]
kind = "cylinder"
diameter = 0.005
[grains]
count = 80
diameter = 0.001
density = 2500.0
[contact]
kn = 5000.0
restitution = 0.5
friction = 0.5
"""


@pytest.fixture(scope="module")
def tiny_pile():
    """80 grains in a 5 mm tube: a jittered simple-cubic column (no overlap
    by construction) collapsed under gravity."""
    from conftest import collapsed_lattice_pile

    from ftlab.sim.scene import scene_from_dict

    sc = scene_from_dict(tomllib.loads(_FT_SCENE))
    return sc, collapsed_lattice_pile(sc, 80, 2.5e-3)


def _cycle(tiny_pile, dilation):
    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.measure import top_height

    sc, pile = tiny_pile
    cfg = FT.FreezeThawConfig.from_table(dict(
        freeze_steps=2500, hold_steps=500, thaw_steps=2000, settle_chunk=2500, settle_max_steps=5000,
        settle_ke=1e-5, ramp_chunk=100, bulk_margin=1.0, threads=1, dilation=dilation))
    out, info = FT.run_cycle(pile, sc, cfg, threads=1)
    return out, info, top_height(pile, sc.tube_radius)


def test_dilation_outside_one_to_two_is_refused():
    # the lower end (0.9) is pinned in test_freeze_thaw.py::test_config_validation;
    # the upper end of the documented range [1, 2] is refused the same way.
    from ftlab.sim import freeze_thaw as FT

    with pytest.raises(InputError, match=r"key 'dilation' is 2\.5; expected a linear factor in \[1, 2\]"):
        FT.FreezeThawConfig.from_table({"dilation": 2.5})


@pytest.mark.parametrize("dilation", [1.0, 1.5])
def test_dilation_one_does_nothing_and_large_dilation_stays_bounded(tiny_pile, dilation):
    out, info, H0 = _cycle(tiny_pile, dilation)
    sc, pile = tiny_pile
    # conservation: the same grains come back, all finite and in the tube
    assert out.n == pile.n and sorted(out.id) == sorted(pile.id)
    assert np.isfinite(out.pos).all()
    rho = np.hypot(out.pos[:, 0], out.pos[:, 1])
    assert (rho + out.radius < sc.tube_radius + 0.01 * D).all()
    if dilation == 1.0:
        # the void radii never change (factor 1 throughout), and the voids
        # are inserted without overlap: the pile is not raised (measured 1e-3 mm)
        assert abs(info["rise_mm"]) < 0.01
    else:
        # Reference: an affine dilation by F of a pile of height H raises it by
        # (F - 1) H; voids fill only part of the pores, so the rise is at least
        # 20 % of that; at F = 1.5 the top grains are also thrown up a little
        # (measured 1.32 mm and, after a change of rounding, 2.27 mm, of an
        # affine 2.2-2.3 mm), so bounded means below 1.5 x affine: a blow-up
        # would send grains out of the pile entirely
        affine = (dilation - 1.0) * H0 * 1e3
        assert 0.2 * affine < info["rise_mm"] < 1.5 * affine


def test_ice_that_crushes_the_pile_stops_naming_the_protocol_keys(tiny_pile):
    # Constructed extreme: the largest dilation allowed (2.0) reached in 100
    # steps drives grains deeper into each other and the wall than the void
    # phase allows (0.2 d): the run stops with the protocol's knobs named, not
    # with advice about the time step, and no NaN is passed on.
    from ftlab.sim import freeze_thaw as FT

    sc, pile = tiny_pile
    cfg = FT.FreezeThawConfig.from_table(dict(
        freeze_steps=100, hold_steps=0, thaw_steps=100, settle_chunk=2500, settle_max_steps=2500,
        settle_ke=1e-5, ramp_chunk=10, bulk_margin=1.0, threads=1, dilation=2.0))
    with pytest.raises(NumericalError, match=r"during the freeze .*freeze_thaw\.dilation"):
        FT.run_cycle(pile, sc, cfg, threads=1)
