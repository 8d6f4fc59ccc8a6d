"""The freeze–thaw protocol: void spheres grow in the pores, shrink, go; the pile settles.

``ftlab sim run SCENE --out RUN [--resume] [--quiet]`` calls :func:`run_protocol`.
Each cycle, on the current pile (``docs/freeze_thaw.md`` has every key):

1. **Pores** (:func:`ftlab.sim.voids.find_voids`): Delaunay of the grain
   centres, one void of water density per tetrahedron, at the circumcentre,
   with the largest radius that overlaps no grain (times
   ``void_radius_fraction``), inside the tube and under the pile's top
   surface.  The water layer above the pile gets no voids.
2. **Ice**: voids that overlap at insertion are linked by harmonic springs
   (stiffness ``link_stiffness``, rest length = distance at insertion, fixed
   or growing with the ice, ``link_rest``).  Voids do not touch each other
   by contact (the ice network is held by its links only); they touch grains
   and walls with the grains' law and friction ``void_friction``.
3. **Freeze**: the void radii grow linearly by ``dilation`` over
   ``freeze_steps`` (radius updates every ``ramp_chunk`` steps), then hold for
   ``hold_steps``; viscous drag of time ``drag_time`` acts on every particle.
4. **Thaw**: the radii shrink back over ``thaw_steps`` (drag on or off,
   ``thaw_drag``), the voids are removed, and the grains settle (no drag;
   with a ``[water]`` table its buoyancy and drag, `ftlab.sim.water`)
   until KE/(N m g d) < ``settle_ke`` or ``settle_max_steps``.
5. **Measure**: ``eta_bulk`` and ``sigma_v`` (bulk Voronoi cells,
   :mod:`ftlab.structure`), ``eta_height``, the rise during the freeze, voids
   and links per grain; snapshot and cells written, ``cycles.csv`` updated.

Void masses: the inertial mass of a void is max(m_water, ``void_mass_floor``
m_grain) (mass scaling, so that voids run at the grains' time step); their
weight is the true total water weight, spread evenly (per-kind gravity
g Σm_water / Σm_inertial), or none (``void_weight = false``).

Resume: every cycle starts from the snapshot of the previous one (also in
an uninterrupted run), so a run killed anywhere and resumed with
``--resume`` repeats the interrupted cycle exactly and ends with the same
numbers as an uninterrupted run (same thread count).
"""
from __future__ import annotations

import csv
import io as _io
import math
import sys
import time as _time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ftlab.errors import InputError, NumericalError
from ftlab.provenance import atomic_write_text, host, versions, write_json
from ftlab.sim._libm import cube
from ftlab.sim.config import FromTable

__all__ = ["FreezeThawConfig", "run_protocol", "run_cycle", "void_params", "CYCLE_COLUMNS",
           "heave_bound", "pore_volume", "void_pore_fraction", "ice_dilation"]

CYCLE_COLUMNS = ("cycle", "eta_bulk", "eta_height", "eta_core", "sigma_v", "mu_v", "k", "ks", "n_bulk",
                 "H_top_mm", "rise_mm", "rise_ramp_mm", "rise_bound_mm", "void_pore_fraction",
                 "dilation_used", "overlap_freeze_d", "voids_per_grain", "links_per_grain",
                 "n_voids", "n_links", "n_grains", "void_radius_median_d", "min_gap_d",
                 "settle_steps", "static", "ke_end_mgd", "steps", "wall_s", "cpu_s", "t_voids_s",
                 "t_freeze_s", "t_thaw_s", "t_settle_s", "t_measure_s")


@dataclass(frozen=True)
class FreezeThawConfig(FromTable):
    """The ``[freeze_thaw]`` table of a scene (SI units; "d" = grain diameter).

    See ``docs/freeze_thaw.md`` for each key's effect and the measurements
    behind its default.
    """

    cycles: int = 20                    # freeze–thaw cycles after the initial pile (cycle 0)
    pile: str = ""                      # start from this pile (ftlab .npz, LAMMPS/LIGGGHTS dump, .gz, extended XYZ), relative to the scene file; "" = prepare one
    pile_resettle: bool = False         # with pile: settle it at the scene's contact first, as a pour's resettle does (cycle 0 is the result)
    dilation: float = 1.10              # linear growth factor of void radii at full freeze (1.03 = +9.3 % volume; see docs/reproduction.md for why 1.10)
    void_radius_fraction: float = 1.0   # void radius / largest radius that fits in its pore
    void_min_radius: float = 0.05       # d; smaller voids are dropped
    void_merge: float = 0.0             # d; voids whose centres are closer are merged (0 = one per tetrahedron)
    void_density: float = 1000.0        # kg/m^3, water (sets the void weight)
    void_mass_floor: float = 0.2        # inertial mass of a void >= this x grain mass (mass scaling)
    void_weight: bool = True            # voids carry the water's total weight
    void_weight_own: bool = False       # with void_weight: each void weighs its own water, m_w g (the LAMMPS peer's), not an equal share per inertial mass
    void_friction: float = 0.5          # sliding friction void–grain and void–wall
    void_rolling_friction: float = 0.0  # rolling friction void–grain and void–wall
    link_stiffness: float | None = None  # N/m; None: contact.kn
    link_rest: str = "fixed"            # "fixed": rest length = insertion distance; "grow": x current dilation
    freeze_steps: int = 10000           # time steps of the growth ramp
    hold_steps: int = 2000              # time steps held at full dilation
    thaw_steps: int = 8000              # time steps of the shrink ramp
    ramp_chunk: int = 50                # time steps between radius (and rest length) updates
    drag_time: float = 1e-3             # s; viscous drag on all particles while voids exist, its form set by drag_law (0 = off)
    thaw_drag: bool = True              # keep the drag on during the thaw ramp
    drag_law: str = "mass"              # "mass": F = -m v / drag_time, M = -I w / drag_time on every particle; "uniform": F = -(m_grain / drag_time) v on every particle, no torque (LAMMPS fix viscous, the peer's)
    settle_drag_time: float = 0.0       # s; drag on the grains while they settle after the thaw (water), 0 = none
    settle_ke: float = 1e-4             # static when KE per grain < settle_ke m g d (measured trade: docs/speed_accuracy.md)
    settle_chunk: int = 5000            # time steps between static checks
    settle_max_steps: int = 100000      # give up settling after this many steps (flagged in cycles.csv)
    settle_eta_tol: float = 0.0         # > 0: also static once eta_core and eta_height each moved < this between two checks (0 = off)
    void_dt_factor: float = 1.0         # void-phase time step / scene dt; its step counts are divided by it (same physical times)
    settle_dt_factor: float = 1.0       # settle time step / scene dt; settle_chunk and settle_max_steps divided by it
    bulk_margin: float = 2.0            # d; bulk Voronoi cells are this far from wall, bottom and top
    write_cells: bool = True            # write RUN/voronoi/cells_NNN.csv every cycle
    write_frozen: bool = False          # write RUN/snapshots/frozen_NNN.npz (grains + voids at full dilation) every cycle
    threads: int = 0                    # numba threads (0 = numba's default); results depend on it
    # ice and void rules (issue 16); the defaults reproduce the runs made before them bit for bit
    water_expansion: float = 0.09       # volumetric expansion of water on freezing, alpha (heave bound; void_growth "water"/"pore")
    void_growth: str = "dilation"       # "dilation": radii x dilation; "water": each void's volume x (1 + alpha); "pore": the voids add alpha x all the pore water
    void_void_contact: bool = False     # unlinked void pairs touch by contact (the LAMMPS peer's rule); linked pairs never (bonded only)
    voids_per_grain: float = 0.0        # > 0: merge voids toward this count per grain (bisected merge distance; replaces void_merge)
    freeze_front: str = "none"          # "none": every void grows at once; "wall" / "bottom" / "top": a front crosses the pile from there in each ramp (freeze and thaw)
    front_width: float = 0.25           # with freeze_front: the share of a ramp over which one void grows (or shrinks); 1 = no front

    TABLE = "freeze_thaw"

    def _validate(self, where):
        def bad(key, msg):
            raise InputError(f"{where}: key '{key}' {msg}")

        if self.cycles < 0:
            bad("cycles", "must be >= 0")
        if not 1.0 <= self.dilation <= 2.0:
            bad("dilation", f"is {self.dilation}; expected a linear factor in [1, 2] (1.03 = +9 % volume)")
        if not 0.0 < self.void_radius_fraction <= 1.0:
            bad("void_radius_fraction", "must be in (0, 1]")
        for key in ("void_min_radius", "void_merge", "void_friction", "void_rolling_friction",
                    "drag_time", "settle_drag_time", "bulk_margin"):
            if getattr(self, key) < 0:
                bad(key, "must be >= 0")
        if not self.void_density > 0:
            bad("void_density", "must be > 0 (kg/m^3)")
        if not self.void_mass_floor >= 0:
            bad("void_mass_floor", "must be >= 0 (grain masses)")
        if self.link_rest not in ("fixed", "grow"):
            bad("link_rest", f"is {self.link_rest!r}; expected 'fixed' or 'grow'")
        if self.link_stiffness == 0:
            bad("link_stiffness", "must be > 0 (N/m), or left out for contact.kn")
        for key in ("freeze_steps", "thaw_steps", "ramp_chunk", "settle_chunk"):
            if getattr(self, key) < 1:
                bad(key, "must be >= 1")
        for key in ("hold_steps", "settle_max_steps", "threads"):
            if getattr(self, key) < 0:
                bad(key, "must be >= 0")
        if not self.settle_ke > 0:
            bad("settle_ke", "must be > 0 (units of m g d)")
        if not 0.0 <= self.settle_eta_tol < 0.1:
            bad("settle_eta_tol", "must be in [0, 0.1) (a packing-fraction change; 0 = off)")
        for key in ("void_dt_factor", "settle_dt_factor"):
            if not 0.0 < getattr(self, key) <= 20.0:
                bad(key, "must be in (0, 20] (a multiple of the scene's time.dt; 1 = off)")
        if not 0.0 < self.water_expansion < 0.2:
            bad("water_expansion", f"is {self.water_expansion}; expected a volume fraction in (0, 0.2) "
                "(water expands by about 0.09 on freezing)")
        if self.drag_law not in DRAG_LAWS:
            bad("drag_law", f"is {self.drag_law!r}; expected one of " + ", ".join(map(repr, DRAG_LAWS)))
        if self.void_growth not in VOID_GROWTH:
            bad("void_growth", f"is {self.void_growth!r}; expected one of " + ", ".join(map(repr, VOID_GROWTH)))
        if self.void_growth != "dilation" and self.dilation != _DEFAULT_DILATION:
            # the growth then follows from water_expansion: a hand-set dilation would be ignored silently
            bad("dilation", f"= {self.dilation:g} is set, but void_growth = {self.void_growth!r} computes the "
                "growth from water_expansion and ignores it: set void_growth = \"dilation\" to use it, "
                "or leave dilation out")
        if self.voids_per_grain < 0:
            bad("voids_per_grain", "must be >= 0 (0 = off: void_merge sets the merging)")
        if self.freeze_front not in FREEZE_FRONTS:
            bad("freeze_front", f"is {self.freeze_front!r}; expected one of " + ", ".join(map(repr, FREEZE_FRONTS)))
        if not 0.0 < self.front_width <= 1.0:
            bad("front_width", f"is {self.front_width}; expected a share of the ramp in (0, 1]")
        if self.freeze_front == "none" and self.front_width != _DEFAULT_FRONT_WIDTH:
            # without a front every void grows over the whole ramp: a hand-set width would be ignored silently
            bad("front_width", f"= {self.front_width:g} is set, but freeze_front = \"none\" grows every void "
                "over the whole ramp and ignores it: set freeze_front (\"wall\", \"bottom\" or \"top\"), "
                "or leave front_width out")
        if self.voids_per_grain > 0 and self.void_merge > 0:
            bad("voids_per_grain", f"= {self.voids_per_grain:g} and void_merge = {self.void_merge:g} are both "
                "set; the target count sets the merge distance: leave void_merge out")

    def to_dict(self) -> dict:
        return asdict(self)


VOID_GROWTH = ("dilation", "water", "pore")
FREEZE_FRONTS = ("none", "wall", "bottom", "top")
_DEFAULT_FRONT_WIDTH = FreezeThawConfig.front_width  # likewise for front_width without a front
_DEFAULT_DILATION = FreezeThawConfig.dilation  # what a resolved scene.toml writes when void_growth sets F
DRAG_LAWS = ("mass", "uniform")
# keys added after runs were made: a resumed run's scene.toml that lacks them
# holds their defaults (see _same_but_cycles)
_NEW_KEYS = ("water_expansion", "void_growth", "void_void_contact", "voids_per_grain", "drag_law",
             "void_weight_own", "pile_resettle", "freeze_front", "front_width")


def void_phase_drag(cfg, mass, m_grain):
    """Per-particle drag rates (1/s) of the void phase (`Params.drag`).

    ``drag_law = "mass"``: every particle at 1/drag_time on translation and
    rotation, F = -m v / drag_time, M = -I w / drag_time (an (N,) array).
    ``"uniform"``: one coefficient gamma = m_grain / drag_time on every
    particle, F = -gamma v, and no torque, which is LAMMPS's
    ``fix viscous gamma`` (the freeze-thaw peer's drag): a particle of mass m
    is damped at the rate m_grain / (m drag_time), so a void at the mass
    floor 0.2 m_grain five times faster than a grain ((N, 2) array:
    translation, rotation).
    """
    c = 1.0 / cfg.drag_time
    if cfg.drag_law == "mass":
        return np.full(len(mass), c)
    return np.column_stack([c * m_grain / np.asarray(mass, np.float64), np.zeros(len(mass))])


# ----------------------------------------------------------------- freezing front
def front_coordinate(front, centres, tube_radius, H):
    """Where each void lies along a freezing front's path, u in [0, 1]: 0 where
    the front starts, 1 where it ends.

    ``"wall"``: u = 1 - rho / R (rho the void centre's distance from the tube
    axis): the heat leaves through the tube wall, the ice forms there first
    and grows inward. ``"bottom"``: u = z / H. ``"top"``: u = 1 - z / H
    (H: the pile top). Clipped to [0, 1].
    """
    c = np.asarray(centres, np.float64)
    if front == "wall":
        u = 1.0 - np.hypot(c[:, 0], c[:, 1]) / tube_radius
    elif front == "bottom":
        u = c[:, 2] / H
    elif front == "top":
        u = 1.0 - c[:, 2] / H
    else:
        raise ValueError(f"front_coordinate: no front {front!r}")
    return np.clip(u, 0.0, 1.0)


def front_progress(u, s, width):
    """Each void's own progress through a ramp whose overall progress is s in
    [0, 1], for a front that crosses u = 0 -> 1 at constant speed:
    p = clip((s - (1 - width) u) / width, 0, 1).

    The void at u starts at s = (1 - width) u and ends ``width`` later, so
    every void starts at its insertion size (p = 0 at s = 0) and ends at the
    full ramp (p = 1 at s = 1): the front changes when each void grows, not by
    how much. ``width = 1`` is no front (p = s for every void).
    """
    return np.clip((s - (1.0 - width) * np.asarray(u, np.float64)) / width, 0.0, 1.0)


# ----------------------------------------------------------------- ice accounting
def pore_volume(grain_volume, tube_radius, H):
    """The pore water below the pile top, m^3: pi R^2 H - V_g.

    H (m): the top as the camera sees it (`ftlab.sim.measure.top_height`),
    V_g (m^3): the grains' total volume, so that V_w = (1 - eta) pi R^2 H
    with eta = V_g / (pi R^2 H), the experiment's packing fraction
    (`eta_height`). Raises NumericalError when it is not positive.
    """
    pore = math.pi * tube_radius**2 * H - grain_volume
    if not pore > 0:
        raise NumericalError(f"freeze_thaw: pore volume below the top is {pore:.3g} m^3 (H = {H:.4g} m): "
                             "the pile top is below the grains' solid height; the pile is not in the tube")
    return float(pore)


def heave_bound(grain_volume, tube_radius, H, alpha):
    """The largest rise of the pile top that the freezing pore water can make, m.

    The pile of height H (m) in a tube of radius R holds grains of total
    volume V_g; the rest of the cylinder below the top is pore water,
    V_w = pi R^2 H - V_g = (1 - eta) pi R^2 H (`pore_volume`). Freezing
    expands it by alpha V_w. If all of that went into lifting the pile top
    (none into the water layer above, none sideways: the tube is rigid, and
    the grains are incompressible), the top would rise by
    alpha V_w / (pi R^2)::

        rise_bound = (1 - eta) * alpha * H

    A rise above it means the grain skeleton dilated by more than the ice's
    volume (the voids wedge grains apart and open pore space that no ice
    fills). For a 22 mm pile at eta = 0.59 and alpha = 0.09: 0.81 mm.
    """
    return alpha * pore_volume(grain_volume, tube_radius, H) / (math.pi * tube_radius**2)


def void_pore_fraction(void_radii, pore):
    """The fraction of the pore water (``pore``, m^3) that voids of radii
    ``void_radii`` (m, at insertion) stand for: sum 4/3 pi r^3 / pore
    (the overlaps of linked voids counted twice, as their growth counts
    them: each void's volume grows by F^3 - 1)."""
    return float((4.0 / 3.0 * np.pi * cube(void_radii)).sum() / pore)


def ice_dilation(cfg, fraction):
    """The linear growth factor F of the void radii at full freeze.

    ``void_growth``:

    - ``"dilation"``: the hand-set ``dilation``;
    - ``"water"``: each void is the ice of the water it occupies: its volume
      grows by alpha, F = (1 + alpha)^(1/3) (1.0291 at alpha = 0.09); the
      pore water outside the voids (1 - ``fraction``) expands too but
      pushes on nothing in this model;
    - ``"pore"``: the voids carry the expansion of all the pore water below
      the top: sum (F^3 - 1) V_void = alpha V_pore, F = (1 + alpha /
      fraction)^(1/3).
    """
    a = cfg.water_expansion
    if cfg.void_growth == "dilation":
        return float(cfg.dilation)
    if cfg.void_growth == "water":
        return float((1.0 + a) ** (1.0 / 3.0))
    F = float((1.0 + a / fraction) ** (1.0 / 3.0)) if fraction > 0 else math.inf
    if not F <= 2.0:
        raise NumericalError(f"freeze_thaw: void_growth = 'pore' needs a growth factor {F:.3g} > 2 (the voids "
                             f"stand for only {fraction:.3g} of the pore water): use void_growth = 'water' "
                             "or larger voids (void_radius_fraction)")
    return F


# ----------------------------------------------------------------- engine set-up
def _kn_link(scene, cfg):
    return float(scene.contact.kn if cfg.link_stiffness is None else cfg.link_stiffness)


VOID_PHASE_OVERLAP = 0.2   # d: grain-grain and grain-wall overlap allowed while voids exist


def void_params(scene, cfg, *, drag=None, void_gravity=0.0):
    """Engine parameters with two kinds, grains (0) and voids (1).

    Grain–grain and grain–wall: the scene's law.  Void–grain and void–wall:
    the same stiffness and restitution, friction ``void_friction`` and
    ``void_rolling_friction``.  Void–void: no contact; two voids are not
    even neighbours (``collide``: left out of the neighbour list), the links
    hold the ice.  With ``void_void_contact`` voids touch each other with
    the same law and friction (the LAMMPS peer's rule); the linked pairs are
    then left out of contact by the engine (`Engine.set_bonds` with
    ``exclude_contact``), so a link is their only interaction.
    """
    base = scene.engine_params(n_kinds=2)
    kn = float(base.kn[0, 0])
    mu, mur = float(base.mu[0, 0]), float(base.mu_roll[0, 0])
    muv, murv = float(cfg.void_friction), float(cfg.void_rolling_friction)
    kn_t = np.array([[kn, kn], [kn, kn]])
    vv = bool(cfg.void_void_contact)
    mu_t = np.array([[mu, muv], [muv, muv if vv else 0.0]])
    mur_t = np.array([[mur, murv], [murv, murv if vv else 0.0]])
    # the ice squeezes grains together and against the wall far harder than
    # gravity does: grain overlaps up to VOID_PHASE_OVERLAP (of d) are allowed
    # while voids exist (the linear law is as stable there; the guard is
    # against grains passing through each other), and each cycle records the
    # largest one at full freeze (overlap_hold_d in cycles.csv)
    ov = max(float(base.overlap_limit[0, 0]), VOID_PHASE_OVERLAP)
    ov_t = np.array([[ov, max(ov, 0.3)], [max(ov, 0.3), np.inf]])
    g = -scene.gravity.g
    return base.with_(kn=kn_t, collide=np.array([[True, True], [True, vv]]),
                      restitution=float(base.restitution[0, 0]),
                      kt_ratio=float(base.kt_ratio[0, 0]),
                      damping_t_ratio=float(base.damping_t_ratio[0, 0]), mu=mu_t, mu_roll=mur_t,
                      overlap_limit=ov_t,
                      wall_kn=np.array([float(base.wall_kn[0])] * 2),
                      wall_restitution=np.array([float(base.wall_restitution[0])] * 2),
                      wall_kt_ratio=np.array([float(base.wall_kt_ratio[0])] * 2),
                      wall_damping_t_ratio=np.array([float(base.wall_damping_t_ratio[0])] * 2),
                      wall_mu=np.array([float(base.wall_mu[0]), muv]),
                      wall_mu_roll=np.array([float(base.wall_mu_roll[0]), murv]),
                      wall_overlap_limit=np.array([max(float(base.wall_overlap_limit[0]), VOID_PHASE_OVERLAP),
                                                   max(ov, 0.3)]),
                      gravity=np.array([[0.0, 0.0, g], [0.0, 0.0, g * void_gravity]]),
                      drag=drag, check_energy=False)


def _ke_mgd(eng, scene, n_grains):
    g = scene.gravity.g if scene.gravity.g > 0 else 1.0
    ke = eng.kinetic_energy(kind=0)
    return ke / (max(n_grains, 1) * scene.grain_mass * g * scene.grains.diameter)


def _settle_probe(eng, scene):
    """(eta_core, eta_height) of the grains now: what the settle's early stop
    watches (eta_core as in `measure`; 0 where its slab is empty)."""
    from ftlab.sim.measure import eta_height, eta_region, top_height

    st, R, d = eng.state, scene.tube_radius, scene.grains.diameter
    H = top_height(st, R)
    core = eta_region(st, 4 * d, H - 4 * d, R - 2 * d) if H > 8 * d and R > 2 * d else 0.0
    return np.array([core, eta_height(st, R)])


def settle(eng, scene, cfg, n_grains):
    """Run in chunks until KE per grain < settle_ke m g d or settle_max_steps.

    With ``settle_eta_tol`` > 0 the settle also ends (static) once eta_core
    and eta_height have each changed by less than that between two
    consecutive checks, ``settle_chunk`` steps apart: the packing has stopped
    changing while rattlers and the top layer still carry kinetic energy
    (docs/speed_accuracy.md, the settle trajectory).
    Returns (steps, static, ke_mgd)."""
    steps = 0
    ke = _ke_mgd(eng, scene, n_grains)
    prev = None
    while steps < cfg.settle_max_steps:
        k = min(cfg.settle_chunk, cfg.settle_max_steps - steps)
        eng.run(k)
        steps += k
        ke = _ke_mgd(eng, scene, n_grains)
        if ke < cfg.settle_ke:
            return steps, True, ke
        if cfg.settle_eta_tol > 0:
            now = _settle_probe(eng, scene)
            if prev is not None and float(np.abs(now - prev).max()) < cfg.settle_eta_tol:
                return steps, True, ke
            prev = now
    return steps, ke < cfg.settle_ke, ke


def _steps(n, factor, least=0):
    """A step count for a time step ``factor`` times the scene's: the same
    physical time (n unchanged when factor is 1)."""
    return n if factor == 1.0 else max(least, int(round(n / factor)))


def _engine(state, params, factor, key, threads):
    """An Engine at ``factor`` x the params' dt; a dt beyond the stability
    limit names the scene key to lower."""
    from ftlab.sim.engine import Engine

    if factor == 1.0:
        return Engine(state, params, threads=threads)
    try:
        return Engine(state, params.with_(dt=params.dt * factor), threads=threads)
    except NumericalError as exc:
        raise NumericalError(f"freeze_thaw.{key} = {factor:g}: {exc}; lower freeze_thaw.{key}"
                             + (" or raise freeze_thaw.void_mass_floor (the voids' mass sets the "
                                "shortest collision time)" if key == "void_dt_factor" else "")) from None


# ----------------------------------------------------------------- one cycle
def run_cycle(state, scene, cfg, *, threads=None):
    """One freeze–thaw cycle on a grain-only ``state`` (not modified).

    Returns
    -------
    (State, dict)
        The settled grain state, and the cycle's figures (rise, counts,
        steps, timings; the measurement is done by the caller).
    """
    from ftlab.sim.measure import top_height
    from ftlab.sim.state import GRAIN, VOID, State
    from ftlab.sim.state import spatial_order
    from ftlab.sim.voids import find_links, find_voids

    R = scene.tube_radius
    d = scene.grains.diameter
    mg = scene.grain_mass
    if (state.kind != GRAIN).any():
        raise InputError("run_cycle: the state must hold grains only (kind 0)")
    # grains in cell order (ids kept): neighbours close in memory
    st = state.select(spatial_order(state.pos, 2.0 * float(state.radius.max())))
    ng = st.n
    t0 = _time.perf_counter()
    H0 = top_height(st, R)
    vd = find_voids(st.pos, st.radius, R, H0, z_bottom=0.0, fraction=cfg.void_radius_fraction,
                    min_radius=cfg.void_min_radius * d, merge_distance=cfg.void_merge * d, link=False,
                    target_count=int(round(cfg.voids_per_grain * ng)))
    t_l = _time.perf_counter()
    links, rest = find_links(vd.centres, vd.radii)
    vd = replace(vd, links=links, rest=rest)
    t_links = _time.perf_counter() - t_l
    nv = vd.n
    if nv == 0:
        raise InputError("freeze_thaw: no pore could hold a void (pile too small or void_min_radius too large)")
    r0 = vd.radii.copy()
    vg_grains = float((4.0 / 3.0 * np.pi * cube(st.radius)).sum())
    phi_v = void_pore_fraction(r0, pore_volume(vg_grains, R, H0))
    F = ice_dilation(cfg, phi_v)
    mw = cfg.void_density * 4.0 / 3.0 * np.pi * cube(r0)
    mi = np.maximum(mw, cfg.void_mass_floor * mg)
    start = int(st.id.max()) + 1
    voids = State(pos=vd.centres, vel=np.zeros((nv, 3)), omega=np.zeros((nv, 3)), radius=r0,
                  mass=mi, inertia=0.4 * mi * r0**2, kind=np.full(nv, VOID),
                  id=np.arange(start, start + nv), step=st.step, time=st.time,
                  rng_state=st.rng_state)
    both = st.concat(voids)
    both.step, both.time = st.step, st.time
    vg = float(mw.sum() / mi.sum()) if cfg.void_weight else 0.0
    own = cfg.void_weight and cfg.void_weight_own
    if own:  # gravity on the voids at 1, scaled per void by m_w / m_inertial: weight m_w g each
        vg = 1.0
    drag = void_phase_drag(cfg, both.mass, mg) if cfg.drag_time > 0 else None
    pv = void_params(scene, cfg, drag=drag, void_gravity=vg)
    if own:
        pv = pv.with_(gravity_scale=np.concatenate([np.ones(ng), mw / mi]))
    fv = cfg.void_dt_factor
    eng = _engine(both, pv, fv, "void_dt_factor", threads)
    kl = _kn_link(scene, cfg)
    rest0 = vd.rest.copy()
    if len(rest0):
        eng.set_bonds(ng + vd.links[:, 0], ng + vd.links[:, 1], np.full(len(rest0), kl), rest0.copy(),
                      exclude_contact=bool(cfg.void_void_contact))
    grain_r = st.radius.copy()
    t_voids = _time.perf_counter() - t0

    # a freezing front: each void's growth follows the front's passage (front_progress)
    u_front = (front_coordinate(cfg.freeze_front, vd.centres, R, H0) if cfg.freeze_front != "none" else None)

    def set_factor(f):
        eng.set_radii(np.concatenate([grain_r, r0 * f]))
        if cfg.link_rest == "grow" and len(rest0):
            # per-void factors (a front): a link's rest length grows with the mean of its two voids'
            eng.bonds_r0[:] = rest0 * (f if np.ndim(f) == 0 else 0.5 * (f[vd.links[:, 0]] + f[vd.links[:, 1]]))

    chunk = _steps(cfg.ramp_chunk, fv, least=1)
    n_freeze, n_hold, n_thaw = (_steps(cfg.freeze_steps, fv, 1), _steps(cfg.hold_steps, fv),
                                _steps(cfg.thaw_steps, fv, 1))
    builds = []  # neighbour-list builds at the end of each void phase

    def ramp(f_from, f_to, nsteps):
        nch = max(1, int(math.ceil(nsteps / chunk)))
        done = 0
        for c in range(nch):
            k = min(chunk, nsteps - done)
            if u_front is None:
                set_factor(f_from + (f_to - f_from) * (c + 1) / nch)
            else:
                set_factor(f_from + (f_to - f_from) * front_progress(u_front, (c + 1) / nch, cfg.front_width))
            eng.run(k)
            done += k

    t1 = _time.perf_counter()
    phase = "freeze"
    try:
        ramp(1.0, F, n_freeze)
        H_ramp = top_height(eng.state, R)
        builds.append(int(eng.stats["list_builds"]))
        t_h = _time.perf_counter()
        if n_hold:
            eng.run(n_hold)
        t_hold = _time.perf_counter() - t_h
        builds.append(int(eng.stats["list_builds"]))
        H_hold = top_height(eng.state, R)
        frozen = eng.state.copy() if cfg.write_frozen else None
        ov_hold = eng.max_overlap(kind=GRAIN)
        ci, cj, cov = eng.contacts()
        gg = (eng.state.kind[ci] == GRAIN) & (eng.state.kind[cj] == GRAIN)
        ov_freeze = float((cov[gg] / (2.0 * np.minimum(eng.state.radius[ci[gg]],
                                                       eng.state.radius[cj[gg]]))).max(initial=0.0))
        t_freeze = _time.perf_counter() - t1
        t2 = _time.perf_counter()
        phase = "thaw"
        if not cfg.thaw_drag and drag is not None:
            eng.set_params(replace(eng.params, drag=None))
        ramp(F, 1.0, n_thaw)
    except NumericalError as exc:
        # name the protocol's knobs: in the void phase it is the ice, not dt
        raise NumericalError(
            f"freeze_thaw: during the {phase} (dilation {F:g}, grain overlaps allowed up to "
            f"{VOID_PHASE_OVERLAP:g} d while voids exist): {exc}. The ice squeezes this pile too "
            f"hard: lower freeze_thaw.dilation, lengthen freeze_thaw.freeze_steps, or soften "
            f"the links (freeze_thaw.link_stiffness)") from None
    H_thaw = top_height(eng.state, R)
    builds.append(int(eng.stats["list_builds"]))
    steps_void = n_freeze + n_hold + n_thaw
    grains = eng.state.select(eng.state.kind == GRAIN)
    t_thaw = _time.perf_counter() - t2
    t3 = _time.perf_counter()
    pg = scene.engine_params()
    if cfg.settle_drag_time > 0:
        pg = pg.with_(drag=np.full(grains.n, 1.0 / cfg.settle_drag_time))
    if scene.water is not None and scene.water.on:
        # the water: buoyancy and drag, hindered by the bed's solid fraction now
        from ftlab.sim.measure import eta_height
        from ftlab.sim.water import wet_params

        pg = wet_params(pg, scene, scene.water, phi=eta_height(grains, R))
    fs = cfg.settle_dt_factor
    eng2 = _engine(grains, pg, fs, "settle_dt_factor", threads)
    cfg_s = cfg if fs == 1.0 else replace(cfg, settle_chunk=_steps(cfg.settle_chunk, fs, 1),
                                          settle_max_steps=_steps(cfg.settle_max_steps, fs))
    nset, static, ke = settle(eng2, scene, cfg_s, ng)
    out = eng2.state
    t_settle = _time.perf_counter() - t3
    if out.n != ng:
        raise NumericalError(f"freeze_thaw: {ng - out.n} grains lost during the cycle")
    info = {
        "rise_mm": 1e3 * (H_hold - H0), "rise_ramp_mm": 1e3 * (H_ramp - H0),
        "rise_bound_mm": 1e3 * heave_bound(vg_grains, R, H0, cfg.water_expansion),
        "void_pore_fraction": phi_v, "dilation_used": F, "overlap_freeze_d": ov_freeze,
        "void_merge_d": vd.merge_distance / d,
        "H_thaw_mm": 1e3 * H_thaw, "voids_per_grain": nv / ng, "links_per_grain": len(rest0) / ng,
        "n_voids": nv, "n_links": int(len(rest0)), "n_tetrahedra": vd.n_tetrahedra,
        "void_radius_median_d": float(np.median(r0) / d), "min_gap_d": float(vd.min_gap / d),
        "overlap_hold_d": ov_hold,
        "settle_steps": int(nset), "static": bool(static), "ke_end_mgd": float(ke),
        "steps": int(steps_void + nset), "t_voids_s": t_voids, "t_freeze_s": t_freeze,
        "t_thaw_s": t_thaw, "t_settle_s": t_settle, "steps_void": int(steps_void),
        "list_builds_void": int(eng.stats["list_builds"]),
        "list_builds_settle": int(eng2.stats["list_builds"]),
        "frozen_state": frozen,  # popped by the caller: not a cycles.csv column
        # where a cycle's particle-steps go (benchmarks/bench_cycle.py, docs/performance.md)
        "t_links_s": t_links, "t_hold_s": t_hold, "steps_freeze": n_freeze, "steps_hold": n_hold,
        "steps_thaw": n_thaw, "list_builds_freeze": builds[0], "list_builds_hold": builds[1] - builds[0],
        "list_builds_thaw": builds[2] - builds[1],
        "settle_stop": "ke" if ke < cfg.settle_ke else ("eta" if static else "cap"),
    }
    return out, info


# ----------------------------------------------------------------- measurement
def measure(state, scene, cfg):
    """Packing fractions and Voronoi statistics of a grain state.

    Returns (dict, cells DataFrame or None).  ``sigma_v`` and ``mu_v`` are in
    units of d^3 (d = grain diameter), as the paper's Fig. 6.  ``eta_core``
    (slab 4d..H-4d empty or R <= 2d) and ``k`` (all bulk cells equal) are
    None where not defined: an empty cell in cycles.csv, never NaN.
    """
    from ftlab.sim.measure import eta_height, eta_region, top_height
    from ftlab.containers import Container
    from ftlab.structure import bulk_summary, voronoi_cells

    R = scene.tube_radius
    d = scene.grains.diameter
    H = top_height(state, R)
    row = {"H_top_mm": 1e3 * H, "eta_height": eta_height(state, R), "n_grains": int(state.n)}
    za, zb = 4 * d, H - 4 * d
    # not defined (slab or core empty: tube or pile too small) -> None, an
    # empty cell in cycles.csv, never NaN (DESIGN.md "Errors")
    row["eta_core"] = eta_region(state, za, zb, R - 2 * d) if zb > za and R > 2 * d else None
    # floor at z = 0, open top (the pile's free surface closes the cells)
    cells = voronoi_cells(state.pos, state.radius, Container.cylinder(R), ids=state.id,
                          bulk_margin=cfg.bulk_margin)
    try:
        bs = bulk_summary(cells)
    except InputError as exc:
        raise InputError(f"freeze_thaw: {exc} (bulk_margin = {cfg.bulk_margin} d in a pile of "
                         f"{state.n} grains; lower freeze_thaw.bulk_margin or use more grains)") from None
    row.update(eta_bulk=bs["eta"], sigma_v=bs["sigma_v"] / d**3, mu_v=bs["mu_v"] / d**3,
               k=bs["k"], ks=bs["ks"], n_bulk=bs["n_bulk"])  # ks: KS distance to the k-Gamma
    return row, cells


# ----------------------------------------------------------------- the run
def _write_rows(path: Path, rows):
    cols = list(CYCLE_COLUMNS)
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k, "")) for k in cols})
    atomic_write_text(path, buf.getvalue())


def _fmt(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)
    return v


def resolved_toml(scene, cfg) -> str:
    """The scene with every [freeze_thaw] default written out."""
    return replace(scene, freeze_thaw=cfg).to_toml()


def run_protocol(scene_path, out_dir, resume: bool = False, quiet: bool = False,
                 overrides: dict | None = None):
    """Run a freeze–thaw scene: initial pile (cycle 0) then ``cycles`` cycles.

    Writes under ``out_dir``: ``cycles.csv`` (one row per cycle, columns
    :data:`CYCLE_COLUMNS`), ``scene.toml`` (resolved), ``manifest.json``,
    ``snapshots/cycle_NNN.npz``, ``voronoi/cells_NNN.csv``, and ``pile/``
    (the pile preparation, when the scene does not name a ``pile``).

    ``resume``: continue from the last complete cycle of a killed run.
    ``overrides``: dotted scene keys set on the file's (``--set``; see
    `ftlab.sim.scene.load_scene`); the run's ``scene.toml`` records them.
    Returns 0 (all settles static) or 1 (some cycle hit settle_max_steps;
    ``manifest.json`` lists them, :mod:`ftlab.sim.runstatus` reads them).
    Everything that can be checked before the pile is (scene, pile file,
    output folder, lock: :mod:`ftlab.sim.runfolder`), before anything is written.
    """
    from ftlab.sim.scene import load_scene

    scene = load_scene(scene_path, overrides)
    cfg = FreezeThawConfig.from_table(scene.freeze_thaw, str(scene_path))
    if scene.container.kind != "cylinder":
        raise InputError(f"{scene_path}: table [container]: freeze_thaw needs kind = 'cylinder'")
    threads = cfg.threads or None
    import numba

    # the engine's chunk count and numba's pool size both follow `threads`
    # (restored on return): with both cores busy, a 2-thread pool was 5-20x
    # slower per step than 1 thread here (docs/reproduction.md, "Cost")
    old_threads = numba.get_num_threads()
    if threads:
        numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
    try:
        return _run_protocol(scene, cfg, scene_path, out_dir, resume, quiet, threads)
    finally:
        numba.set_num_threads(old_threads)


def _run_protocol(scene, cfg, scene_path, out_dir, resume, quiet, threads):
    from ftlab.outputs import check_out_dir
    from ftlab.sim.runfolder import check_run_folder, run_lock

    out = check_out_dir(out_dir, f"--out {out_dir}")
    toml = resolved_toml(scene, cfg)
    pile = _start_pile(scene, cfg, scene_path)  # validated before anything is written
    # a resumed run may ask for more cycles; anything else must match
    how = check_run_folder(out, toml, resume,
                           same=lambda old, new: _same_but_cycles(old) == _same_but_cycles(new))
    out.mkdir(parents=True, exist_ok=True)
    with run_lock(out):
        return _run_cycles(scene, cfg, scene_path, out, toml, how == "resume", pile, quiet, threads)


def _start_pile(scene, cfg, scene_path):
    """The initial pile named by ``freeze_thaw.pile`` (grains only), checked
    for overlaps; or None after checking that the scene can be poured."""
    from ftlab.sim.io import read_pile
    from ftlab.sim.measure import pile_summary
    from ftlab.sim.scene import check_pourable

    if not cfg.pile:
        check_pourable(scene)
        return None
    p = Path(cfg.pile)
    if not p.is_absolute():
        p = Path(scene_path).parent / p
    st = read_pile(p, scene)  # an ftlab snapshot, a LAMMPS/LIGGGHTS dump or extended XYZ; grains only
    ov = pile_summary(st, scene.tube_radius, d=scene.grains.diameter)
    worst = max(ov.get("overlap_max_over_d", 0.0), ov["overlap_wall_max_over_d"])
    if worst > scene.stability.max_overlap:
        raise InputError(f"{p}: the input pile (freeze_thaw.pile) has grains overlapping by "
                         f"{worst:.3g} d (grain-grain or grain-wall), more than stability.max_overlap "
                         f"= {scene.stability.max_overlap:g}: it is not a settled packing of this "
                         "scene's grains and tube; settle it first (ftlab sim pile), or check "
                         "grains.diameter and container.diameter")
    return st


def resettle_pile(st, scene, *, quiet: bool = True, threads=None):
    """Settle a given pile at the scene's contact law, as the pour's resettle
    does (`ftlab.sim.pile`): chunks of ``prep.check_every`` steps until KE per
    grain < ``prep.ke_threshold`` m g d, within ``max(prep.max_time,
    prep.settle_time_after)`` s of simulated time. For a pile made at another
    contact (e.g. poured and resettled with rolling resistance and cycled
    without): it is not static at this one, and its first settle would
    otherwise be part of cycle 1. Returns (state, steps); warns (stderr) when
    it did not get static."""
    from ftlab.sim.engine import Engine
    from ftlab.sim.pile import settle as pile_settle

    params = scene.engine_params()
    if scene.water is not None and scene.water.pour:
        from ftlab.sim.water import wet_params

        params = wet_params(params, scene, scene.water)
    eng = Engine(st, params, threads=threads or None, sort_every=1000)
    s0 = int(eng.state.step)
    p = scene.prep
    static, ke = pile_settle(eng, scene, max_time=max(p.max_time, p.settle_time_after), chunk=p.check_every,
                             threshold=p.ke_threshold, quiet=quiet, desc=f"resettle mu={scene.contact.friction:g}")
    if not static:
        print(f"ftlab: warning: freeze_thaw.pile_resettle: the pile is not static after "
              f"{max(p.max_time, p.settle_time_after):g} s at the scene's contact (KE per grain {ke:.3g} m g d > "
              f"prep.ke_threshold {p.ke_threshold:g}); cycle 0 is where it got to", file=sys.stderr)
    return eng.state, int(eng.state.step) - s0


def _run_cycles(scene, cfg, scene_path, out, toml, resume, pile, quiet, threads):
    from ftlab.sim.io import load_snapshot, save_snapshot
    from ftlab.sim.runfolder import check_cycles, read_cycle_rows, read_manifest
    from ftlab.sim.runstatus import settle_status

    csv_path = out / "cycles.csv"
    man_path = out / "manifest.json"
    rows = read_cycle_rows(csv_path) if resume else []
    man = read_manifest(man_path) if resume else {}
    if rows:
        check_cycles(out, int(rows[-1]["cycle"]), cfg.cycles)
    (out / "snapshots").mkdir(exist_ok=True)
    if cfg.write_cells:
        (out / "voronoi").mkdir(exist_ok=True)
    atomic_write_text(out / "scene.toml", toml)
    # the last complete cycle: its row is written after its snapshot
    while rows and not (out / "snapshots" / f"cycle_{int(rows[-1]['cycle']):03d}.npz").exists():
        rows.pop()
    timings = man.get("timings_s", {})
    wall_before = float(man.get("wall_s", 0.0)) if rows else 0.0
    cpu_before = float(man.get("cpu_s", 0.0)) if rows else 0.0
    t_start = _time.perf_counter()
    c_start = _time.process_time()
    total_steps = sum(int(float(r["steps"])) for r in rows)

    def manifest(done):
        write_json(man_path, {
            "kind": "freeze_thaw", "versions": versions(), "seed": scene.seed,
            "scene": str(scene_path), "scene_resolved": toml, "cycles_done": done,
            "cycles_planned": cfg.cycles, "steps": total_steps, "dt_s": scene.resolved_dt(),
            "wall_s": wall_before + _time.perf_counter() - t_start,
            # CPU seconds of this process (all its threads): the cost measure that a
            # busy machine does not inflate
            "cpu_s": cpu_before + _time.process_time() - c_start, "timings_s": timings,
            "threads": _threads(threads), "host": host(),
            "complete": done >= cfg.cycles, "heave_over_bound": len(over_bound(rows)),
            **settle_status(rows)})

    if not rows:
        t0 = _time.perf_counter()
        c0 = _time.process_time()
        if pile is not None:
            st = pile
            pile_steps = 0
            if cfg.pile_resettle:
                st, pile_steps = resettle_pile(st, scene, quiet=quiet, threads=threads)
        else:
            from ftlab.sim.pile import make_pile

            st = make_pile(scene, out_dir=out / "pile", resume=resume, quiet=quiet)
            pile_steps = int(st.step)
        t_pile = _time.perf_counter() - t0
        t1 = _time.perf_counter()
        row, cells = measure(st, scene, cfg)
        t_meas = _time.perf_counter() - t1
        row.update(cycle=0, steps=pile_steps, wall_s=t_pile + t_meas,
                   cpu_s=_time.process_time() - c0, t_measure_s=t_meas,
                   t_settle_s=t_pile)
        save_snapshot(out / "snapshots" / "cycle_000.npz", st, extra={"cycle": 0})
        if cfg.write_cells:
            _write_cells(out / "voronoi" / "cells_000.csv", cells)
        rows = [row]
        total_steps = pile_steps
        timings = {"pile": t_pile, "voids": 0.0, "freeze": 0.0, "thaw": 0.0, "settle": 0.0,
                   "measure": t_meas}
        _write_rows(csv_path, rows)
        manifest(0)
    done = int(rows[-1]["cycle"])
    bar = None
    if not quiet and done < cfg.cycles:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.cycles, initial=done, desc=f"freeze-thaw {scene.name}", unit="cycle",
                   file=sys.stderr)
    # cycles done before a resume count too (their rows say static = 0/1)
    all_static = all(str(r.get("static", "")) not in ("0", "False") for r in rows)
    warned = bool(over_bound(rows))  # a resumed run that warned before does not warn again
    try:
        for n in range(done + 1, cfg.cycles + 1):
            tc = _time.perf_counter()
            cc = _time.process_time()
            st, _ = load_snapshot(out / "snapshots" / f"cycle_{n - 1:03d}.npz")
            st2, info = run_cycle(st, scene, cfg, threads=threads)
            if info.get("frozen_state") is not None:
                save_snapshot(out / "snapshots" / f"frozen_{n:03d}.npz", info["frozen_state"],
                              extra={"cycle": n, "phase": "frozen"})
            info.pop("frozen_state", None)
            t1 = _time.perf_counter()
            row, cells = measure(st2, scene, cfg)
            info["t_measure_s"] = _time.perf_counter() - t1
            row.update(info)
            row["cycle"] = n
            row["wall_s"] = _time.perf_counter() - tc
            row["cpu_s"] = _time.process_time() - cc
            all_static &= bool(info["static"])
            save_snapshot(out / "snapshots" / f"cycle_{n:03d}.npz", st2, extra={"cycle": n})
            if cfg.write_cells:
                _write_cells(out / "voronoi" / f"cells_{n:03d}.csv", cells)
            rows.append(row)
            _write_rows(csv_path, rows)
            if not warned and over_bound([row]):
                warned = True  # once per run; manifest.json counts them all
                print(f"ftlab: warning: {scene.name}: cycle {n}: the pile top rose {row['rise_mm']:.3f} mm "
                      f"during the freeze, above the bound {row['rise_bound_mm']:.3f} mm that the pore "
                      f"water's expansion (water_expansion = {cfg.water_expansion:g}) allows: the ice "
                      "dilates the skeleton more than its own volume (manifest.json: heave_over_bound "
                      "counts the cycles; docs/freeze_thaw.md, 'Heave check')", file=sys.stderr)
            total_steps += info["steps"]
            for key in ("voids", "freeze", "thaw", "settle", "measure"):
                timings[key] = timings.get(key, 0.0) + info[f"t_{key}_s"]
            manifest(n)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"eta_bulk={row['eta_bulk']:.4f} rise={row['rise_mm']:.3f}mm "
                                    f"{row['wall_s']:.0f}s/cycle", refresh=True)
    finally:
        if bar is not None:
            bar.close()
    manifest(max(done, cfg.cycles))
    return 0 if all_static else 1


def over_bound(rows):
    """The cycles of ``rows`` (dicts, numbers or the strings of cycles.csv)
    whose freeze rose the pile top above its bound (`heave_bound`)."""
    out = []
    for r in rows:
        try:
            rise, bound = float(r.get("rise_mm", "")), float(r.get("rise_bound_mm", ""))
        except (TypeError, ValueError):
            continue  # cycle 0, or a row written before the bound was recorded
        if rise > bound:
            out.append(int(float(r["cycle"])))
    return out


def _same_but_cycles(text):
    import tomllib

    d = tomllib.loads(text)
    ft = d.get("freeze_thaw", {})
    ft.pop("cycles", None)
    defaults = FreezeThawConfig()
    for key in _NEW_KEYS:  # a run made before these keys existed ran with their defaults
        if key in ft and ft[key] == getattr(defaults, key):
            del ft[key]
    return d


def _threads(threads):
    import numba

    return int(threads or numba.get_num_threads())


def _write_cells(path, cells):
    atomic_write_text(path, cells.to_csv(index=False, float_format="%.10g"))
