"""Voronoi cell volumes from scipy's qhull Delaunay triangulation (vectorised).

The Voronoi face between points i and j is the polygon of the circumcentres
of the tetrahedra around the Delaunay edge ij; its edges are dual to the
Delaunay triangles ijk. Each interior triangle (a, b, k), shared by the
tetrahedra t and t', gives the Voronoi edge c_t' -> c_t. For each of its three
point pairs (i, j) the edge is oriented counter-clockwise about e = p_j - p_i
(its direction is +-(e x (p_k - p_i)), the triangle's normal), and adds

    dV = (1/12) [(c_tail - m) x (c_head - m)] . e ,   m = (p_i + p_j)/2,

to both V_i and V_j: the pyramid (height |e|/2) over the slice of the face
that the edge cuts out seen from m. Summing over all triangles gives
V_i = sum_j A_ij |e_ij| / 6, exact for bounded cells, in O(n) vectorised
NumPy. Degenerate (co-spherical) inputs such as lattices are handled: qhull's
triangulated facets of zero volume get their circumcentre from the facet's
lifted hyperplane (``equations``), which is exact for co-spherical groups.
"""
from __future__ import annotations

import numpy as np

_OTHERS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])


def circumcenters(P: np.ndarray, tri) -> np.ndarray:
    """Circumcentres (n_simplex, 3) of the tetrahedra of a scipy Delaunay."""
    T = P[tri.simplices]
    a = T[:, 0]
    u = T[:, 1] - a
    v = T[:, 2] - a
    w = T[:, 3] - a
    vw = np.cross(v, w)
    det = np.einsum("ij,ij->i", u, vw)
    num = (np.einsum("ij,ij->i", u, u)[:, None] * vw
           + np.einsum("ij,ij->i", v, v)[:, None] * np.cross(w, u)
           + np.einsum("ij,ij->i", w, w)[:, None] * np.cross(u, v))
    scale3 = (np.einsum("ij,ij->i", u, u) * np.einsum("ij,ij->i", v, v)
              * np.einsum("ij,ij->i", w, w)) ** 0.5
    good = np.abs(det) > 1e-9 * scale3
    c = np.empty_like(a)
    c[good] = a[good] + num[good] / (2.0 * det[good, None])
    bad = ~good
    if np.any(bad):
        # flat tetrahedra from a triangulated co-spherical facet: the centre of
        # the facet's sphere, from its hyperplane on the (scaled) paraboloid
        eq = tri.equations[bad]
        c[bad] = -eq[:, :3] / (2.0 * eq[:, 3:4] * tri.paraboloid_scale)
    return c


def delaunay_volumes(P: np.ndarray, tri, centers: np.ndarray, n_cells: int, with_faces: bool = True,
                     area_tol: float = 0.0):
    """Volumes (and face counts) of the Voronoi cells of points 0..n_cells-1.

    Returns ``vol (n_cells,)``, ``nface (n_cells,)`` (faces of area > area_tol;
    -1 when not asked) and ``open_ (n_cells,)`` True where the cell touches the
    convex hull (unbounded: its volume is meaningless).
    """
    S = tri.simplices
    NB = tri.neighbors
    n = P.shape[0]
    t_idx, m_idx = np.nonzero(NB > np.arange(len(S))[:, None])
    nb = NB[t_idx, m_idx]
    tri3 = S[t_idx[:, None], _OTHERS[m_idx]]
    head = centers[t_idx]
    tail = centers[nb]
    delta = head - tail
    vol = np.zeros(n)
    keys = []
    areas = []
    for a, b, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
        i = tri3[:, a]
        j = tri3[:, b]
        pi = P[i]
        e = P[j] - pi
        u = P[tri3[:, k]] - pi
        s = np.sign(np.einsum("ij,ij->i", delta, np.cross(e, u)))
        m = pi + 0.5 * e
        w = s * np.einsum("ij,ij->i", np.cross(tail - m, head - m), e) / 12.0
        vol += np.bincount(i, w, minlength=n) + np.bincount(j, w, minlength=n)
        if with_faces:
            sel = (i < n_cells) | (j < n_cells)
            lo = np.minimum(i, j)[sel].astype(np.int64)
            hi = np.maximum(i, j)[sel].astype(np.int64)
            keys.append(lo * n + hi)
            areas.append(6.0 * w[sel] / np.sqrt(np.einsum("ij,ij->i", e[sel], e[sel])))
    # cells touching the hull: a triangle with no second tetrahedron
    ht, hm = np.nonzero(NB < 0)
    hull_pts = S[ht[:, None], _OTHERS[hm]].ravel()
    open_ = np.zeros(n, bool)
    open_[hull_pts] = True
    nface = np.full(n_cells, -1, np.int64)
    if with_faces:
        keys = np.concatenate(keys)
        areas = np.concatenate(areas)
        uk, inv = np.unique(keys, return_inverse=True)
        face_area = np.bincount(inv, areas)
        real = face_area > area_tol
        lo = uk[real] // n
        hi = uk[real] % n
        cnt = np.bincount(lo, minlength=n) + np.bincount(hi, minlength=n)
        nface = cnt[:n_cells].astype(np.int64)
    return vol[:n_cells], nface, open_[:n_cells]
