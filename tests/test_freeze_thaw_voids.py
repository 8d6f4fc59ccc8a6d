"""Void placement (ftlab.sim.voids): geometry checked against constructed truth.

No DEM here: packings are built by hand (an FCC lattice, whose pores are
known in closed form, and a jittered lattice in a tube), so these tests are
fast and independent of the engine.
"""
import numpy as np
import pytest

from ftlab.errors import InputError
from ftlab.sim.voids import find_links, find_voids, pile_top


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test

A = 0.5e-3          # grain radius, m
D = 2 * A


def fcc_block(n=6):
    """An FCC block of touching spheres (cube edge L = sqrt(2) d), its
    tetrahedral and octahedral hole centres, all shifted to sit around z = 10 d."""
    L = D * np.sqrt(2.0)
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.array(list(np.ndindex(n, n, n)), float)
    P = ((cells[:, None, :] + base[None]) * L).reshape(-1, 3)
    tet = ((cells[:, None, :] + 0.25 + 0.5 * np.array(list(np.ndindex(2, 2, 2)))[None]) * L).reshape(-1, 3)
    octa = ((cells[:, None, :] + np.array([[.5, .5, .5], [.5, 0, 0], [0, .5, 0], [0, 0, .5]])[None]) * L).reshape(-1, 3)
    shift = np.array([0, 0, 10 * D]) - P.mean(0)
    return P + shift, tet + shift, octa + shift, L


def test_fcc_pores_found_with_closed_form_radii():
    # Reference: in an FCC packing of touching spheres of radius a the
    # tetrahedral hole holds a sphere of radius (sqrt(6)/2 - 1) a = 0.2247 a
    # and the octahedral hole (sqrt(2) - 1) a = 0.4142 a; there are 2 tet and
    # 1 oct holes per sphere.  Qhull splits each octahedron into tetrahedra
    # with one common circumcentre, so a tiny merge distance leaves one void.
    P, tet, octa, L = fcc_block()
    v = find_voids(P, np.full(len(P), A), 1.0, 1.0, z_bottom=-1.0, merge_distance=0.01 * D,
                   link=False)
    centre = np.array([0, 0, 10 * D])
    inner = lambda X: (np.abs(X - centre) < 1.4 * L).all(1)  # noqa: E731  far from the block's faces
    from scipy.spatial import cKDTree

    tree = cKDTree(v.centres)
    for holes, r_ref in ((tet, (np.sqrt(6) / 2 - 1) * A), (octa, (np.sqrt(2) - 1) * A)):
        h = holes[inner(holes)]
        dist, idx = tree.query(h)
        assert dist.max() < 1e-9 * D                      # every hole found
        np.testing.assert_allclose(v.radii[idx], r_ref, rtol=1e-9)
    # no other void in the interior: interior voids = interior holes (2 + 1 per sphere)
    n_in = inner(v.centres).sum()
    assert n_in == inner(tet).sum() + inner(octa).sum()
    assert v.min_gap > -1e-12 * D


def jittered_pile(seed=0, R=3.5e-3, height=8e-3):
    """Grains on a simple-cubic lattice (spacing 1.06 d) with +-0.025 d jitter,
    inside a tube: no two overlap by construction."""
    rng = np.random.default_rng(seed)
    s = 1.06 * D
    g = np.arange(-R, R, s)
    X, Y, Z = np.meshgrid(g, g, np.arange(A, height, s), indexing="ij")
    P = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    P = P[np.hypot(P[:, 0], P[:, 1]) < R - A - 0.04 * D]
    P += rng.uniform(-0.025 * D, 0.025 * D, P.shape)
    return P, np.full(len(P), A), R


def test_voids_inside_tube_under_top_and_in_pores():
    P, r, R = jittered_pile()
    H = pile_top(P, r, R)
    v = find_voids(P, r, R, H)
    assert v.n > 0
    rho = np.hypot(v.centres[:, 0], v.centres[:, 1])
    # inside the tube, above the floor, under the top surface (definitions in find_voids)
    assert (rho + v.radii <= R * (1 + 1e-12)).all()
    assert (v.centres[:, 2] - v.radii >= -1e-15).all()
    assert (v.centres[:, 2] + v.radii <= H * (1 + 1e-12)).all()
    # no overlap with ANY grain, brute force over all pairs (tolerance 1e-9 d)
    gap = np.linalg.norm(v.centres[:, None, :] - P[None], axis=2) - r[None] - v.radii[:, None]
    assert gap.min() > -1e-9 * D
    # each void is as large as fits: it touches its nearest grain (max radius)
    np.testing.assert_allclose(gap.min(axis=1), 0.0, atol=1e-9 * D)
    assert abs(v.min_gap - gap.min()) < 1e-9 * D


def test_voids_unequal_grains_do_not_overlap():
    P, r, R = jittered_pile(seed=3)
    rng = np.random.default_rng(4)
    r = r * rng.uniform(0.93, 1.0, len(r))          # still non-overlapping (spacing 1.06 d)
    v = find_voids(P, r, R, pile_top(P, r, R), fraction=0.9)
    gap = np.linalg.norm(v.centres[:, None, :] - P[None], axis=2) - r[None] - v.radii[:, None]
    assert gap.min() > 0.0                          # fraction 0.9 leaves a strict gap
    # and the radius is exactly 0.9 of the largest that fits (brute force)
    np.testing.assert_allclose(v.radii, 0.9 * (gap + v.radii[:, None]).min(axis=1), rtol=1e-9)


def test_links_are_exactly_the_overlapping_pairs():
    P, r, R = jittered_pile(seed=1)
    v = find_voids(P, r, R, pile_top(P, r, R))
    c, rv = v.centres, v.radii
    dist = np.linalg.norm(c[:, None] - c[None], axis=2)
    ref = np.argwhere(np.triu(dist < rv[:, None] + rv[None], k=1))   # brute force, i < j
    assert v.links.shape == ref.shape
    assert (v.links == ref).all()
    np.testing.assert_allclose(v.rest, dist[ref[:, 0], ref[:, 1]], rtol=1e-12)
    assert (v.rest < rv[v.links[:, 0]] + rv[v.links[:, 1]]).all()


def test_find_links_two_spheres():
    # constructed: two spheres of radius 1 at distances 1.9 (overlap) and 2.1 (apart)
    i, d = find_links(np.array([[0, 0, 0], [1.9, 0, 0.0]]), np.array([1.0, 1.0]))
    assert i.tolist() == [[0, 1]] and d[0] == pytest.approx(1.9)
    i, d = find_links(np.array([[0, 0, 0], [2.1, 0, 0.0]]), np.array([1.0, 1.0]))
    assert len(i) == 0


def test_merge_reduces_count_and_keeps_largest():
    P, r, R = jittered_pile(seed=2)
    H = pile_top(P, r, R)
    v0 = find_voids(P, r, R, H)
    v1 = find_voids(P, r, R, H, merge_distance=0.2 * D)
    assert v1.n < v0.n
    # no two merged voids closer than the merge distance
    dist = np.linalg.norm(v1.centres[:, None] - v1.centres[None], axis=2)
    np.fill_diagonal(dist, np.inf)
    assert dist.min() >= 0.2 * D
    assert v1.radii.max() == v0.radii.max()       # the largest void always survives


def test_pile_top_of_a_flat_layer():
    # constructed: one flat layer of grains at z = a: the top surface is 2a
    x = np.arange(-3e-3, 3.01e-3, D)
    X, Y = np.meshgrid(x, x)
    P = np.c_[X.ravel(), Y.ravel(), np.full(X.size, A)]
    P = P[np.hypot(P[:, 0], P[:, 1]) < 4.5e-3]
    assert pile_top(P, np.full(len(P), A), 5e-3) == pytest.approx(2 * A, rel=1e-12)


def test_bad_input_names_the_problem():
    with pytest.raises(InputError, match=r"shape \(N, 3\)"):
        find_voids(np.zeros((10, 2)), np.ones(10), 1.0, 1.0)
    with pytest.raises(InputError, match="fraction"):
        find_voids(np.random.default_rng(0).random((10, 3)), np.full(10, 0.01), 1.0, 1.0, fraction=0)


def test_spatial_order_is_raster_order_of_cells():
    # Ground truth constructed here: a shuffled 6 x 5 x 4 lattice of spacing 1
    # (cell 1) comes back in raster order, x fastest, then y, then z.
    from ftlab.sim.state import spatial_order

    g = np.stack(np.meshgrid(np.arange(6), np.arange(5), np.arange(4), indexing="ij"), -1)
    pts = g.reshape(-1, 3).astype(float) + 0.5
    rng = np.random.default_rng(3)
    shuffled = pts[rng.permutation(len(pts))]
    got = shuffled[spatial_order(shuffled, 1.0)]
    want = pts[np.lexsort((pts[:, 0], pts[:, 1], pts[:, 2]))]
    np.testing.assert_array_equal(got, want)
    assert spatial_order(np.zeros((0, 3)), 1.0).shape == (0,)
