"""Packing-fraction measures against closed forms and constructed piles."""
import math

import numpy as np
import pytest

from ftlab.sim.measure import eta_height, eta_region, sphere_region_volume, top_height
from ftlab.sim.state import State


def test_sphere_region_volume_closed_forms():
    r = 1.0
    V = 4 / 3 * math.pi
    # wholly inside / outside
    v = sphere_region_volume([[0, 0, 0], [10, 0, 0]], [r, r], -5, 5, 3)
    assert v[0] == pytest.approx(V, rel=1e-14) and v[1] == 0
    # cut by a plane through the centre: half
    assert sphere_region_volume([[0, 0, 0]], [r], 0, 5, 3)[0] == pytest.approx(V / 2, rel=1e-14)
    # coaxial with a narrower cylinder a < r: V = 4 pi/3 (r^3 - (r^2 - a^2)^1.5)
    for a in (0.3, 0.7, 0.95):
        exact = 4 * math.pi / 3 * (r**3 - (r * r - a * a) ** 1.5)
        assert sphere_region_volume([[0, 0, 0]], [r], -5, 5, a)[0] == pytest.approx(exact, rel=1e-7)
    # centre on the cylinder surface of a huge cylinder: half the sphere
    Rb = 1e4
    assert sphere_region_volume([[Rb, 0, 0]], [r], -5, 5, Rb)[0] == pytest.approx(V / 2, rel=1e-4)


def test_sphere_region_volume_matches_monte_carlo_for_an_off_axis_sphere():
    # Independent reference: 2e6 uniform points in the sphere's bounding box.
    rng = np.random.default_rng(0)
    c, r, z0, z1, R = np.array([0.8, 0.3, 0.2]), 0.6, 0.0, 1.0, 1.0
    p = c + r * (2 * rng.random((2_000_000, 3)) - 1)
    inside = ((p - c) ** 2).sum(1) < r * r
    reg = (np.hypot(p[:, 0], p[:, 1]) <= R) & (p[:, 2] >= z0) & (p[:, 2] <= z1)
    mc = (inside & reg).mean() * (2 * r) ** 3
    err = (2 * r) ** 3 * math.sqrt(mc / (2 * r) ** 3 / 2e6)
    assert sphere_region_volume([c], [r], z0, z1, R)[0] == pytest.approx(mc, abs=4 * err)


def test_eta_of_a_constructed_simple_cubic_column():
    # A simple cubic stack of spheres of diameter d in a square column that
    # fits in the tube: eta_region in the interior = pi/6 (the sc packing
    # fraction) for a region that is a whole number of cells high, centred on
    # the lattice; the top surface = highest sphere top.
    d = 1.0
    g = np.arange(-3, 4) * d
    z = np.arange(12) * d + d / 2
    X, Y, Z = np.meshgrid(g, g, z, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    st = State.spheres(pos, d / 2, 1.0)
    assert top_height(st, tube_radius=5.0) == pytest.approx(12.0)
    # square region approximated by a disc would not be exact; use a tall slab
    # over the whole lattice via the cylinder that holds every sphere: the
    # material per unit height is 49 spheres per d
    v = eta_region(st, 2.0, 10.0, 10.0) * math.pi * 100 * 8.0
    assert v == pytest.approx(49 * 8 * math.pi / 6, rel=1e-12)
    eh = eta_height(st, tube_radius=5.0)
    assert eh == pytest.approx(len(pos) * math.pi / 6 / (math.pi * 25 * 12.0), rel=1e-12)


def test_pile_summary_in_a_tube_too_narrow_for_a_core():
    # A single file of 20 touching spheres (d = 1) in a tube of R = 1.9 d:
    # R <= 2d leaves no core region, so eta_core is absent (it raised
    # "eta_region: need r_max > 0" before); eta_slab over [4d, 16d] holds 12
    # whole spheres: (12 pi/6) / (pi 3.61 * 12) = 1 / 21.66 (constructed).
    from ftlab.sim.measure import pile_summary

    pos = np.column_stack([np.zeros(20), np.zeros(20), np.arange(20) + 0.5])
    st = State.spheres(pos, 0.5, 1.0)
    out = pile_summary(st, 1.9, d=1.0)
    assert "eta_core" not in out
    assert out["eta_slab"] == pytest.approx(1 / 21.66, rel=1e-12)
