"""Is a run's compaction homogeneous? Per-cycle displacements against depth and the radial packing profile.

The paper calls freeze-thaw a soft, homogeneous driving. Three measures on a
run folder's per-cycle snapshots (``RUN/snapshots/cycle_NNN.npz``, grains
only, matched by id), in grain diameters d:

* **Displacement against depth**: per cycle n -> n+1, in 1 d bins of depth
  below the pile top at cycle n, split into the core (r < R/2) and the ring
  (r > R/2): the mean and sd of the vertical displacement and the mean
  horizontal one (`displacement_profile`). A shear band shows as a depth
  where the horizontal displacement jumps.
* **The roll measure** (`roll`): per cycle, the mean vertical displacement
  of the core's grains minus the ring's, both over the bulk depths (from
  ``margin_d`` below the pile top to ``margin_d`` above the lowest bin,
  bins weighted by their grain counts); then its mean over the cycles, a
  95 % t interval, and the cycles in which the core went up relative to
  the ring. Compaction or dilation that is uniform across the radius gives
  0 at every depth; a convection roll (up the axis and down the wall, or the
  reverse) gives one sign cycle after cycle.
* **Radial packing profile** (`radial_profile`): the solid fraction in
  0.1 d wide cylindrical shells over the bulk height (2 d above the floor
  to 3 d below the top), from random sample points tested against the
  nearest grain (equal spheres; cKDTree), at any snapshot; the wall layer's
  ordering is its peaks near the wall.

The tube's axis is the z axis (as in the engine) and its radius comes from
``RUN/scene.toml`` unless given.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ftlab.errors import InputError


def snapshots(run) -> list[Path]:
    """The run's per-cycle snapshots in cycle order; at least one, else a clear error."""
    run = Path(run)
    snaps = sorted((run / "snapshots").glob("cycle_*.npz"))
    if not snaps:
        raise InputError(f"{run}: no snapshots/cycle_NNN.npz (a run folder of `ftlab sim run` or of an ensemble)")
    return snaps


def tube_radius(run, radius: float | None = None) -> float:
    """``radius`` if given, else the tube radius of ``RUN/scene.toml``."""
    if radius is not None:
        if not (np.isfinite(radius) and radius > 0):
            raise InputError(f"tube radius {radius!r}: expected a positive length in m")
        return float(radius)
    from ftlab.sim.scene import load_scene

    p = Path(run) / "scene.toml"
    if not p.is_file():
        raise InputError(f"{run}: no scene.toml to take the tube radius from (give it: --tube-radius)")
    c = load_scene(p).container
    if c.kind != "cylinder":
        raise InputError(f"{p}: container is {c.kind!r}, not a tube: these measures are for a cylinder")
    return float(c.radius)


def _grains(path):
    from ftlab.sim.io import load_snapshot

    st, _ = load_snapshot(path)
    g = st.kind == 0
    order = np.argsort(st.id[g])
    return st.id[g][order], st.pos[g][order], st.radius[g][order]


def displacement_profile(run, radius: float | None = None) -> list[dict]:
    """Rows (cycle, depth_d, region, n, dz_mean_d, dz_sd_d, dxy_mean_d), one per cycle, 1 d depth bin
    and region ('core': r < R/2, 'ring': r > R/2) with at least 3 grains; ``cycle`` is the later one."""
    snaps = snapshots(run)
    R = tube_radius(run, radius)
    if len(snaps) < 2:
        raise InputError(f"{run}: one snapshot only ({snaps[0].name}): displacements need two cycles")
    rows = []
    prev = _grains(snaps[0])
    for a, b in zip(snaps[:-1], snaps[1:]):
        ia, pa, ra = prev
        prev = ib, pb, _ = _grains(b)
        if not np.array_equal(ia, ib):
            raise InputError(f"{a} and {b} hold different grains (ids): not one run's cycles")
        d = float(2 * ra.mean())
        top = float((pa[:, 2] + ra).max())
        depth = (top - pa[:, 2]) / d
        dz = (pb[:, 2] - pa[:, 2]) / d
        dxy = np.hypot(*(pb[:, :2] - pa[:, :2]).T) / d
        ring = np.hypot(pa[:, 0], pa[:, 1]) > R / 2
        cyc = int(b.stem.split("_")[1])
        k = np.floor(depth).astype(int)
        for j in range(int(k.max()) + 1):
            for name, m in (("core", ~ring), ("ring", ring)):
                sel = m & (k == j)
                if sel.sum() >= 3:
                    rows.append({"cycle": cyc, "depth_d": j + 0.5, "region": name, "n": int(sel.sum()),
                                 "dz_mean_d": float(dz[sel].mean()), "dz_sd_d": float(dz[sel].std(ddof=1)),
                                 "dxy_mean_d": float(dxy[sel].mean())})
    return rows


def roll(rows, margin_d: float = 2.0) -> dict:
    """The roll measure (module doc) of one run's `displacement_profile` rows: ``core_minus_ring_d`` (mean
    over the cycles, d per cycle), ``ci95_lo``/``ci95_hi`` (t interval; NaN with one cycle), ``cycles``,
    ``cycles_core_up`` and ``per_cycle`` (the cycles' values)."""
    from scipy import stats

    if not rows:
        raise InputError("roll: no displacement rows")
    deep = max(r["depth_d"] for r in rows)
    per = {}
    for r in rows:
        if margin_d < r["depth_d"] < deep - margin_d:
            c = per.setdefault(r["cycle"], {"core": [0.0, 0], "ring": [0.0, 0]})
            c[r["region"]][0] += r["n"] * r["dz_mean_d"]
            c[r["region"]][1] += r["n"]
    x = np.array([v["core"][0] / v["core"][1] - v["ring"][0] / v["ring"][1]
                  for _, v in sorted(per.items()) if v["core"][1] and v["ring"][1]])
    if not x.size:
        raise InputError(f"roll: no depth bin between {margin_d} d below the top and {margin_d} d above the "
                         "floor holds both core and ring grains (a pile too shallow for this margin)")
    n = x.size
    h = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    m = float(x.mean())
    return {"core_minus_ring_d": m, "ci95_lo": m - h, "ci95_hi": m + h, "cycles": int(n),
            "cycles_core_up": int((x > 0).sum()), "per_cycle": x.tolist()}


def radial_profile(snapshot, radius: float, *, n_points: int = 400_000, seed: int = 0,
                   floor_d: float = 2.0, top_d: float = 3.0, shell_d: float = 0.1) -> list[dict]:
    """Rows (r_over_d, wall_dist_d, phi): the solid fraction in shells ``shell_d`` wide between
    ``floor_d`` above the lowest grain's bottom and ``top_d`` below the highest grain's top, from
    ``n_points`` uniform sample points (the same ``seed``, the same points)."""
    from scipy.spatial import cKDTree

    _, p, r = _grains(snapshot)
    d = float(2 * r.mean())
    z0, z1 = float((p[:, 2] - r).min()) + floor_d * d, float((p[:, 2] + r).max()) - top_d * d
    if not z1 > z0:
        raise InputError(f"{snapshot}: the pile is under {floor_d + top_d:g} d deep: no bulk height for a profile")
    rng = np.random.default_rng(seed)
    rr = radius * np.sqrt(rng.random(n_points))
    th = 2 * np.pi * rng.random(n_points)
    q = np.c_[rr * np.cos(th), rr * np.sin(th), z0 + (z1 - z0) * rng.random(n_points)]
    dist, idx = cKDTree(p).query(q)
    inside = dist < r[idx]  # inside the nearest centre's sphere (exact for equal spheres)
    edges = np.arange(0.0, radius + 1e-12 * radius, shell_d * d)
    k = np.digitize(rr, edges) - 1
    out = []
    for j in range(len(edges) - 1):
        m = k == j
        if m.any():
            rc = 0.5 * (edges[j] + edges[j + 1])
            out.append({"r_over_d": rc / d, "wall_dist_d": (radius - rc) / d, "phi": float(inside[m].mean())})
    return out
