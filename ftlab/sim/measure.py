"""Packing fraction of a pile: from its height, and in a measuring region.

``eta_height`` follows the experiment (the bed's silhouette seen from the
side, averaged over the tube's inner width, wall layer included);
``top_height_cells``, ``eta_region`` and the slab/core figures of
`pile_summary` are the LAMMPS reference's ``analyze.py``
(``shared/bench/lammps``), so that the two codes' piles compare directly.
"""
from __future__ import annotations

import math

import numpy as np

from ftlab.errors import InputError
from ftlab.sim._libm import cube
from ftlab.sim.state import GRAIN, State

_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def side_profile(state: State, tube_radius: float, *, azimuth: float = 0.0, step: float | None = None,
                 kind: int = GRAIN) -> tuple[np.ndarray, np.ndarray]:
    """The bed's top as a camera sees it from the side: its height (m) at each
    column across the tube's inner width.

    The camera looks horizontally along the direction ``azimuth`` (rad; 0 =
    along +y, so image columns are x). The top at lateral position u across
    the bore is the highest grain surface anywhere along that line of sight,

        h(u) = max_i [ z_i + sqrt(r_i^2 - (u - u_i)^2) ]  over grains with |u - u_i| < r_i,

    u_i = x_i cos(azimuth) + y_i sin(azimuth): the silhouette of the bed against
    the back light, wall layer included. Columns are the midpoints of ``step``
    wide strips over [-R, R] (default step d/32); a column no grain covers
    (possible only right at the wall) has h = NaN.

    Returns
    -------
    u : ndarray (m), column positions; h : ndarray (m), top height per column.
    """
    sel = state.kind == kind
    if not sel.any():
        raise InputError("side_profile: the state has no grains")
    x, y, z, r = state.pos[sel, 0], state.pos[sel, 1], state.pos[sel, 2], state.radius[sel]
    d = float(2 * r.mean())
    step = d / 32 if step is None else float(step)
    if not (step > 0 and tube_radius > 0):
        raise InputError(f"side_profile: need step > 0 and tube_radius > 0, got step={step}, R={tube_radius}")
    m = max(1, int(math.ceil(2 * tube_radius / step)))
    u = -tube_radius + (np.arange(m) + 0.5) * (2 * tube_radius / m)
    ui = x * math.cos(azimuth) + y * math.sin(azimuth)
    h = np.full(m, -np.inf)
    for a in range(0, ui.size, 2048):  # grains in blocks: memory (block x columns) stays small
        du = u[None, :] - ui[a:a + 2048, None]
        q = r[a:a + 2048, None] ** 2 - du * du
        top = np.where(q > 0, z[a:a + 2048, None] + np.sqrt(np.clip(q, 0, None)), -np.inf)
        h = np.maximum(h, top.max(axis=0))
    h[~np.isfinite(h)] = np.nan
    return u, h


def top_height(state: State, tube_radius: float, *, views: int = 4, step: float | None = None,
               kind: int = GRAIN) -> float:
    """Height (m) of the pile's top as the experiment measures it.

    The experiment's bed height (``grain_row_px`` of ``ftlab images process``)
    is the mean, over the tube's inner width, of the topmost row of the bed
    in each image column: the silhouette of the bed seen from the side, wall
    layer included. This is that mean of `side_profile`, averaged over
    ``views`` camera directions azimuth = k pi / views (k = 0 .. views - 1),
    which lowers the scatter of a single view without changing what is
    measured; ``views=1`` is the one camera of ``ftlab images render-run``.
    Columns no grain covers (right at the wall) are left out, as the camera
    leaves the wall's edge out.
    """
    if not (isinstance(views, (int, np.integer)) and views >= 1):
        raise InputError(f"top_height: views = {views!r}; expected a whole number >= 1")
    means = []
    for k in range(views):
        _, h = side_profile(state, tube_radius, azimuth=k * math.pi / views, step=step, kind=kind)
        covered = np.isfinite(h)
        means.append(float(h[covered].mean()))  # uncovered columns (at the wall) have no bed top
    return float(np.mean(means))


def top_height_cells(state: State, tube_radius: float, *, cell: float | None = None,
                     kind: int = GRAIN) -> float:
    """Height (m) of the pile's top by the LAMMPS reference's ``analyze.py``
    (``shared/bench/lammps``), kept to compare the two codes' piles: the mean,
    over square lateral cells of side ``cell`` (default d) whose centres lie
    within R - d of the axis, of the highest grain top (z + r) among grains
    centred in the cell. It leaves the wall layer out, so it is *not* the
    experiment's height; `top_height` is."""
    sel = state.kind == kind
    x, y, z, r = state.pos[sel, 0], state.pos[sel, 1], state.pos[sel, 2], state.radius[sel]
    if x.size == 0:
        raise InputError("top_height_cells: the state has no grains")
    d = float(2 * r.mean()) if cell is None else float(cell)
    ix = np.floor(x / d).astype(np.int64)
    iy = np.floor(y / d).astype(np.int64)
    ok = np.hypot((ix + 0.5) * d, (iy + 0.5) * d) <= tube_radius - d
    if not ok.any():
        raise InputError("top_height_cells: no lateral cell lies within R - d of the axis (tube too narrow)")
    key = (ix[ok] - ix.min()) * (iy.max() - iy.min() + 1) + (iy[ok] - iy.min())
    top = z[ok] + r[ok]
    u, inv = np.unique(key, return_inverse=True)
    best = np.full(u.size, -np.inf)
    np.maximum.at(best, inv, top)
    return float(best.mean())


def eta_height(state: State, tube_radius: float, *, views: int = 4, step: float | None = None,
               kind: int = GRAIN, bottom: float = 0.0) -> float:
    """Packing fraction from the pile height, as the experiment computes it.

    eta = N V_grain / (pi R^2 (H - bottom)): the grains' volume over the
    volume of a cylinder of the tube's full inner radius R (m) and the bed
    height H (m) of `top_height` (the side-view silhouette averaged over the
    inner width, wall layer included), the same as ``ftlab images cycles``
    does with the grain mass: eta = M / (rho pi R^2 H).
    """
    sel = state.kind == kind
    H = top_height(state, tube_radius, views=views, step=step, kind=kind) - bottom
    if not H > 0:
        raise InputError(f"eta_height: bed height {H:g} m above bottom = {bottom:g} m is not positive")
    vol = float((4.0 / 3.0 * np.pi * cube(state.radius[sel])).sum())
    return vol / (math.pi * tube_radius**2 * H)


def _lens_area(a, rho, R):
    """Area of the intersection of a disk of radius a (centre at distance rho
    from the origin) with the disk of radius R about the origin. Vectorised."""
    a = np.asarray(a, np.float64)
    out = np.zeros_like(a)
    inside = a + rho <= R           # small disk inside big
    contains = a >= R + rho         # big disk inside small
    apart = rho >= a + R
    out[inside] = np.pi * a[inside] ** 2
    out[contains] = np.pi * R**2
    m = ~(inside | contains | apart) & (a > 0)
    if np.any(m):
        am = a[m]
        rh = np.broadcast_to(rho, a.shape)[m]
        Rb = np.broadcast_to(R, a.shape)[m]
        c1 = np.clip((rh**2 + am**2 - Rb**2) / (2 * rh * am), -1, 1)
        c2 = np.clip((rh**2 + Rb**2 - am**2) / (2 * rh * Rb), -1, 1)
        k = (-rh + am + Rb) * (rh + am - Rb) * (rh - am + Rb) * (rh + am + Rb)
        out[m] = am**2 * np.arccos(c1) + Rb**2 * np.arccos(c2) - 0.5 * np.sqrt(np.clip(k, 0, None))
    return out


def sphere_region_volume(pos, radius, z0, z1, r_max) -> np.ndarray:
    """Volume (m^3) of each sphere inside the region {z0 <= z <= z1, sqrt(x^2+y^2) <= r_max}.

    Exact in closed form for spheres wholly inside, outside, or cut only by
    the planes (spherical caps); for spheres crossing the cylinder the
    z-integral of the circle-circle lens area is done by Gauss-Legendre
    quadrature (24 nodes) on pieces split at every kink (the planes and the
    heights where the slice circle becomes internally tangent), accurate to
    better than 1e-7 relative (tested against closed forms).
    """
    pos = np.asarray(pos, np.float64).reshape(-1, 3)
    r = np.asarray(radius, np.float64).reshape(-1)
    rho = np.hypot(pos[:, 0], pos[:, 1])
    zc = pos[:, 2]
    out = np.zeros(len(r))
    lo = np.maximum(zc - r, z0)
    hi = np.minimum(zc + r, z1)
    live = hi > lo
    radial_in = rho + r <= r_max
    radial_out = rho - r >= r_max
    # caps only
    m = live & radial_in
    out[m] = _cap_below(zc[m], r[m], z1) - _cap_below(zc[m], r[m], z0)
    m = np.nonzero(live & ~radial_in & ~radial_out)[0]
    for i in m:
        cuts = [lo[i], hi[i]]
        d = abs(r_max - rho[i])
        if d < r[i]:
            h = math.sqrt(r[i] ** 2 - d**2)
            cuts += [zc[i] - h, zc[i] + h]
        cuts = np.unique(np.clip(cuts, lo[i], hi[i]))
        tot = 0.0
        for a_, b_ in zip(cuts[:-1], cuts[1:]):
            if b_ <= a_:
                continue
            zz = 0.5 * (b_ - a_) * _GL_X + 0.5 * (a_ + b_)
            aa = np.sqrt(np.clip(r[i] ** 2 - (zz - zc[i]) ** 2, 0, None))
            tot += 0.5 * (b_ - a_) * float((_GL_W * _lens_area(aa, rho[i], r_max)).sum())
        out[i] = tot
    return out


def _sphere_volume(r) -> float:
    """Total volume (m^3) of spheres of radii ``r`` (m)."""
    return float((4.0 / 3.0 * np.pi * cube(r)).sum())


def _cap_below(zc, r, t):
    h = np.clip(t - (zc - r), 0.0, 2 * r)
    return np.pi * h * h * (3 * r - h) / 3.0


def eta_region(state: State, z0: float, z1: float, r_max: float, *, kind: int = GRAIN) -> float:
    """Packing fraction in the region {z0 <= z <= z1, r <= r_max} (m): the
    volume of grain material inside it (exact sphere-region intersection,
    `sphere_region_volume`) over the region's volume pi r_max^2 (z1 - z0)."""
    if not (z1 > z0 and r_max > 0):
        raise InputError(f"eta_region: need z1 > z0 and r_max > 0, got z0={z0}, z1={z1}, r_max={r_max}")
    sel = state.kind == kind
    v = sphere_region_volume(state.pos[sel], state.radius[sel], z0, z1, r_max).sum()
    return float(v / (math.pi * r_max**2 * (z1 - z0)))


def pile_summary(state: State, tube_radius: float, *, d: float | None = None) -> dict:
    """The figures of a pile in a tube: H_top and eta_height (the experiment's
    definition, `top_height`), and analyze.py's: eta_height_cells (its
    phi_pile, from `top_height_cells`), eta_slab (slab [4d, H - 4d], whole
    cross-section) and eta_core (same slab, r < R - 2d), contacts per grain,
    max overlaps."""
    sel = state.kind == GRAIN
    r = state.radius[sel]
    d = float(2 * r.mean()) if d is None else d
    H = top_height(state, tube_radius)
    out = {"n_grains": int(sel.sum()), "H_top_m": H, "H_top_over_d": H / d,
           "eta_height": _sphere_volume(r) / (math.pi * tube_radius**2 * H)}
    Hs = H  # the slab's top: analyze.py's H_top where its cells exist
    if tube_radius > (0.5 * math.sqrt(2) + 1) * d:  # analyze.py's cells need one within R - d
        Hs = top_height_cells(state, tube_radius)
        out["eta_height_cells"] = _sphere_volume(r) / (math.pi * tube_radius**2 * Hs)
    za, zb = 4 * d, Hs - 4 * d
    if zb > za:
        out["eta_slab"] = eta_region(state, za, zb, tube_radius)
        if tube_radius > 2 * d:  # no core region in a tube of R <= 2d
            out["eta_core"] = eta_region(state, za, zb, tube_radius - 2 * d)
        out["slab_m"] = [za, zb]
    from scipy.spatial import cKDTree

    p = state.pos[sel]
    tree = cKDTree(p)
    pairs = tree.query_pairs(2 * r.max(), output_type="ndarray")
    if len(pairs):
        dist = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
        ov = r[pairs[:, 0]] + r[pairs[:, 1]] - dist
        touch = ov > 0
        out["contacts_per_grain"] = float(2 * touch.sum() / max(1, len(r)))
        out["overlap_max_over_d"] = float(ov.max(initial=0) / d) if touch.any() else 0.0
        out["overlap_mean_over_d"] = float(ov[touch].mean() / d) if touch.any() else 0.0
    rho = np.hypot(p[:, 0], p[:, 1])
    out["overlap_wall_max_over_d"] = float(max(np.clip(rho + r - tube_radius, 0, None).max(initial=0),
                                               np.clip(r - p[:, 2], 0, None).max(initial=0)) / d)
    return out
