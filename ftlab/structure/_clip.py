"""numba kernels: convex polyhedra cut by planes (the clipping route).

A cell is built the way voro++ builds it: start from a box, cut it by the
bisector plane of every Delaunay neighbour, then by the container's walls.
Polyhedra are stored face by face: ``fa[f, :fn[f]]`` are the vertices of face
``f`` in counter-clockwise order seen from outside, ``fl[f]`` its label
(neighbour index >= 0, or one of the negative wall labels below).

Everything here takes plain arrays; ``ftlab.structure.tessellation`` owns
validation, units and errors.
"""
from __future__ import annotations

import numpy as np
from numba import njit

LABEL_BOTTOM = -1
LABEL_TOP = -2
LABEL_WALL = -3
# -4 .. -7: the side faces of the starting box

WALL_NONE = 0
WALL_PRISM = 1    # the cylinder as a regular M-gon prism (area matched)
WALL_TANGENT = 2  # voro++'s wall_cylinder: one tangent plane per cell

FLAG_BOTTOM = 1
FLAG_TOP = 2
FLAG_WALL = 4
FLAG_OVERFLOW = 8
FLAG_BOXSIDE = 16
FLAG_XSIDE = 32
FLAG_YSIDE = 64


@njit(cache=True)
def _init_box(fa, fn, fl, x0, x1, y0, y1, z0, z1):
    # bottom (-z), top (+z), x0 (-x), x1 (+x), y0 (-y), y1 (+y); outward CCW
    q = np.empty((6, 4, 3))
    q[0, 0] = (x0, y0, z0); q[0, 1] = (x0, y1, z0); q[0, 2] = (x1, y1, z0); q[0, 3] = (x1, y0, z0)
    q[1, 0] = (x0, y0, z1); q[1, 1] = (x1, y0, z1); q[1, 2] = (x1, y1, z1); q[1, 3] = (x0, y1, z1)
    q[2, 0] = (x0, y0, z0); q[2, 1] = (x0, y0, z1); q[2, 2] = (x0, y1, z1); q[2, 3] = (x0, y1, z0)
    q[3, 0] = (x1, y0, z0); q[3, 1] = (x1, y1, z0); q[3, 2] = (x1, y1, z1); q[3, 3] = (x1, y0, z1)
    q[4, 0] = (x0, y0, z0); q[4, 1] = (x1, y0, z0); q[4, 2] = (x1, y0, z1); q[4, 3] = (x0, y0, z1)
    q[5, 0] = (x0, y1, z0); q[5, 1] = (x0, y1, z1); q[5, 2] = (x1, y1, z1); q[5, 3] = (x1, y1, z0)
    for f in range(6):
        for k in range(4):
            for c in range(3):
                fa[f, k, c] = q[f, k, c]
        fn[f] = 4
    fl[0] = LABEL_BOTTOM
    fl[1] = LABEL_TOP
    fl[2] = -4
    fl[3] = -5
    fl[4] = -6
    fl[5] = -7
    return 6


@njit(cache=True)
def _bbox(fa, fn, bb, f):
    for c in range(3):
        lo = fa[f, 0, c]
        hi = lo
        for k in range(1, fn[f]):
            x = fa[f, k, c]
            if x < lo:
                lo = x
            elif x > hi:
                hi = x
        bb[f, 2 * c] = lo
        bb[f, 2 * c + 1] = hi


@njit(cache=True)
def _cut(fa, fn, fl, bb, nf, nx, ny, nz, d, label, eps, tmp, cap, ang, order):
    """Keep the part of the polyhedron (fa, fn, fl, nf) with n.x <= d, in place.

    ``bb[f]`` is the bounding box of face f (x0, x1, y0, y1, z0, z1): faces
    whose box lies inside the half-space are skipped without looking at their
    vertices. Returns the new face count (unchanged when the plane cuts
    nothing), or -1 on buffer overflow."""
    MF = fa.shape[0]
    MV = fa.shape[1]
    ncap = 0
    w = 0
    changed = False
    for f in range(nf):
        # farthest corner of the face's box along n
        far = ((bb[f, 1] if nx > 0 else bb[f, 0]) * nx + (bb[f, 3] if ny > 0 else bb[f, 2]) * ny
               + (bb[f, 5] if nz > 0 else bb[f, 4]) * nz - d)
        keep = True
        if far > eps:
            m = fn[f]
            n_out = 0
            for k in range(m):
                if fa[f, k, 0] * nx + fa[f, k, 1] * ny + fa[f, k, 2] * nz - d > eps:
                    n_out += 1
            if n_out == m:
                keep = False
                changed = True
            elif n_out > 0:
                changed = True
                k_out = 0
                prev = m - 1
                dprev = fa[f, prev, 0] * nx + fa[f, prev, 1] * ny + fa[f, prev, 2] * nz - d
                for k in range(m):
                    dk = fa[f, k, 0] * nx + fa[f, k, 1] * ny + fa[f, k, 2] * nz - d
                    pin = dprev <= eps
                    kin = dk <= eps
                    if pin != kin:
                        # canonical intersection: from the inside vertex to the outside one
                        if pin:
                            a = prev; da = dprev; b = k; db = dk
                        else:
                            a = k; da = dk; b = prev; db = dprev
                        t = da / (da - db)
                        if t < 0.0:
                            t = 0.0
                        elif t > 1.0:
                            t = 1.0
                        if k_out >= MV or ncap >= cap.shape[0]:
                            return -1
                        for c in range(3):
                            x = fa[f, a, c] + t * (fa[f, b, c] - fa[f, a, c])
                            tmp[k_out, c] = x
                            cap[ncap, c] = x
                        k_out += 1
                        ncap += 1
                    if kin:
                        if k_out >= MV:
                            return -1
                        for c in range(3):
                            tmp[k_out, c] = fa[f, k, c]
                        k_out += 1
                    prev = k
                    dprev = dk
                if k_out < 3:
                    keep = False
                else:
                    for k in range(k_out):
                        for c in range(3):
                            fa[f, k, c] = tmp[k, c]
                    fn[f] = k_out
                    _bbox(fa, fn, bb, f)
        if keep:
            if w != f:
                for k in range(fn[f]):
                    for c in range(3):
                        fa[w, k, c] = fa[f, k, c]
                fn[w] = fn[f]
                fl[w] = fl[f]
                for c in range(6):
                    bb[w, c] = bb[f, c]
            w += 1
    if not changed:
        return nf
    nout = w
    if ncap >= 3:
        if nout >= MF:
            return -1
        # order the cap's points counter-clockwise about the outward normal n
        nn = np.sqrt(nx * nx + ny * ny + nz * nz)
        ux = nx / nn; uy = ny / nn; uz = nz / nn
        ax = abs(ux); ay = abs(uy); az = abs(uz)
        if ax <= ay and ax <= az:
            ex, ey, ez = 1.0, 0.0, 0.0
        elif ay <= az:
            ex, ey, ez = 0.0, 1.0, 0.0
        else:
            ex, ey, ez = 0.0, 0.0, 1.0
        # e1 = n x e, e2 = n x e1
        e1x = uy * ez - uz * ey; e1y = uz * ex - ux * ez; e1z = ux * ey - uy * ex
        l1 = np.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
        e1x /= l1; e1y /= l1; e1z /= l1
        e2x = uy * e1z - uz * e1y; e2y = uz * e1x - ux * e1z; e2z = ux * e1y - uy * e1x
        cx = 0.0; cy = 0.0; cz = 0.0
        for i in range(ncap):
            cx += cap[i, 0]; cy += cap[i, 1]; cz += cap[i, 2]
        cx /= ncap; cy /= ncap; cz /= ncap
        # insertion sort by angle (caps are small), in the preallocated buffers
        for i in range(ncap):
            px = cap[i, 0] - cx; py = cap[i, 1] - cy; pz = cap[i, 2] - cz
            a_i = np.arctan2(px * e2x + py * e2y + pz * e2z, px * e1x + py * e1y + pz * e1z)
            j = i
            while j > 0 and ang[j - 1] > a_i:
                ang[j] = ang[j - 1]
                order[j] = order[j - 1]
                j -= 1
            ang[j] = a_i
            order[j] = i
        k_out = 0
        lx = 0.0; ly = 0.0; lz = 0.0
        for j in range(ncap):
            i = order[j]
            x = cap[i, 0]; y = cap[i, 1]; z = cap[i, 2]
            if k_out > 0 and abs(x - lx) <= eps and abs(y - ly) <= eps and abs(z - lz) <= eps:
                continue  # the same point, reached from the two faces of one edge
            if k_out >= MV:
                return -1
            fa[nout, k_out, 0] = x; fa[nout, k_out, 1] = y; fa[nout, k_out, 2] = z
            lx = x; ly = y; lz = z
            k_out += 1
        if k_out > 1:
            if (abs(fa[nout, 0, 0] - lx) <= eps and abs(fa[nout, 0, 1] - ly) <= eps
                    and abs(fa[nout, 0, 2] - lz) <= eps):
                k_out -= 1
        if k_out >= 3:
            fn[nout] = k_out
            fl[nout] = label
            _bbox(fa, fn, bb, nout)
            nout += 1
    return nout


@njit(cache=True)
def _face_area(fa, fn, f):
    m = fn[f]
    sx = 0.0; sy = 0.0; sz = 0.0
    ox = fa[f, 0, 0]; oy = fa[f, 0, 1]; oz = fa[f, 0, 2]
    for k in range(1, m - 1):
        ax = fa[f, k, 0] - ox; ay = fa[f, k, 1] - oy; az = fa[f, k, 2] - oz
        bx = fa[f, k + 1, 0] - ox; by = fa[f, k + 1, 1] - oy; bz = fa[f, k + 1, 2] - oz
        sx += ay * bz - az * by; sy += az * bx - ax * bz; sz += ax * by - ay * bx
    return 0.5 * np.sqrt(sx * sx + sy * sy + sz * sz)


@njit(cache=True)
def _volume(fa, fn, nf, rx, ry, rz):
    """Volume by the divergence theorem: fan triangles seen from (rx, ry, rz)."""
    v = 0.0
    for f in range(nf):
        m = fn[f]
        ax = fa[f, 0, 0] - rx; ay = fa[f, 0, 1] - ry; az = fa[f, 0, 2] - rz
        for k in range(1, m - 1):
            bx = fa[f, k, 0] - rx; by = fa[f, k, 1] - ry; bz = fa[f, k, 2] - rz
            cx = fa[f, k + 1, 0] - rx; cy = fa[f, k + 1, 1] - ry; cz = fa[f, k + 1, 2] - rz
            v += ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
    return v / 6.0


@njit(cache=True)
def clip_cells(cells, P, nb_ptr, nb_idx, n_real, box, wall_kind, cx, cy, r_wall, n_facets,
               eps, area_tol, max_faces, max_face_verts, out_vol, out_nface, out_flags, out_ext):
    """Voronoi cells of ``P[cells]`` among the real points ``P[:n_real]``,
    clipped by the box ``box = (x0, x1, y0, y1, z0, z1)`` and the wall.

    Parameters
    ----------
    cells : int64 (K,)
        Indices of the cells to build.
    P : float64 (n, 3)
        Points; only those with index < n_real are used as neighbours.
    nb_ptr, nb_idx : int (n+1,), int (m,)
        Delaunay neighbours of point i: ``nb_idx[nb_ptr[i]:nb_ptr[i+1]]``.
    box : float64 (6,)
        Starting box; its z faces are the bottom and top planes.
    wall_kind : int
        0: no wall (box only); 1: the cylinder of axis (cx, cy) as the regular
        ``n_facets``-gon prism of circumradius ``r_wall``; 2: voro++'s
        approximation, one plane tangent to the cylinder of radius ``r_wall``
        at the azimuth of the cell's point.
    eps : float
        Absolute tolerance of the inside test (length).
    area_tol : float
        Faces of smaller area are not counted in ``out_nface``.
    out_vol, out_nface, out_flags : (K,)
        Volume, number of faces (the curved wall counted once), bit flags
        (1 bottom, 2 top, 4 wall, 8 buffer overflow, 16 a side of the box,
        32 an x side, 64 a y side).
    out_ext : (K, 6)
        Bounding box (x0, x1, y0, y1, z0, z1) of the union of the balls centred
        on the cell's vertices through the cell's point: only points inside it
        can cut the cell.
    """
    MF = max_faces
    MV = max_face_verts
    fa = np.empty((MF, MV, 3)); fn = np.empty(MF, np.int64); fl = np.empty(MF, np.int64)
    bb = np.empty((MF, 6))
    tmp = np.empty((MV, 3))
    cap = np.empty((2 * MF, 3))
    cap_ang = np.empty(2 * MF)
    cap_order = np.empty(2 * MF, np.int64)
    dphi = 2.0 * np.pi / n_facets if n_facets > 0 else 0.0
    r_in = r_wall * np.cos(np.pi / n_facets) if n_facets > 0 else r_wall
    mark = np.zeros(max(n_facets, 1), np.bool_)
    for q in range(cells.shape[0]):
        i = cells[q]
        px = P[i, 0]; py = P[i, 1]; pz = P[i, 2]
        nf = _init_box(fa, fn, fl, box[0], box[1], box[2], box[3], box[4], box[5])
        for f in range(nf):
            _bbox(fa, fn, bb, f)
        flags = 0
        # neighbours, nearest first
        s = nb_ptr[i]; e = nb_ptr[i + 1]
        nbs = nb_idx[s:e]
        dist = np.empty(e - s)
        for j in range(e - s):
            k = nbs[j]
            dist[j] = (P[k, 0] - px) ** 2 + (P[k, 1] - py) ** 2 + (P[k, 2] - pz) ** 2
        nb_order = np.argsort(dist)
        for jj in range(e - s):
            k = nbs[nb_order[jj]]
            if k >= n_real or k == i:
                continue
            nx = P[k, 0] - px; ny = P[k, 1] - py; nz = P[k, 2] - pz
            d = 0.5 * (nx * (P[k, 0] + px) + ny * (P[k, 1] + py) + nz * (P[k, 2] + pz))
            nf = _cut(fa, fn, fl, bb, nf, nx, ny, nz, d, k, eps * np.sqrt(dist[nb_order[jj]]), tmp, cap, cap_ang, cap_order)
            if nf < 0:
                break
        if nf >= 0 and wall_kind == WALL_TANGENT:
            rx = px - cx; ry = py - cy
            rr = np.sqrt(rx * rx + ry * ry)
            if rr > 0.0:
                nx = rx / rr; ny = ry / rr
                d = nx * cx + ny * cy + r_wall
                nf = _cut(fa, fn, fl, bb, nf, nx, ny, 0.0, d, LABEL_WALL, eps, tmp, cap, cap_ang, cap_order)
        elif nf >= 0 and wall_kind == WALL_PRISM:
            # facets that some vertex violates: |theta - phi_k| < arccos(r_in / r)
            any_mark = False
            for f in range(nf):
                for k in range(fn[f]):
                    vx = fa[f, k, 0] - cx; vy = fa[f, k, 1] - cy
                    r = np.sqrt(vx * vx + vy * vy)
                    if r > r_in + eps:
                        th = np.arctan2(vy, vx)
                        half = np.arccos(min(1.0, r_in / r))
                        k0 = int(np.floor((th - half) / dphi))
                        k1 = int(np.ceil((th + half) / dphi))
                        for kk in range(k0, k1 + 1):
                            mark[kk % n_facets] = True
                            any_mark = True
            if any_mark:
                for kk in range(n_facets):
                    if not mark[kk]:
                        continue
                    mark[kk] = False
                    if nf < 0:
                        continue
                    phi = kk * dphi
                    nx = np.cos(phi); ny = np.sin(phi)
                    d = nx * cx + ny * cy + r_in
                    nf = _cut(fa, fn, fl, bb, nf, nx, ny, 0.0, d, LABEL_WALL, eps, tmp, cap, cap_ang, cap_order)
        if nf < 0:
            out_vol[q] = 0.0
            out_nface[q] = 0
            out_flags[q] = FLAG_OVERFLOW
            for c in range(3):
                out_ext[q, 2 * c] = -np.inf
                out_ext[q, 2 * c + 1] = np.inf
            continue
        out_vol[q] = _volume(fa, fn, nf, px, py, pz)
        for c in range(3):
            out_ext[q, 2 * c] = np.inf
            out_ext[q, 2 * c + 1] = -np.inf
        for f in range(nf):
            for k in range(fn[f]):
                rr = np.sqrt((fa[f, k, 0] - px) ** 2 + (fa[f, k, 1] - py) ** 2 + (fa[f, k, 2] - pz) ** 2)
                for c in range(3):
                    if fa[f, k, c] - rr < out_ext[q, 2 * c]:
                        out_ext[q, 2 * c] = fa[f, k, c] - rr
                    if fa[f, k, c] + rr > out_ext[q, 2 * c + 1]:
                        out_ext[q, 2 * c + 1] = fa[f, k, c] + rr
        count = 0
        wall_seen = False
        for f in range(nf):
            if _face_area(fa, fn, f) <= area_tol:
                continue
            lab = fl[f]
            if lab == LABEL_WALL:
                flags |= FLAG_WALL
                if wall_seen:
                    continue
                wall_seen = True
            elif lab == LABEL_BOTTOM:
                flags |= FLAG_BOTTOM
            elif lab == LABEL_TOP:
                flags |= FLAG_TOP
            elif lab < 0:
                flags |= FLAG_BOXSIDE
                if lab >= -5:
                    flags |= FLAG_XSIDE
                else:
                    flags |= FLAG_YSIDE
            count += 1
        out_nface[q] = count
        out_flags[q] = flags
