"""Voronoi cells of a packing in a container: volumes, face counts, bulk flags.

Three engines compute the same cells:

``"qhull"`` (default)
    scipy's qhull Delaunay triangulation; the volume of every cell that lies
    inside the container follows from the circumcentres in one vectorised pass
    (``_delaunay``); the cells that reach the wall, the bottom or the top are
    rebuilt and clipped one by one by the numba kernel (``_clip``).
``"clip"``
    every cell by the numba kernel (the box cut by each Delaunay neighbour's
    bisector plane, then by the walls), the way voro++ builds cells.
``"voro++"``
    the cells of the voro++ library (the optional ``pyvoro2`` binding) in the
    container's bounding box (periodic for a box); voro++ has no
    curved wall in its Python bindings, so cells that reach the cylinder are
    clipped by the numba kernel as in ``"qhull"``.

The cylinder wall (``wall=``):

``"prism"`` (default)
    the cylinder is replaced by the regular ``wall_facets``-gon prism of the
    same cross-section area (circumradius R_M = R sqrt(2 pi / (M sin(2 pi/M))));
    cells are the exact intersection with that prism, so they add up to
    pi R^2 H to round-off; the prism's surface is within
    (pi^2 / 3M^2) R of the cylinder (3.1e-6 R for M = 1024), which bounds the
    error of a cell to its wall area times that distance.
``"tangent"``
    voro++'s ``wall_cylinder``: each cell is cut by the one plane tangent to
    the cylinder at the azimuth of its grain. Cells then overhang the curved
    wall, and the clipped cells add up to more than the tube's volume.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial import Delaunay

from ftlab.errors import InputError, NumericalError
from ftlab.containers import Container

ENGINES = ("qhull", "clip", "voro++")
WALLS = ("prism", "tangent")
#: Tubes of more grains than this are tessellated in overlapping slabs.
SLAB_POINTS = 12000
COLUMNS = ["id", "x", "y", "z", "radius", "volume", "bulk", "faces",
           "volume_ok", "at_wall", "at_bottom", "at_top"]


def prism_radius(radius: float, n_facets: int) -> float:
    """Circumradius of the regular n-gon whose area is pi radius^2."""
    x = 2.0 * np.pi / n_facets
    return float(radius * np.sqrt(x / np.sin(x)))


def _as_arrays(positions, radii, ids):
    P = np.asarray(positions, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError(f"positions: expected shape (N, 3), got {P.shape}")
    n = P.shape[0]
    r = np.asarray(radii, dtype=float)
    if r.ndim == 0:
        r = np.full(n, float(r))
    if r.shape != (n,):
        raise InputError(f"radii: expected shape ({n},) to match positions, got {r.shape}")
    if not np.all(np.isfinite(P)):
        bad = int(np.nonzero(~np.all(np.isfinite(P), axis=1))[0][0])
        raise InputError(f"positions: row {bad} is not finite ({P[bad].tolist()})")
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise InputError("radii: every radius must be a positive finite length")
    if ids is None:
        ids = np.arange(n, dtype=np.int64)
    else:
        ids = np.asarray(ids)
        if ids.shape != (n,):
            raise InputError(f"ids: expected shape ({n},), got {ids.shape}")
    if n < 5:
        raise InputError(f"positions: need at least 5 points for a 3-D tessellation, got {n}")
    return np.ascontiguousarray(P), r, ids


def _delaunay(P, what):
    try:
        tri = Delaunay(P)
    except Exception as exc:  # qhull raises QhullError for flat or degenerate input
        raise InputError(f"{what}: qhull could not triangulate the points ({str(exc).splitlines()[0]})") from None
    if len(tri.coplanar):
        i, j = int(tri.coplanar[0, 0]), int(tri.coplanar[0, 2])
        raise InputError(f"{what}: points {i} and {j} coincide (duplicate positions); remove duplicates")
    return tri


def _clip(cells, P, tri, n_real, box, wall_kind, cx, cy, r_wall, n_facets, scale, area_tol):
    from ftlab.structure import _clip as K
    ptr, idx = tri.vertex_neighbor_vertices
    K_ = np.asarray(cells, dtype=np.int64)
    vol = np.empty(K_.size)
    nface = np.empty(K_.size, np.int64)
    flags = np.empty(K_.size, np.int64)
    ext = np.empty((K_.size, 6))
    max_faces = 160 + (n_facets // 8 if wall_kind == K.WALL_PRISM else 0)
    for attempt in range(3):
        K.clip_cells(K_, P, ptr.astype(np.int64), idx.astype(np.int64), n_real,
                     np.asarray(box, dtype=float), wall_kind, cx, cy, r_wall, n_facets,
                     1e-12 * scale, area_tol, max_faces, max_faces, vol, nface, flags, ext)
        if not np.any(flags & K.FLAG_OVERFLOW):
            return vol, nface, flags, ext
        max_faces *= 2
    raise NumericalError(f"Voronoi clipping: a cell needs more than {max_faces // 2} faces; "
                         f"lower wall_facets (now {n_facets}) or check the input for outliers")


def voronoi_cells(positions, radii, container, *, ids=None, bulk_margin: float = 2.0, top=None,
                  engine: str = "qhull", wall: str = "prism", wall_facets: int = 1024,
                  cells: str = "all") -> pd.DataFrame:
    """Voronoi cell of every grain, clipped by the container.

    Parameters
    ----------
    positions : array (N, 3)
        Grain centres, length units of the file.
    radii : array (N,) or float
        Grain radii, same units.
    container : Container
        The tube (wall, flat bottom, lid or open top; `ftlab.structure.Cylinder`)
        or a periodic box (`ftlab.structure.PeriodicBox`).
    ids : array (N,), optional
        Particle ids to carry into the table (default 0..N-1).
    bulk_margin : float
        Bulk grains are at least ``bulk_margin`` grain diameters (d = 2 x the
        median radius) from the wall, the bottom and the top.
    top : None, "exclude" or float
        The open top of a pile. ``None``: the container's lid if it has one,
        else ``"exclude"``. ``"exclude"``: cells are closed by the plane at the
        top of the highest grain, max(z + r); cells that reach that plane get
        ``volume_ok = 0`` (their volume depends on where the plane is), and the
        top of the bulk region is the free surface z_s = 10th percentile of the
        centre heights of those open cells. A float: cells are clipped by that
        plane (a real lid), and the top of the bulk region is that plane.
    engine : "qhull", "clip" or "voro++"
        See the module docstring; all three give the same cells to round-off.
    wall : "prism" or "tangent"
        How the curved wall clips cells (module docstring).
    wall_facets : int
        M, the number of facets of the prism standing in for the cylinder.
    cells : "all" or "bulk"
        ``"bulk"`` builds only the cells that can be bulk (and the top layer of
        an open pile, which fixes the free surface): the fast path for per-cycle
        bulk statistics. Cells not built there have ``volume = 0``, ``faces = 0``,
        ``volume_ok = 0`` and ``at_wall = at_bottom = at_top = -1`` (not
        computed). Bulk cells, bulk flags and ``bulk_summary`` are identical to
        ``"all"``.

    Returns
    -------
    pandas.DataFrame
        One row per grain, in input order: ``id, x, y, z, radius, volume``
        (clipped cell volume, length^3), ``bulk`` (0/1), ``faces`` (face count,
        the curved wall counted once), ``volume_ok`` (0 where the volume is not
        that of a physical cell: the cell is closed only by the artificial top
        plane of an open pile; the volume is still a finite number there, never
        NaN), ``at_wall``, ``at_bottom``, ``at_top`` (0/1: the cell touches it).
        ``df.attrs`` holds the container, ``z_surface`` (for an open top: the 10th
        percentile of the centre heights of the open cells within R - margin of
        the axis), the engine and wall model.
    """
    P, r, ids = _as_arrays(positions, radii, ids)
    if engine not in ENGINES:
        raise InputError(f"engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if wall not in WALLS:
        raise InputError(f"wall: expected one of {', '.join(WALLS)}, got {wall!r}")
    if cells not in ("all", "bulk"):
        raise InputError(f"cells: expected 'all' or 'bulk', got {cells!r}")
    if not (np.isfinite(bulk_margin) and bulk_margin >= 0):
        raise InputError(f"bulk_margin: expected a length >= 0 in grain diameters, got {bulk_margin!r}")
    d = 2.0 * float(np.median(r))
    if not isinstance(container, Container) or container.kind == "none":
        raise InputError(f"container: expected a tube or a box (ftlab.structure.Cylinder or PeriodicBox), "
                         f"got {container!r}")
    if container.kind == "box":
        if container.bottom is not None or container.lid is not None:
            raise InputError(f"container: {container!r}: a box's cells are closed at lo and hi; "
                             "give the floor and the lid as lo[2] and hi[2] (bottom=None, lid=None)")
        df = _periodic(P, r, ids, container, engine, bulk_margin)
        df.attrs.update(container=repr(container), engine=engine, wall="none", z_surface=None,
                        bulk_margin=float(bulk_margin), grain_diameter=d)
        return df
    if container.bottom is None:
        raise InputError(f"container: {container!r} has no floor (bottom=None); the cells need one: give bottom")
    return _cylinder(P, r, ids, container, d, bulk_margin, top, engine, wall, int(wall_facets), cells)


def _cylinder(P, r, ids, cyl: Container, d, bulk_margin, top, engine, wall, M, which="all"):
    from ftlab.structure import _clip as K

    n = P.shape[0]
    cx, cy = cyl.center
    R = cyl.radius
    z0 = cyl.bottom
    rho = np.hypot(P[:, 0] - cx, P[:, 1] - cy)
    tol = 1e-9 * max(R, 1.0)
    out = np.nonzero(rho > R + tol)[0]
    if out.size:
        i = int(out[0])
        raise InputError(f"positions: grain {ids[i]} is outside the cylinder (distance {rho[i]:.6g} from the "
                         f"axis at {cyl.center}, radius {R:g}); {out.size} grain(s) outside; check --cylinder-radius")
    below = np.nonzero(P[:, 2] < z0 - tol)[0]
    if below.size:
        i = int(below[0])
        raise InputError(f"positions: grain {ids[i]} is below the bottom (z = {P[i, 2]:.6g} < z_bottom = {z0:g}); "
                         f"{below.size} grain(s) below")
    if top is None:
        top = "exclude" if cyl.lid is None else cyl.lid
    if isinstance(top, str):
        if top != "exclude":
            raise InputError(f"top: expected None, 'exclude' or a height, got {top!r}")
        z1 = float(np.max(P[:, 2] + r))
        open_top = True
    else:
        z1 = float(top)
        open_top = False
        above = np.nonzero(P[:, 2] > z1 + tol)[0]
        if above.size:
            i = int(above[0])
            raise InputError(f"positions: grain {ids[i]} is above the top plane (z = {P[i, 2]:.6g} > {z1:g}); "
                             f"crop with z_range or raise the top")
    if not z1 > z0:
        raise InputError(f"top: the top plane ({z1:g}) must be above the bottom ({z0:g})")
    if wall == "prism":
        wall_kind, r_wall, n_fac = K.WALL_PRISM, prism_radius(R, M), M
        r_safe = r_wall * np.cos(np.pi / M)
        if M < 16:
            raise InputError(f"wall_facets: expected at least 16, got {M}")
    else:
        wall_kind, r_wall, n_fac = K.WALL_TANGENT, R, 0
        r_safe = R
    area_tol = 1e-9 * d * d
    m = bulk_margin * d
    inner = rho <= R - m
    never = np.zeros(n, bool)  # cells that cannot be bulk: not built with cells="bulk"
    if which == "bulk":
        never = ~inner | (P[:, 2] < z0 + m)
        if not open_top:
            never |= P[:, 2] > z1 - m
    geo = dict(r_wall=r_wall, r_safe=r_safe, wall_kind=wall_kind, n_fac=n_fac, z0=z0, z1=z1,
               area_tol=area_tol, engine=engine)
    vol = np.zeros(n)
    nface = np.zeros(n, np.int64)
    flags = np.zeros(n, np.int64)
    built = np.zeros(n, bool)
    # slabs along the tube: each tessellated on its own (cost linear in N, coordinates
    # local); a slab's cells are kept only where they are certain (see _slab)
    z = P[:, 2]
    w0 = 3.0 * d
    n_slab = int(max(1, min(np.ceil(n / SLAB_POINTS), (z1 - z0) // (4 * w0))))
    cuts = np.quantile(z, np.arange(1, n_slab) / n_slab) if n_slab > 1 else np.array([])
    bounds = np.concatenate([[-np.inf], cuts, [np.inf]])
    retries = 0
    for s_ in range(n_slab):
        za, zb = bounds[s_], bounds[s_ + 1]
        core = np.nonzero((z >= za) & (z < zb))[0]
        if core.size == 0:
            continue
        w = w0
        while True:
            lo, hi = za - w, zb + w
            halo = np.nonzero(((z >= lo) & (z < za)) | ((z >= zb) & (z < hi)))[0]
            sub = np.concatenate([core, halo])
            v, f, fl, b, sure = _slab(P[sub], core.size, never[core], (cx, cy), lo, hi, geo)
            if sure.all():
                break
            retries += 1
            if lo <= z0 and hi >= z1:
                bad = core[~sure][0]
                raise NumericalError(f"Voronoi: cell of grain {ids[bad]} could not be certified "
                                     f"(engine={engine!r}); this needs a look")
            w *= 2.0
        vol[core], nface[core], flags[core], built[core] = v, f, fl, b
    skipped = ~built
    good = built
    if not np.all(np.isfinite(vol[good])) or np.any(vol[good] <= 0):
        bad = int(np.nonzero(good & ~(np.isfinite(vol) & (vol > 0)))[0][0])
        raise NumericalError(f"Voronoi: cell of grain {ids[bad]} came out with volume {vol[bad]!r}; "
                             f"this needs a look (engine={engine!r}, wall={wall!r})")
    at_wall = (flags & K.FLAG_WALL) > 0
    at_bottom = (flags & K.FLAG_BOTTOM) > 0
    at_top = (flags & K.FLAG_TOP) > 0
    volume_ok = ~(at_top & open_top) & good
    if open_top:
        zs = P[at_top & inner, 2]
        if zs.size == 0:
            zs = P[at_top, 2]
        z_surface = float(np.percentile(zs, 10)) if zs.size else z1
    else:
        z_surface = z1
    bulk = inner & (P[:, 2] >= z0 + m) & (P[:, 2] <= z_surface - m) & volume_ok

    def flag(a):
        a = a.astype(np.int8)
        a[skipped] = -1
        return a

    df = pd.DataFrame({
        "id": ids, "x": P[:, 0], "y": P[:, 1], "z": P[:, 2], "radius": r, "volume": vol,
        "bulk": bulk.astype(np.int8), "faces": nface,
        "volume_ok": volume_ok.astype(np.int8), "at_wall": flag(at_wall),
        "at_bottom": flag(at_bottom), "at_top": flag(at_top),
    })
    df.attrs.update(container=repr(cyl), engine=engine, wall=wall, wall_facets=M if wall == "prism" else None,
                    cells=which, n_slabs=n_slab, slab_retries=retries,
                    z_top_plane=z1, open_top=open_top, z_surface=z_surface,
                    bulk_margin=float(bulk_margin), grain_diameter=d)
    return df


def _slab(Ps, nc, never, center, lo, hi, geo):
    """Cells of the first ``nc`` points of ``Ps`` (the slab's core; the rest are its
    halo), in coordinates local to the slab.

    A cell is certain when it cannot see past the halo: for a cell built from
    qhull's circumcentres, every tetrahedron around it has its circumsphere within
    lo <= z <= hi (then it is a Delaunay tetrahedron of the whole packing); for a
    clipped cell, the balls centred on its vertices through its point (the only
    places a grain cutting the cell can be) lie within lo <= z <= hi. Returns vol, faces, flags, built, certain.
    """
    from ftlab.structure._delaunay import circumcenters, delaunay_volumes

    engine = geo["engine"]
    z0, z1 = geo["z0"], geo["z1"]
    za, zb = max(lo, z0), min(hi, z1)  # the part of the tube this slab sees
    zm = 0.5 * (za + zb)
    shift = np.array([center[0], center[1], zm])
    Q = Ps - shift
    # no grain lies below the floor or above the top plane: past them the slab is complete
    lo_ = -np.inf if lo <= z0 else lo - zm
    hi_ = np.inf if hi >= z1 else hi - zm
    z0_, z1_ = z0 - zm, z1 - zm
    r_wall, r_safe = geo["r_wall"], geo["r_safe"]
    scale = float(np.hypot(2 * r_wall, zb - za))
    # eight far corners bound every cell; they are farther from the slab's part of
    # the tube than its diameter, so their bisectors never reach it
    A = 3.0 * scale
    ghosts = np.array([[sx * A, sy * A, sz * A] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    QG = np.ascontiguousarray(np.vstack([Q, ghosts]))
    ns = Q.shape[0]
    tri = _delaunay(QG, "positions")
    box = (-r_wall, r_wall, -r_wall, r_wall, z0_, z1_)
    vol = np.zeros(nc)
    nface = np.zeros(nc, np.int64)
    flags = np.zeros(nc, np.int64)
    built = np.zeros(nc, bool)
    sure = np.zeros(nc, bool)
    if engine == "clip":
        todo = np.nonzero(~never)[0]
    else:
        C = circumcenters(QG, tri)
        S = tri.simplices
        rc = np.hypot(C[:, 0], C[:, 1])
        inside = (rc <= r_safe) & (C[:, 2] >= z0_) & (C[:, 2] <= z1_)
        n_bad = np.bincount(S[~inside].ravel(), minlength=QG.shape[0])[:nc]
        ok = n_bad == 0
        rad = np.linalg.norm(C - QG[S[:, 0]], axis=1)
        certain_t = (C[:, 2] - rad >= lo_) & (C[:, 2] + rad <= hi_)
        n_unsure = np.bincount(S[~certain_t].ravel(), minlength=QG.shape[0])[:nc]
        if engine == "qhull":
            v, f, _ = delaunay_volumes(QG, tri, C, nc, area_tol=geo["area_tol"])
        else:
            v, f, _ = _voro_box(Q, (-r_wall, r_wall, -r_wall, r_wall, max(z0_, lo - zm), min(z1_, hi - zm)))
            v, f = v[:nc], f[:nc]
        vol[ok] = v[ok]
        nface[ok] = f[ok]
        built[ok] = True
        sure[ok] = n_unsure[ok] == 0
        todo = np.nonzero(~ok & ~never)[0]
    if todo.size:
        v, f, fl, ext = _clip(todo, QG, tri, ns, box, geo["wall_kind"], 0.0, 0.0, r_wall, geo["n_fac"],
                              scale, geo["area_tol"])
        vol[todo], nface[todo], flags[todo] = v, f, fl
        built[todo] = True
        sure[todo] = (ext[:, 4] >= lo_) & (ext[:, 5] <= hi_)
    sure |= ~built  # nothing to certify where nothing was built
    return vol, nface, flags, built, sure


def _voro_box(P, box, periodic=False):
    """Volumes, face counts and wall contacts of voro++ (pyvoro2) cells in a box.

    ``periodic``: a bool or one per axis; non-periodic faces are walls (voro++'s
    wall ids -1..-6 = x lo, x hi, y lo, y hi, z lo, z hi)."""
    from ftlab._optional import require

    pyvoro2 = require("pyvoro2", "engine='voro++' (--engine voro++)")
    bounds = ((box[0], box[1]), (box[2], box[3]), (box[4], box[5]))
    per = (periodic,) * 3 if isinstance(periodic, bool) else tuple(periodic)
    dom = pyvoro2.OrthorhombicCell(bounds, per) if any(per) else pyvoro2.Box(bounds)
    cells = pyvoro2.compute(P, domain=dom, return_vertices=False, return_adjacency=False,
                            return_faces=True, output="cells")
    n = P.shape[0]
    vol = np.zeros(n)
    nf = np.zeros(n, np.int64)
    walls = np.zeros((n, 6), bool)
    for c in cells:
        i = c["id"]
        vol[i] = c["volume"]
        nf[i] = len(c["faces"])
        for face in c["faces"]:
            a = face["adjacent_cell"]
            if -6 <= a < 0:
                walls[i, -a - 1] = True
    flags = {"at_wall": walls[:, 0] | walls[:, 1] | walls[:, 2] | walls[:, 3],
             "at_bottom": walls[:, 4], "at_top": walls[:, 5]}
    return vol, nf, flags


def _periodic(P, r, ids, box: Container, engine, bulk_margin=2.0):
    """Cells in a box periodic along the axes ``box.periodic``, with flat walls on
    the others. Periodic images fill a halo of width w around the box; a cell is
    kept when certified (its tetrahedra's circumspheres, or for a clipped cell the
    balls on its vertices through its point, inside the halo on periodic axes),
    else w grows."""
    from ftlab.structure import _clip as K
    from ftlab.structure._delaunay import circumcenters, delaunay_volumes

    n = P.shape[0]
    lo = np.asarray(box.lo, float)
    L = box.lengths
    hi = lo + L
    per = np.asarray(box.periodic, bool)
    P = P.copy()
    P[:, per] = lo[per] + np.mod(P[:, per] - lo[per], L[per])  # wrap into the primary box
    tol = 1e-9 * float(L.max())
    for c in np.nonzero(~per)[0]:
        bad = np.nonzero((P[:, c] < lo[c] - tol) | (P[:, c] > hi[c] + tol))[0]
        if bad.size:
            i = int(bad[0])
            raise InputError(f"positions: grain {ids[i]} is outside the box on the wall axis {'xyz'[c]} "
                             f"({P[i, c]:.6g} not in [{lo[c]:g}, {hi[c]:g}]); {bad.size} grain(s) outside")
    d = 2.0 * float(np.median(r))
    area_tol = 1e-9 * d * d
    m = bulk_margin * d
    bulk = np.ones(n, bool)
    for c in np.nonzero(~per)[0]:
        bulk &= (P[:, c] >= lo[c] + m) & (P[:, c] <= hi[c] - m)
    if engine == "voro++":
        v, f, fl = _voro_box(P, (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]), periodic=tuple(bool(q) for q in per))
        return _box_df(ids, P, r, v, f, fl, bulk)
    spacing = (box.volume() / n) ** (1 / 3)
    w = 3.0 * spacing
    grid = [[-1, 0, 1] if q else [0] for q in per]
    shifts = np.array(np.meshgrid(*grid, indexing="ij")).reshape(3, -1).T
    shifts = shifts[np.any(shifts != 0, axis=1)]
    walls = not per.all()
    for attempt in range(8):
        w = min(w, float(L[per].min()) if per.any() else 0.0)
        plo = np.where(per, lo - w, lo)
        phi = np.where(per, hi + w, hi)
        if shifts.size:
            imgs = (P[None, :, :] + (shifts * L)[:, None, :]).reshape(-1, 3)
            imgs = imgs[np.all((imgs > plo) & (imgs < phi), axis=1)]
        else:
            imgs = np.empty((0, 3))
        PR = np.vstack([P, imgs])
        n_real = PR.shape[0]
        if walls:
            # eight far corners bound the cells on the wall axes; their bisectors never reach the box
            A = 3.0 * float(np.linalg.norm(phi - plo))
            ctr = 0.5 * (plo + phi)
            ghosts = np.array([ctr + A * np.array([sx, sy, sz])
                               for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            PR = np.vstack([PR, ghosts])
        PG = np.ascontiguousarray(PR)
        tri = _delaunay(PG, "positions")
        S = tri.simplices
        vol = np.zeros(n)
        nface = np.zeros(n, np.int64)
        flags = np.zeros(n, np.int64)
        sure = np.zeros(n, bool)
        if engine == "clip":
            todo = np.arange(n)
        else:
            C = circumcenters(PG, tri)
            inside = np.all((C >= lo) & (C <= hi) | per, axis=1)
            ok = np.bincount(S[~inside].ravel(), minlength=PG.shape[0])[:n] == 0
            # certain tetrahedron: its circumsphere inside the halo on every periodic axis
            rad = np.linalg.norm(C - PG[S[:, 0]], axis=1)
            room = np.where(per, np.minimum(C - plo, phi - C), np.inf).min(axis=1) - rad
            unsure = np.bincount(S[room < 0].ravel(), minlength=PG.shape[0])[:n] > 0
            v, f, _ = delaunay_volumes(PG, tri, C, n, area_tol=area_tol)
            vol[ok], nface[ok] = v[ok], f[ok]
            sure[ok] = ~unsure[ok]
            todo = np.nonzero(~ok)[0]
        if todo.size:
            bx = (plo[0], phi[0], plo[1], phi[1], plo[2], phi[2])
            v, f, fl, ext = _clip(todo, PG, tri, n_real, bx, K.WALL_NONE, 0.0, 0.0, 0.0, 0,
                                  float(np.linalg.norm(phi - plo)), area_tol)
            vol[todo], nface[todo], flags[todo] = v, f, fl
            okx = np.ones(todo.size, bool)
            for c in np.nonzero(per)[0]:
                okx &= (ext[:, 2 * c] >= plo[c]) & (ext[:, 2 * c + 1] <= phi[c])
            sure[todo] = okx
        if sure.all():
            break
        if per.any() and w >= L[per].min():
            raise InputError(f"positions: {n} points are too few for a periodic tessellation of this box "
                             f"(periodic side {L[per].min():.3g})")
        w = 1.5 * w
    # wall contacts only on wall axes (the halo's faces are never reached by kept cells)
    fl = np.zeros((n, 3), bool)
    fl[:, 0] = (flags & K.FLAG_XSIDE) > 0
    fl[:, 1] = (flags & K.FLAG_YSIDE) > 0
    fl[:, 2] = (flags & (K.FLAG_BOTTOM | K.FLAG_TOP)) > 0
    flag_df = {"at_wall": (fl[:, 0] & ~per[0]) | (fl[:, 1] & ~per[1]),
               "at_bottom": ((flags & K.FLAG_BOTTOM) > 0) & ~per[2],
               "at_top": ((flags & K.FLAG_TOP) > 0) & ~per[2]}
    return _box_df(ids, P, r, vol, nface, flag_df, bulk)


def _box_df(ids, P, r, v, f, flags, bulk):
    n = P.shape[0]
    one = np.ones(n, np.int8)
    return pd.DataFrame({"id": ids, "x": P[:, 0], "y": P[:, 1], "z": P[:, 2], "radius": r, "volume": v,
                         "bulk": bulk.astype(np.int8), "faces": f, "volume_ok": one,
                         "at_wall": flags["at_wall"].astype(np.int8),
                         "at_bottom": flags["at_bottom"].astype(np.int8),
                         "at_top": flags["at_top"].astype(np.int8)})
