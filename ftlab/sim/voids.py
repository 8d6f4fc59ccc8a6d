"""Void ("ice") spheres in the pores of a grain pile, and the links between them.

The freeze–thaw protocol (``ftlab.sim.freeze_thaw``) fills the pores of the pile
with void spheres of water density before each freeze.  This module finds them:

1. **Pores.**  The grain centres are tessellated (Delaunay, ``scipy.spatial``).
   Each tetrahedron is one pore; its void sits at the circumcentre, the vertex
   of the Voronoi diagram shared by the four grains (the paper's "void
   positions obtained by Voronoi tessellation").
2. **Radius.**  The largest sphere at that centre that overlaps no grain:
   ``r_max = min_j (|c - x_j| - a_j)`` over the grains near ``c`` (for equal
   grains, circumradius − a, by the empty-circumsphere property of Delaunay
   tetrahedra; for unequal grains it is computed against the nearest grains,
   so it stays overlap-free).  The void gets ``fraction * r_max``.
3. **Where.**  A void is kept if it lies wholly inside the tube
   (``sqrt(x² + y²) + r <= R``), above the bottom (``z - r >= z_bottom``) and
   under the pile's top surface (``z + r <= z_top``), and if
   ``r >= min_radius``.  The water layer above the pile gets **no** voids: ice
   there is free to grow upwards and, in this model, pushes on no grain (its
   weight, about 0.1 % of the pile's per grain diameter of water, is
   neglected).
4. **Merging (optional).**  Delaunay splits one irregular pore into several
   tetrahedra whose circumcentres nearly coincide.  With ``merge_distance > 0``
   voids whose centres are closer than that are merged greedily, the larger
   one kept; this is the knob for the void count per grain.  With
   ``target_count`` the merge distance is found by bisection so that the
   count comes as close to the target as the greedy merge allows.
5. **Links.**  Two voids that overlap at insertion (``|c_i - c_j| < r_i + r_j``)
   are linked by a spring whose rest length is their distance at insertion, so
   that the ice network does not collapse as it grows.

Everything is vectorised (numpy/scipy); the paper's pile (1850 grains,
≈ 9000 voids) takes a few tens of milliseconds.

Reference: the paper's simulation section (``shared/paper/freeze_thaw_brlp.tex``),
and the "void expansion method" of Schenker, Filser & Gauckler (2010,
arXiv:1002.3259).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from ftlab.errors import InputError
from ftlab.sim.state import spatial_order

__all__ = ["Voids", "find_voids", "find_links", "pile_top"]


@dataclass(frozen=True)
class Voids:
    """Void spheres found in the pores of a pile.

    Attributes
    ----------
    centres : (M, 3) float64, m
    radii : (M,) float64, m (already multiplied by ``fraction``)
    grains : (M, 4) int64
        The four grains of the tetrahedron each void sits in.
    links : (L, 2) int64
        Index pairs (into the voids, i < j) of voids that overlap.
    rest : (L,) float64, m
        Distance between the linked centres at insertion.
    n_tetrahedra : int
        Delaunay tetrahedra of the grain centres (before any selection).
    min_gap : float, m
        Smallest ``|c - x_j| - a_j - r`` over voids and nearby grains (≥ 0 up
        to round-off: no void overlaps a grain at insertion).
    """

    centres: np.ndarray
    radii: np.ndarray
    grains: np.ndarray
    links: np.ndarray
    rest: np.ndarray
    n_tetrahedra: int
    min_gap: float
    merge_distance: float = 0.0  # m, the merge distance used (bisected with target_count)

    @property
    def n(self) -> int:
        return int(len(self.radii))


def pile_top(pos, radius, tube_radius, cell=None):
    """Height of the pile's top surface, m.

    The tube's cross-section is cut into square columns of side ``cell``
    (default: the mean grain diameter); in every column whose centre lies at
    least one cell inside the wall, the highest grain top ``z + a`` is taken;
    the surface is the mean of those column tops.  This is the top an
    observer sees from the side, averaged over the cross-section, and the
    same rule as the LAMMPS peer's ``pile_top`` (its ``analyze.py``).

    Parameters
    ----------
    pos : (N, 3) float, m
    radius : (N,) float, m
    tube_radius : float, m
    cell : float, m, optional

    Returns
    -------
    float, m
    """
    pos = np.asarray(pos, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    if len(pos) == 0:
        raise InputError("pile_top: the pile has no grains")
    d = float(2.0 * radius.mean()) if cell is None else float(cell)
    ix = np.floor(pos[:, 0] / d).astype(np.int64)
    iy = np.floor(pos[:, 1] / d).astype(np.int64)
    keep = np.hypot((ix + 0.5) * d, (iy + 0.5) * d) <= tube_radius - d
    if not keep.any():  # a tube narrower than two cells: use the highest grain
        return float((pos[:, 2] + radius).max())
    ix, iy = ix[keep], iy[keep]
    top = pos[keep, 2] + radius[keep]
    key = (ix - ix.min()) * (iy.max() - iy.min() + 1) + (iy - iy.min())
    order = np.lexsort((top, key))
    key, top = key[order], top[order]
    last = np.r_[key[1:] != key[:-1], True]
    return float(top[last].mean())


def _circumcentres(p, simplices):
    """Circumcentres and a degeneracy mask of the tetrahedra (vectorised)."""
    a = p[simplices[:, 1:]] - p[simplices[:, :1]]          # (T, 3, 3)
    b = 0.5 * np.einsum("tij,tij->ti", a, a)                 # (T, 3)
    det = np.linalg.det(a)
    scale = np.einsum("tij,tij->t", a, a) ** 1.5 / 3.0 ** 1.5 + 1e-300
    ok = np.abs(det) > 1e-10 * scale
    x = np.zeros((len(simplices), 3))
    if ok.any():
        x[ok] = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]
    return p[simplices[:, 0]] + x, ok


def find_voids(pos, radius, tube_radius, z_top, *, z_bottom=0.0, fraction=1.0,
               min_radius=0.0, merge_distance=0.0, link=True, target_count=0):
    """Place void spheres in the pores of a pile in a tube.

    Parameters
    ----------
    pos : (N, 3) float, m
        Grain centres; the tube axis is the z axis.
    radius : (N,) float, m
        Grain radii.
    tube_radius : float, m
        Inner radius of the tube.
    z_top : float, m
        The pile's top surface (e.g. :func:`pile_top`); voids stay under it.
    z_bottom : float, m
        The tube's floor.
    fraction : float in (0, 1]
        Void radius as a fraction of the largest radius that fits.
    min_radius : float, m
        Smaller voids are dropped (after ``fraction`` is applied).
    merge_distance : float, m
        Voids whose centres are closer than this are merged (the larger kept);
        0 keeps one void per tetrahedron.
    link : bool
        Also find the links between overlapping voids.
    target_count : int
        > 0: ignore ``merge_distance`` and bisect it (between 0 and the mean
        grain diameter) so that the number of voids after the merge is the
        closest to this that the bisection finds (the count is a
        non-increasing step function of the distance, up to the greedy
        order); the distance used is ``Voids.merge_distance``.  A target
        above the unmerged count gives the unmerged voids.

    Returns
    -------
    Voids
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InputError(f"find_voids: positions must have shape (N, 3); got {pos.shape}")
    if radius.shape != (len(pos),):
        raise InputError(f"find_voids: radii must have shape ({len(pos)},); got {radius.shape}")
    if len(pos) < 5:
        raise InputError(f"find_voids: need at least 5 grains to tessellate; got {len(pos)}")
    if not 0.0 < fraction <= 1.0:
        raise InputError(f"find_voids: fraction must be in (0, 1]; got {fraction}")
    tri = Delaunay(pos)
    simp = tri.simplices.astype(np.int64)
    cen, ok = _circumcentres(pos, simp)
    cen, simp = cen[ok], simp[ok]
    # largest radius that overlaps no grain: check the nearest grains by
    # centre distance; k = 12 covers unequal grains (equal grains need only
    # the four of the tetrahedron, by the empty-circumsphere property)
    tree = cKDTree(pos)
    k = min(12, len(pos))
    dist, idx = tree.query(cen, k=k)
    gap = dist - radius[idx]
    rmax = gap.min(axis=1)
    r = fraction * rmax
    rho = np.hypot(cen[:, 0], cen[:, 1])
    keep = ((r > 0.0) & (r >= min_radius) & (rho + r <= tube_radius)
            & (cen[:, 2] - r >= z_bottom) & (cen[:, 2] + r <= z_top))
    cen, r, simp, rmax = cen[keep], r[keep], simp[keep], rmax[keep]
    if target_count > 0 and len(r) > 1:
        merge_distance = _bisect_merge(cen, r, int(target_count), float(2.0 * radius.mean()))
    if merge_distance > 0.0 and len(r) > 1:
        alive = _merge(cen, r, merge_distance)
        cen, r, simp, rmax = cen[alive], r[alive], simp[alive], rmax[alive]
    if len(r) and np.ptp(radius) > 1e-9 * radius.max():
        # unequal grains: check against *all* grains within reach, not only
        # the k nearest centres (a big grain may sit farther out)
        nb = tree.query_ball_point(cen, rmax + radius.max() * (1 + 1e-9))
        min_gap = np.inf
        for v, js in enumerate(nb):
            js = np.asarray(js, dtype=np.int64)
            g = np.linalg.norm(pos[js] - cen[v], axis=1) - radius[js] - r[v]
            min_gap = min(min_gap, float(g.min()))
    elif len(r):
        # equal grains: the nearest centre is the nearest surface
        min_gap = float((tree.query(cen, k=1)[0] - radius[0] - r).min())
    else:
        min_gap = np.inf
    # voids in cell order (neighbours close in memory: the DEM's gathers hit
    # the cache), then the links of that order
    order = spatial_order(cen, 2.0 * float(radius.max()))
    cen, r, simp = cen[order], r[order], simp[order]
    links, rest = find_links(cen, r) if link else (np.zeros((0, 2), np.int64), np.zeros(0))
    return Voids(centres=cen, radii=r, grains=simp, links=links, rest=rest,
                 n_tetrahedra=int(len(tri.simplices)), min_gap=float(min_gap),
                 merge_distance=float(merge_distance))


def _bisect_merge(cen, r, target, dmax, iters=40, rtol=1e-3):
    """The merge distance in [0, dmax] whose greedy merge (`_merge`) leaves
    the count closest to ``target`` (bisection on the non-increasing count;
    stops within ``rtol`` of the target or after ``iters`` halvings)."""
    if len(r) <= target:
        return 0.0
    lo, hi = 0.0, float(dmax)
    best_d, best_err = 0.0, len(r) - target
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        cnt = int(_merge(cen, r, mid).sum())
        if abs(cnt - target) < best_err:
            best_d, best_err = mid, abs(cnt - target)
        if best_err <= rtol * target:
            break
        if cnt > target:
            lo = mid
        else:
            hi = mid
    return best_d


def _merge(cen, r, dmin):
    """Greedy merge: visit voids from the largest down; each kept void removes
    the not-yet-visited voids whose centres lie within ``dmin`` of its own."""
    order = np.argsort(-r, kind="stable")
    pairs = cKDTree(cen).query_pairs(dmin, output_type="ndarray")
    alive = np.ones(len(r), bool)
    if len(pairs):
        nbrs = [[] for _ in range(len(r))]
        for i, j in pairs:
            nbrs[i].append(j)
            nbrs[j].append(i)
        for i in order:
            if alive[i]:
                alive[nbrs[i]] = False
    return alive


def find_links(centres, radii):
    """Pairs of spheres that overlap, and their distances.

    Parameters
    ----------
    centres : (M, 3) float, m
    radii : (M,) float, m

    Returns
    -------
    links : (L, 2) int64, i < j, sorted
    rest : (L,) float64, m — ``|c_i - c_j|`` (< r_i + r_j)
    """
    centres = np.asarray(centres, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    if len(radii) < 2:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    tree = cKDTree(centres)
    pr = tree.query_pairs(2.0 * radii.max(), output_type="ndarray").astype(np.int64)
    if len(pr) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    pr.sort(axis=1)
    dist = np.linalg.norm(centres[pr[:, 0]] - centres[pr[:, 1]], axis=1)
    m = dist < radii[pr[:, 0]] + radii[pr[:, 1]]
    pr, dist = pr[m], dist[m]
    o = np.lexsort((pr[:, 1], pr[:, 0]))
    return pr[o], dist[o]
