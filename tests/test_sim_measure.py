"""Packing-fraction measures against closed forms and constructed piles."""
import math

import numpy as np
import pytest

from ftlab.sim.measure import (eta_height, eta_region, side_profile, sphere_region_volume, top_height,
                               top_height_cells)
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
    # the lattice; analyze.py's cell top surface = highest sphere top.
    d = 1.0
    g = np.arange(-3, 4) * d
    z = np.arange(12) * d + d / 2
    X, Y, Z = np.meshgrid(g, g, z, indexing="ij")
    pos = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    st = State.spheres(pos, d / 2, 1.0)
    assert top_height_cells(st, tube_radius=5.0) == pytest.approx(12.0)
    # square region approximated by a disc would not be exact; use a tall slab
    # over the whole lattice via the cylinder that holds every sphere: the
    # material per unit height is 49 spheres per d
    v = eta_region(st, 2.0, 10.0, 10.0) * math.pi * 100 * 8.0
    assert v == pytest.approx(49 * 8 * math.pi / 6, rel=1e-12)


def _lattice_filling_the_tube(r=0.5, R=5.0, layers=8):
    """Square-lattice columns of touching spheres (radius r) at x = odd multiples
    of r, y = even multiples of r, every centre within R - r of the axis: seen
    along y, the top layer's silhouette covers the whole inner width [-R, R]
    with one semicircle per column (R = 10 r: x = +-r, +-3r, ..., +-9r)."""
    xs = np.arange(-9, 10, 2) * r
    ys = np.arange(-8, 9, 2) * r
    pts = [(x, y) for x in xs for y in ys if math.hypot(x, y) <= R - r + 1e-12]
    z = r + 2 * r * np.arange(layers)
    pos = np.array([(x, y, zz) for (x, y) in pts for zz in z])
    return pos, z[-1]


def test_eta_height_is_the_grain_volume_over_the_hand_computed_cylinder():
    # Hand computation: the silhouette over [-R, R] is 10 semicircles of radius
    # r on top of the last layer's centres z_top, whose mean height over their
    # width is pi r / 4, so H = z_top + pi r / 4 and
    # eta = N (4/3) pi r^3 / (pi R^2 H), the tube's full cross-section.
    r, R = 0.5, 5.0
    pos, z_top = _lattice_filling_the_tube(r, R)
    st = State.spheres(pos, r, 1.0)
    H = z_top + math.pi * r / 4
    eta = len(pos) * 4 / 3 * math.pi * r**3 / (math.pi * R**2 * H)
    # midpoint rule on the semicircles: error grows as step^1.5 (edges of sqrt), measured
    # 2.1e-5 r at step d/512 and 1.3e-3 r at the default d/32
    assert top_height(st, R, views=1, step=2 * r / 512) == pytest.approx(H, abs=3e-5 * r)
    assert eta_height(st, R, views=1, step=2 * r / 512) == pytest.approx(eta, rel=1e-5)
    # the default columns (d/32)
    assert top_height(st, R, views=1) == pytest.approx(H, abs=2e-3 * r)


def test_eta_height_includes_the_wall_layer():
    # Take the top grain off the two wall columns (x = +-9r, y = 0): over their
    # two 2r-wide strips of the 20r width the camera sees the layer below, 2r
    # lower, so H = z_top + pi r/4 - 2r (4r / 20r) (hand computed). A height
    # that left the wall layer out (analyze.py's cells) would not move.
    r, R = 0.5, 5.0
    pos, z_top = _lattice_filling_the_tube(r, R)
    drop = (np.abs(np.abs(pos[:, 0]) - 9 * r) < 1e-9) & (np.abs(pos[:, 2] - z_top) < 1e-9)
    assert drop.sum() == 2
    st = State.spheres(pos[~drop], r, 1.0)
    H = z_top + math.pi * r / 4 - 2 * r * (4 * r) / (2 * R)
    assert top_height(st, R, views=1, step=2 * r / 512) == pytest.approx(H, abs=3e-5 * r)
    assert top_height_cells(st, R) == pytest.approx(z_top + r)


def test_side_profile_is_the_highest_grain_along_the_line_of_sight():
    # two grains one behind the other (same x, different y): the column sees
    # the higher one; at u = x + r/2 its top is z + sqrt(r^2 - r^2/4) (circle).
    st = State.spheres([[0.0, -2.0, 1.0], [0.0, 2.0, 3.0]], 0.5, 1.0)
    u, h = side_profile(st, 5.0, azimuth=0.0, step=0.25)
    i = int(np.argmin(np.abs(u - 0.25)))
    assert h[i] == pytest.approx(3.0 + math.sqrt(0.25 - u[i] ** 2), rel=1e-12)
    assert np.isnan(h[np.abs(u) > 0.5]).all()  # uncovered columns: no bed top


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
