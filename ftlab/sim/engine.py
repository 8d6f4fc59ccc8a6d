"""The DEM engine: validated parameters around the numba kernels.

`Engine(state, params)` advances a `State` in place with `run(nsteps)`.
Contact law, integrator and parallel scheme: see `ftlab.sim._kernels`; the
default force path (inner contact list, vectorised law): `ftlab.sim._contacts`.
"""
from __future__ import annotations

import contextlib
import math
import time as _time
from dataclasses import dataclass, replace

import numpy as np

from ftlab.errors import InputError, NumericalError
from ftlab.sim import _contacts as KC
from ftlab.sim import _kernels as K
from ftlab.sim.state import PARTICLE_FIELDS, State, spatial_order

MODELS = {"linear": 0, "hertz": 1}
PARALLEL_MIN_PER_THREAD = 400  # particles per thread below which fewer threads are used
CONTACT_LIST_MIN_TOUCHING = 0.4  # "auto": the contact list when this share of its entries touch
INNER_SKIN_DIV = 15.0  # default inner_skin = skin / this (0.01 d at the paper scenes' 0.15 d skin)


def zeta_from_restitution(e):
    """Damping ratio of the linear spring-dashpot that gives restitution e:
    e = exp(-pi zeta / sqrt(1 - zeta^2))  <=>  zeta = -ln e / sqrt(pi^2 + ln^2 e).
    e = 0 gives zeta = 1 (critical damping: the limit of the formula)."""
    e = np.asarray(e, np.float64)
    with np.errstate(divide="ignore"):
        le = np.log(np.clip(e, 1e-300, 1.0))
    z = -le / np.sqrt(np.pi**2 + le**2)
    return np.where(e <= 0.0, 1.0, z)


def restitution_from_zeta(zeta):
    """Inverse of `zeta_from_restitution` (zeta < 1)."""
    zeta = np.asarray(zeta, np.float64)
    return np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2))


def collision_time(kn, meff, e):
    """Duration of a linear spring-dashpot collision (s):
    t_c = pi / (omega0 sqrt(1 - zeta^2)), omega0 = sqrt(kn / m*).

    As e -> 0 the damping ratio zeta -> 1 and the damped half-period
    diverges, while the time scale that limits the integration stays
    pi/omega0; the factor 1/sqrt(1 - zeta^2) is therefore capped at 2
    (reached at e = 0.0066), so that t_c stays a usable time scale."""
    z = zeta_from_restitution(e)
    w0 = np.sqrt(kn / meff)
    return np.pi / (w0 * np.sqrt(np.maximum(1.0 - z**2, 0.25)))


def verlet_dt_limit(kn, meff, e):
    """Stability limit of velocity Verlet on a damped linear spring (s):
    dt < 2 (sqrt(1 + zeta^2) - zeta) / omega0 (zeta = 0: the undamped
    2/omega0; damping only lowers it)."""
    z = zeta_from_restitution(e)
    w0 = np.sqrt(kn / meff)
    return 2.0 * (np.sqrt(1.0 + z * z) - z) / w0


@dataclass(frozen=True)
class Container:
    """Where the particles live.

    ``kind="cylinder"``: a vertical tube of ``radius`` (m) about the z axis,
    a flat bottom at z = ``bottom`` (None: open) and an optional lid at
    z = ``lid``. ``kind="box"``: the box [0, size) with ``periodic`` axes;
    each non-periodic axis has flat walls at 0 and size (for z: ``bottom`` /
    ``lid`` replace them when given; None keeps the face).
    ``kind="none"``: no walls at all (free space).
    """

    kind: str = "cylinder"
    radius: float = 0.005
    bottom: float | None = 0.0
    lid: float | None = None
    size: tuple = (0.0, 0.0, 0.0)
    periodic: tuple = (False, False, False)

    def planes(self) -> np.ndarray:
        """(P, 4) inward unit normals and offsets: inside is n.x >= c."""
        pl = []
        if self.kind == "cylinder":
            if self.bottom is not None:
                pl.append((0, 0, 1, self.bottom))
            if self.lid is not None:
                pl.append((0, 0, -1, -self.lid))
        elif self.kind == "box":
            for c in range(3):
                if self.periodic[c]:
                    continue
                lo, hi = 0.0, float(self.size[c])
                if c == 2:
                    lo = self.bottom if self.bottom is not None else lo
                    hi = self.lid if self.lid is not None else hi
                n = [0.0, 0.0, 0.0]
                n[c] = 1.0
                pl.append((*n, lo))
                n = [0.0, 0.0, 0.0]
                n[c] = -1.0
                pl.append((*n, -hi))
        return np.array(pl, np.float64).reshape(-1, 4)

    @property
    def n_walls(self) -> int:
        """Wall history slots: planes, then the cylinder (always one slot)."""
        return len(self.planes()) + 1

    @property
    def cyl_r(self) -> float:
        return float(self.radius) if self.kind == "cylinder" else 0.0

    def box_array(self) -> np.ndarray:
        return np.asarray(self.size if self.kind == "box" else (0, 0, 0), np.float64)

    def periodic_array(self) -> np.ndarray:
        return np.asarray(self.periodic if self.kind == "box" else (0, 0, 0), np.int64)


def _table(x, K, name):
    a = np.asarray(x, np.float64)
    if a.ndim == 0:
        return np.full((K, K), float(a))
    if a.shape != (K, K):
        raise InputError(f"engine params: {name} has shape {a.shape}, expected ({K}, {K}) or a scalar")
    if not np.allclose(a, a.T):
        raise InputError(f"engine params: {name} must be symmetric (kind pair table)")
    return a.copy()


def _vec(x, K, name):
    a = np.asarray(x, np.float64)
    if a.ndim == 0:
        return np.full(K, float(a))
    if a.shape != (K,):
        raise InputError(f"engine params: {name} has shape {a.shape}, expected ({K},) or a scalar")
    return a.copy()


@dataclass(frozen=True)
class Params:
    """Engine parameters (SI). Pair tables are (K, K) over particle kinds,
    wall tables (K,) per kind; scalars are broadcast by `Params.make`.

    kn : normal stiffness, N/m (linear) or K_h = 4/3 E* in Pa (Hertz:
        F = K_h sqrt(R*) delta^1.5).
    restitution : normal restitution coefficient e in [0, 1]; the damping is
        c_n = 2 zeta sqrt(k_n m*) with zeta from e (exact for the linear law).
    kt_ratio : tangential / normal stiffness (2/7 in the LAMMPS scene).
    damping_t_ratio : tangential / normal damping coefficient (0.5 = LAMMPS's gamma_t = gamma_n/2).
    mu : sliding friction (0 turns off the tangential force and its history).
    mu_roll : rolling friction (constant-torque model, M = mu_r R* F_n).
    overlap_limit : allowed overlap as a fraction of the smaller diameter
        (inf: not checked); beyond it `run` raises NumericalError.
    wall_* : the same per kind, against walls (m* = m).
    gravity : (K, 3) m/s^2 per kind (voids may have their own, or none).
    collide : (K, K) bool, which kinds touch (None: all). Pairs of kinds that
        do not are left out of the neighbour list altogether (voids of one
        ice network are held by bonds, not contacts), and out of the
        time-step limit.
    drag : (N,) 1/s viscous drag per particle, F = -c m v, M = -c I w (None: off).
    bonds : (i, j, k, r0) harmonic springs F = -k (r - r0) between rows i, j
        (k in N/m, r0 in m); None: off.
    dt : time step (s). skin : Verlet skin (m).
    check_energy : raise when the mechanical energy grows without input
        (turn off while something injects energy, e.g. growing voids).
    check_every : steps between the stability checks (finite values, energy).
    """

    container: Container
    dt: float
    skin: float
    kn: np.ndarray
    restitution: np.ndarray
    kt_ratio: np.ndarray
    damping_t_ratio: np.ndarray
    mu: np.ndarray
    mu_roll: np.ndarray
    overlap_limit: np.ndarray
    wall_kn: np.ndarray
    wall_restitution: np.ndarray
    wall_kt_ratio: np.ndarray
    wall_damping_t_ratio: np.ndarray
    wall_mu: np.ndarray
    wall_mu_roll: np.ndarray
    wall_overlap_limit: np.ndarray
    gravity: np.ndarray
    model: str = "linear"
    collide: np.ndarray | None = None
    drag: np.ndarray | None = None
    bonds: tuple | None = None
    check_energy: bool = True
    check_every: int = 200
    energy_tol: float = 0.05

    @property
    def n_kinds(self) -> int:
        return self.kn.shape[0]

    @classmethod
    def make(cls, *, container: Container, dt: float, skin: float, n_kinds: int = 1,
             kn=5000.0, restitution=0.5, kt_ratio=2.0 / 7.0, damping_t_ratio=0.5, mu=0.5,
             mu_roll=0.0, overlap_limit=0.1, wall_kn=None, wall_restitution=None,
             wall_kt_ratio=None, wall_damping_t_ratio=None, wall_mu=None, wall_mu_roll=None,
             wall_overlap_limit=None, gravity=(0.0, 0.0, -9.81), model="linear", collide=None,
             drag=None, bonds=None, check_energy=True, check_every=200,
             energy_tol=0.05) -> "Params":
        """Build and validate parameters; scalars fill every kind pair; the
        wall values default to the kind's self-contact values (diagonal)."""
        Kk = int(n_kinds)
        if Kk < 1:
            raise InputError("engine params: n_kinds must be >= 1")
        t = {n: _table(v, Kk, n) for n, v in dict(
            kn=kn, restitution=restitution, kt_ratio=kt_ratio, damping_t_ratio=damping_t_ratio,
            mu=mu, mu_roll=mu_roll, overlap_limit=overlap_limit).items()}

        def wall(v, name):
            return _vec(np.diag(t[name]) if v is None else v, Kk, "wall_" + name)

        w = dict(wall_kn=wall(wall_kn, "kn"), wall_restitution=wall(wall_restitution, "restitution"),
                 wall_kt_ratio=wall(wall_kt_ratio, "kt_ratio"),
                 wall_damping_t_ratio=wall(wall_damping_t_ratio, "damping_t_ratio"),
                 wall_mu=wall(wall_mu, "mu"), wall_mu_roll=wall(wall_mu_roll, "mu_roll"),
                 wall_overlap_limit=wall(wall_overlap_limit, "overlap_limit"))
        g = np.asarray(gravity, np.float64)
        g = np.broadcast_to(g, (Kk, 3)).copy() if g.shape in ((3,), (1, 3), (Kk, 3)) else None
        if g is None:
            raise InputError(f"engine params: gravity must be (3,) or ({Kk}, 3)")
        p = cls(container=container, dt=float(dt), skin=float(skin), **t, **w, gravity=g,
                model=model, collide=None if collide is None else np.asarray(collide, bool),
                drag=None if drag is None else np.asarray(drag, np.float64),
                bonds=bonds, check_energy=bool(check_energy), check_every=int(check_every),
                energy_tol=float(energy_tol))
        p.validate()
        return p

    def with_(self, **kw) -> "Params":
        """A copy with some fields replaced (tables given as scalars are broadcast)."""
        Kk = self.n_kinds
        for name in ("kn", "restitution", "kt_ratio", "damping_t_ratio", "mu", "mu_roll",
                     "overlap_limit"):
            if name in kw:
                kw[name] = _table(kw[name], Kk, name)
            if "wall_" + name in kw:
                kw["wall_" + name] = _vec(kw["wall_" + name], Kk, "wall_" + name)
        if "gravity" in kw:
            kw["gravity"] = np.broadcast_to(np.asarray(kw["gravity"], np.float64), (Kk, 3)).copy()
        if kw.get("collide") is not None:
            kw["collide"] = np.asarray(kw["collide"], bool)
        p = replace(self, **kw)
        p.validate()
        return p

    def validate(self) -> None:
        if self.model not in MODELS:
            raise InputError(f"engine params: model {self.model!r}, expected one of {sorted(MODELS)}")
        for name in ("kn", "wall_kn"):
            if not (getattr(self, name) > 0).all():
                raise InputError(f"engine params: {name} must be > 0")
        for name in ("restitution", "wall_restitution"):
            a = getattr(self, name)
            if ((a < 0) | (a > 1)).any():
                raise InputError(f"engine params: {name} must be in [0, 1]")
        for name in ("kt_ratio", "damping_t_ratio", "mu", "mu_roll", "wall_kt_ratio",
                     "wall_damping_t_ratio", "wall_mu", "wall_mu_roll"):
            if (getattr(self, name) < 0).any():
                raise InputError(f"engine params: {name} must be >= 0")
        for name in ("overlap_limit", "wall_overlap_limit"):
            if (getattr(self, name) <= 0).any():
                raise InputError(f"engine params: {name} must be > 0 (inf: unchecked)")
        if self.collide is not None:
            c = np.asarray(self.collide)
            if c.shape != self.kn.shape or not (c == c.T).all():
                raise InputError(f"engine params: collide must be a symmetric {self.kn.shape} table "
                                 f"of booleans, got shape {c.shape}")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise InputError(f"engine params: dt = {self.dt}, expected a positive time step in s")
        if not self.skin > 0:
            raise InputError(f"engine params: skin = {self.skin}, expected > 0 (m)")
        c = self.container
        if c.kind not in ("cylinder", "box", "none"):
            raise InputError(f"container: kind {c.kind!r}, expected 'cylinder', 'box' or 'none'")
        if c.kind == "cylinder" and not c.radius > 0:
            raise InputError("container: cylinder radius must be > 0")
        if c.kind == "box" and not all(s > 0 for s in c.size):
            raise InputError("container: box size must be > 0 on every axis")

    def pair_table(self) -> np.ndarray:
        Kk = self.n_kinds
        t = np.zeros((Kk, Kk, K.NPTAB))
        t[..., K.P_KN] = self.kn
        t[..., K.P_ZETA] = zeta_from_restitution(self.restitution)
        t[..., K.P_KT] = self.kt_ratio
        t[..., K.P_GT] = self.damping_t_ratio
        t[..., K.P_MU] = self.mu
        t[..., K.P_MUR] = self.mu_roll
        t[..., K.P_OVINV] = 1.0 / self.overlap_limit
        return t

    def collide_mask(self) -> np.ndarray:
        """(K, K) int64: 1 where the two kinds touch."""
        if self.collide is None:
            return np.ones(self.kn.shape, np.int64)
        return np.asarray(self.collide, np.int64).copy()

    def wall_table(self) -> np.ndarray:
        t = np.zeros((self.n_kinds, K.NPTAB))
        t[:, K.P_KN] = self.wall_kn
        t[:, K.P_ZETA] = zeta_from_restitution(self.wall_restitution)
        t[:, K.P_KT] = self.wall_kt_ratio
        t[:, K.P_GT] = self.wall_damping_t_ratio
        t[:, K.P_MU] = self.wall_mu
        t[:, K.P_MUR] = self.wall_mu_roll
        t[:, K.P_OVINV] = 1.0 / self.wall_overlap_limit
        return t


def stable_dt(params: Params, state: State) -> tuple[float, float]:
    """(t_c, dt_max): the shortest collision time over the kind pairs,
    walls and bonds present (linear law; Hertz uses the stiffness at 1 %
    overlap; a bond of stiffness k counts as a contact of that stiffness
    without damping), and the largest time step ftlab accepts: t_c / 5,
    and at most half of velocity Verlet's stability limit of each pair
    (`verlet_dt_limit`, which binds for strongly damped contacts)."""
    if state.n == 0:
        return math.inf, math.inf
    kinds = np.unique(state.kind)
    tcs = []
    lims = []
    for a in kinds:
        ma = state.mass[state.kind == a].min()
        ra = state.radius[state.kind == a].min()
        for b in kinds:
            if params.collide is not None and not params.collide[a, b]:
                continue
            mb = state.mass[state.kind == b].min()
            rb = state.radius[state.kind == b].min()
            kn = params.kn[a, b]
            if params.model == "hertz":
                reff = ra * rb / (ra + rb)
                kn = 1.5 * kn * math.sqrt(reff * 0.02 * min(ra, rb))
            tcs.append(float(collision_time(kn, ma * mb / (ma + mb), params.restitution[a, b])))
            lims.append(float(verlet_dt_limit(kn, ma * mb / (ma + mb), params.restitution[a, b])))
        kw = params.wall_kn[a]
        if params.model == "hertz":
            kw = 1.5 * kw * math.sqrt(ra * 0.02 * ra)
        tcs.append(float(collision_time(kw, ma, params.wall_restitution[a])))
        lims.append(float(verlet_dt_limit(kw, ma, params.wall_restitution[a])))
    bonds = params.bonds
    if bonds is not None and len(bonds[0]) > 0:
        i = np.asarray(bonds[0], np.int64)
        j = np.asarray(bonds[1], np.int64)
        k = np.broadcast_to(np.asarray(bonds[2], np.float64), i.shape)
        if ((i >= 0) & (i < state.n) & (j >= 0) & (j < state.n)).all():
            meff = state.mass[i] * state.mass[j] / (state.mass[i] + state.mass[j])
            kmax = k / meff  # omega^2 per bond
            b = int(np.argmax(kmax))
            if kmax[b] > 0:
                tcs.append(float(collision_time(k[b], meff[b], 1.0)))
    tc = min(tcs)
    return tc, min(tc / 5.0, 0.5 * min(lims))


class Engine:
    """Advance a `State` under `Params`.

    ``Engine(state, params)`` keeps references to the state's arrays and
    updates them in place; `state` returns it with the contact histories
    exported. ``threads``: the number of parallel chunks (default: numba's
    thread count); the same state, params and ``threads`` give bit-identical
    results.
    """

    def __init__(self, state: State, params: Params, *, threads: int | None = None,
                 sort_every: int = 0, contact_list: bool | str = True,
                 inner_skin: float | None = None):
        """``sort_every`` > 0: at the start of the first `run` and every time
        the step count passes a multiple of it, `sort_spatially` puts the
        particles back in cell order (as LAMMPS sorts its atoms at the setup
        of a run and every 1000 steps): a pour scrambles the rows, and
        neighbours far apart in memory cost cache misses on one thread and
        cache-line traffic between threads. The rows of ``state`` are then
        permuted in place (ids, histories, bonds and drag travel along):
        leave it 0 when the caller keeps row indices.

        ``contact_list``: True (default) steps with the inner contact list
        of `ftlab.sim._contacts` (same physics, vectorised contact law;
        results agree with the neighbour-list pass of `ftlab.sim._kernels`,
        False, to round-off); "auto" picks one of the two before every
        stretch of ``check_every`` steps: the contact list when at least
        `CONTACT_LIST_MIN_TOUCHING` of its entries touch (a pile), the
        neighbour-list pass otherwise (a dilute gas), where each was
        measured faster (docs/performance.md). ``inner_skin`` (m, default
        skin / 15): the inner list's skin; it sets only the speed."""
        import numba

        if contact_list not in (True, False, "auto"):
            raise InputError(f"engine: contact_list = {contact_list!r}, expected True, False or 'auto'")
        self.contact_list = contact_list
        self._inner_skin_given = inner_skin
        if inner_skin is not None and not (inner_skin > 0 and inner_skin <= params.skin):
            raise InputError(f"engine: inner_skin = {inner_skin}, expected 0 < inner_skin <= skin "
                             f"({params.skin:g} m)")

        self.params = params
        self.sort_every = int(sort_every)
        self._sorted_once = False
        if self.sort_every < 0:
            raise InputError(f"engine: sort_every = {sort_every}, expected >= 0 (0 = never)")
        self._threads_given = threads
        self._threads = int(threads or numba.get_num_threads())
        self._load_state(state)
        self._set_params_arrays()
        self.stats = {"list_builds": 0, "steps": 0, "wall_s": 0.0}

    @classmethod
    def from_state(cls, state: State, params: Params, **kw) -> "Engine":
        """Same as the constructor (histories are taken from ``state.pair_ids``)."""
        return cls(state, params, **kw)

    # ------------------------------------------------------------------ setup
    def _load_state(self, s: State):
        n = s.n
        self._s = s
        p = self.params
        if (s.kind < 0).any() or (s.kind >= p.n_kinds).any():
            raise InputError(f"state: particle kinds must be in 0..{p.n_kinds - 1} (params has {p.n_kinds} kinds)")
        if n and not (s.radius > 0).all():
            raise InputError("state: every radius must be > 0")
        if n and not (s.mass > 0).all():
            raise InputError("state: every mass must be > 0")
        if not np.isfinite(s.pos).all():
            raise NumericalError("state: non-finite positions")
        W = p.container.n_walls
        if s.wall_hist.shape != (n, W, 3):
            wh = np.zeros((n, W, 3))
            if s.wall_hist.shape[0] == n and s.wall_hist.shape[1] <= W:
                wh[:, : s.wall_hist.shape[1]] = s.wall_hist
            s.wall_hist = wh
        # small systems run on one thread: a parallel region costs ~10 us per
        # step (much more on a busy machine), worth it only for larger N
        T = max(1, min(self._threads, n // PARALLEL_MIN_PER_THREAD)) if self._threads_given is None \
            else max(1, min(self._threads, max(1, n)))
        self._T = T
        self._fbuf = np.zeros((T, n, 3))
        self._tbuf = np.zeros((T, n, 3))
        # rows of the force buffers the last contact pass wrote, per thread
        self._rows = np.zeros((T, 2), np.int64)
        self._rows[:, 1] = n
        self._chunk_b = np.linspace(0, n, T + 1).round().astype(np.int64)
        self._chunk_a = self._chunk_b.copy()
        self._disp = np.zeros((n, 3))
        self._dmax = np.full(T, np.inf)  # forces a list build before the first force pass
        self._ovmax = np.zeros(T)
        self._energy = np.zeros(T)
        self._scal = np.zeros(1)
        self._counters = np.zeros(5, np.int64)
        self._disp_in = np.zeros((n, 3))
        self._dmax_in = np.zeros(T)
        self._cl = None          # inner contact-list arrays, allocated on first use
        self._M = 16
        self._nbr = np.zeros((n, self._M), np.int64)
        self._nn = np.zeros(n, np.int64)
        self._shear = np.zeros((n, self._M, 3))
        self._inv_mass = 1.0 / s.mass
        self._inv_inertia = 1.0 / s.inertia
        self._hist_pending = True
        self._radius_at_build = s.radius.copy()
        self._forces_ok = bool(s.forces_valid)
        self._E_prev = None

    def _set_params_arrays(self):
        p = self.params
        s = self._s
        n = s.n
        self._ptab = p.pair_table()
        self._cmask = p.collide_mask()
        self._wtab = p.wall_table()
        self._model = MODELS[p.model]
        self._use_t = bool((p.mu > 0).any() or (p.wall_mu > 0).any())
        self._use_r = bool((p.mu_roll > 0).any() or (p.wall_mu_roll > 0).any())
        self._planes = p.container.planes()
        self._cyl_r = p.container.cyl_r
        self._box = p.container.box_array()
        self._per = p.container.periodic_array()
        if p.container.kind == "box":
            cut = 2 * (2 * (s.radius.max() if n else 0) + p.skin)
            for c in range(3):
                if self._per[c] and self._box[c] < cut:
                    raise InputError(f"container: periodic box side {self._box[c]:.4g} m is shorter than "
                                     f"2 x (2 r_max + skin) = {cut:.4g} m")
        if p.drag is not None:
            d = np.asarray(p.drag, np.float64)
            if d.shape != (n,):
                raise InputError(f"engine params: drag has shape {d.shape}, expected ({n},)")
            self._drag = np.array(d, np.float64)  # writable copy: one compiled signature
            self._use_drag = bool((d != 0).any())
        else:
            self._drag = np.zeros(1)
            self._use_drag = False
        self._set_bonds(p.bonds)
        self._check_dt()
        self._g_ref = float(np.abs(p.gravity).max()) if p.gravity.size else 0.0

    def _check_dt(self) -> None:
        p, s = self.params, self._s
        tc, dtmax = stable_dt(p, s)
        self.t_collision = tc
        if p.dt > dtmax:
            raise NumericalError(
                f"time.dt = {p.dt:.4g} s is above the stability limit {dtmax:.4g} s "
                f"(collision time t_c = {tc:.4g} s of the stiffest contact, walls and links "
                f"included); safe value: time.dt = {tc / 50:.4g} s (t_c/50)")

    def _set_bonds(self, bonds):
        n = self._s.n
        if bonds is None or len(bonds[0]) == 0:
            self._bij = np.zeros((0, 2), np.int64)
            self._bk = np.zeros(0)
            self._br0 = np.zeros(0)
        else:
            i, j, k, r0 = bonds
            ij = np.column_stack([np.asarray(i, np.int64), np.asarray(j, np.int64)])
            if ((ij < 0) | (ij >= n)).any() or (ij[:, 0] == ij[:, 1]).any():
                raise InputError(f"bonds: indices must be distinct rows in 0..{n - 1}")
            self._bij = np.ascontiguousarray(ij)
            # writable copies (a read-only array would be a second compiled signature)
            self._bk = np.array(np.broadcast_to(np.asarray(k, np.float64), (len(ij),)))
            self._br0 = np.array(np.broadcast_to(np.asarray(r0, np.float64), (len(ij),)))
        B = len(self._bk)
        self._bchunk = np.linspace(0, B, self._T + 1).round().astype(np.int64)
        self._forces_ok = False

    def set_params(self, params: Params) -> None:
        """Replace the parameters (tables, gravity, drag, bonds...) between runs;
        contact histories are kept."""
        self.params = params
        self._set_params_arrays()
        self._forces_ok = False

    def set_bonds(self, i, j, k, r0) -> None:
        """Set the harmonic bonds (rows i, j; k N/m; r0 m); empty arrays remove them."""
        self.params = replace(self.params, bonds=(i, j, k, r0))
        self._set_bonds(self.params.bonds)
        self._check_dt()

    @property
    def bonds_r0(self) -> np.ndarray:
        """Rest lengths of the bonds (m): may be modified in place between runs."""
        self._forces_ok = False
        return self._br0

    def set_radii(self, new_radii, *, mass=None, inertia=None) -> None:
        """Change particle radii (m) between runs (and optionally masses /
        inertias). The neighbour list stays valid: it is rebuilt when twice
        the largest displacement plus twice the largest radius growth since
        the last build exceeds the skin."""
        s = self._s
        r = np.asarray(new_radii, np.float64)
        if r.shape != (s.n,) or not (r > 0).all() or not np.isfinite(r).all():
            raise InputError(f"set_radii: expected ({s.n},) positive radii")
        growth = float(np.max(r - self._radius_at_build, initial=0.0))
        s.radius[:] = r
        self._scal[0] = max(self._scal[0], growth)
        if mass is not None:
            s.mass[:] = mass
            self._inv_mass[:] = 1.0 / s.mass
        if inertia is not None:
            s.inertia[:] = inertia
            self._inv_inertia[:] = 1.0 / s.inertia
        if self._scal[0] * 2 > self.params.skin:
            self._dmax[:] = np.inf
        self._forces_ok = False

    def sort_spatially(self) -> bool:
        """Permute the particles into cell order (z, then y, then x; cells
        of 2 r_max + skin), in place: the rows of the State this engine
        advances are reordered, ids, contact and wall histories, bonds and
        per-particle drag travel with them, and the forces stay valid (no
        recomputation: the run continues as if unsorted, up to round-off in
        the summation order). Returns False if the order was already right."""
        s = self._s
        n = s.n
        if n < 2:
            return False
        order = spatial_order(s.pos, 2.0 * float(s.radius.max()) + self.params.skin)
        if (order == np.arange(n)).all():
            return False
        if not self._hist_pending:
            self._export_history()
        for name in PARTICLE_FIELDS:
            a = getattr(s, name)
            a[...] = a[order]
        inv = np.empty(n, np.int64)
        inv[order] = np.arange(n)
        p = self.params
        kw = {}
        if p.drag is not None:
            kw["drag"] = np.asarray(p.drag)[order]
        if p.bonds is not None and len(p.bonds[0]):
            i, j, k, _ = p.bonds
            kw["bonds"] = (inv[np.asarray(i, np.int64)], inv[np.asarray(j, np.int64)], k,
                           self._br0.copy())
        if kw:
            self.params = replace(p, **kw)
        forces_ok = self._forces_ok
        keep = (self._energy.copy(), self._ovmax.copy(), self._E_prev,
                getattr(self, "_scale_prev", None), getattr(self, "_grow_count", 0))
        s.forces_valid = False
        self._load_state(s)
        self._set_params_arrays()
        # the energy check carries on across the permutation
        self._energy[:], self._ovmax[:] = keep[0], keep[1]
        self._E_prev, self._scale_prev, self._grow_count = keep[2], keep[3], keep[4]
        if forces_ok:
            # the permuted force/torque arrays are still the current forces:
            # only the list and the histories in it are rebuilt
            self._rebuild_now()
            self._import_history()
            self._forces_ok = True
        return True

    def restart(self) -> None:
        """Derive everything again from the state alone, as a new Engine on
        `state` would: the neighbour and contact lists (their contact
        histories are exported to the state first), the sort of the first
        run and the energy check's memory are dropped; ``stats`` are kept.

        Why: a run's arithmetic depends on such derived state (when the list
        was last built, the order of its entries), which a checkpoint file
        does not hold. A run that restarts right after each checkpoint and a
        run killed and resumed from that checkpoint then take the same steps
        bit for bit."""
        st, stats = self.state, self.stats
        self.__init__(st, self.params, threads=self._threads_given, sort_every=self.sort_every,
                      contact_list=self.contact_list, inner_skin=self._inner_skin_given)
        self.stats = stats

    # ------------------------------------------------------------ histories
    def _rebuild_now(self):
        while True:
            with self._threads_set():
                need = self._rebuild_kernel()
            if need <= self._M:
                break
            self._grow(need)
        self._dmax[:] = 0.0
        self.stats["list_builds"] += 1

    def _rebuild_kernel(self):
        s = self._s
        return K.rebuild(s.pos, s.radius, s.kind, self._cmask, self.params.skin, self._per, self._box, self._nbr,
                         self._nn, self._shear, self._use_t, self._chunk_a, self._chunk_b,
                         self._disp, self._scal, self._radius_at_build)

    def _grow(self, need):
        M = int(need * 1.25) + 4
        n = self._s.n
        nbr = np.zeros((n, M), np.int64)
        nbr[:, : self._M] = self._nbr
        sh = np.zeros((n, M, 3))
        sh[:, : self._M] = self._shear
        self._nbr, self._shear, self._M = nbr, sh, M

    def _import_history(self):
        s = self._s
        if len(s.pair_ids) and self._use_t:
            row = {int(v): k for k, v in enumerate(s.id)}
            a = np.array([row.get(int(x), -1) for x in s.pair_ids[:, 0]], np.int64)
            b = np.array([row.get(int(x), -1) for x in s.pair_ids[:, 1]], np.int64)
            ok = (a >= 0) & (b >= 0)
            a, b, sh = a[ok], b[ok], s.pair_shear[ok].copy()
            swap = a > b
            a[swap], b[swap] = b[swap], a[swap].copy()
            sh[swap] *= -1.0  # history stored as seen from the lower row
            K.fill_history(self._nbr, self._nn, self._shear, a, b, sh)
        self._hist_pending = False

    def _export_history(self):
        s = self._s
        if not self._use_t or s.n == 0:
            s.pair_ids = np.zeros((0, 2), np.int64)
            s.pair_shear = np.zeros((0, 3))
            return
        M = self._M
        cols = np.arange(M)[None, :] < self._nn[:, None]
        nz = cols & (np.abs(self._shear).sum(axis=2) > 0)
        i, k = np.nonzero(nz)
        j = self._nbr[i, k]
        s.pair_ids = np.column_stack([s.id[i], s.id[j]])
        s.pair_shear = self._shear[i, k].copy()

    @property
    def state(self) -> State:
        """The state (same arrays as the engine advances), histories exported."""
        if not self._hist_pending:
            self._export_history()
        self._s.forces_valid = self._forces_ok
        return self._s

    # ----------------------------------------------------------------- run
    def _setup_forces(self):
        s = self._s
        if self._hist_pending or not np.isfinite(self._dmax).all() or \
                2 * math.sqrt(self._dmax.max()) + 2 * self._scal[0] > self.params.skin:
            self._rebuild_now()
        if self._hist_pending:
            self._import_history()
        self._fbuf[:] = 0
        self._tbuf[:] = 0
        self._pair_pass(update=False, energy=True)
        with self._threads_set():
            K.reduce_kick(False, self.params.dt, s.vel, s.omega, s.force, s.torque, self._fbuf,
                          self._tbuf, self._inv_mass, self._inv_inertia, self._chunk_b)
        self._forces_ok = True

    def _pair_pass(self, update, energy):
        with self._threads_set():
            self._pair_pass_inner(update, energy)

    def _pair_pass_inner(self, update, energy):
        s, p = self._s, self.params
        self._ovmax[:] = 0
        K.pair_and_body_forces(s.pos, s.vel, s.omega, s.radius, s.mass, s.inertia, s.kind, self._nbr, self._nn,
                               self._shear, self._chunk_a, self._ptab, self._wtab, self._model,
                               self._use_t, self._use_r, update, p.dt, self._box, self._per,
                               self._planes, self._cyl_r, s.wall_hist, p.gravity, self._drag,
                               self._use_drag, self._bij, self._bk, self._br0, self._bchunk,
                               self._fbuf, self._tbuf, self._ovmax, self._energy, energy)

    def _advance(self, nsteps):
        with self._threads_set():
            return self._advance_inner(nsteps)

    @contextlib.contextmanager
    def _threads_set(self):
        """Run numba's parallel regions on this engine's T threads."""
        import numba

        prev = numba.get_num_threads()
        numba.set_num_threads(min(self._T, numba.config.NUMBA_NUM_THREADS))
        try:
            yield
        finally:
            numba.set_num_threads(prev)

    @property
    def inner_skin(self) -> float:
        """The inner contact list's skin (m)."""
        g = self._inner_skin_given
        return float(g) if g is not None else self.params.skin / INNER_SKIN_DIV

    def _cl_arrays(self, npair, nwall):
        """(Re)allocate the inner contact-list blocks for at least npair pair
        and nwall wall slots."""
        B = KC.BLK
        cl = self._cl
        nbp = max(1, -(-int(npair) // B))
        nbw = max(1, -(-int(nwall) // B))
        if cl is None or cl["pw"].shape[0] < nbp or cl["ww"].shape[0] < nbw:
            cl = {"pw": np.zeros((nbp, KC.NPF * B)), "pi": np.zeros((nbp, KC.NI * B), np.int64),
                  "ww": np.zeros((nbw, KC.NPF * B)), "wi": np.zeros((nbw, KC.NI * B), np.int64)}
            self._cl = cl
        return cl

    def _use_contact_list(self) -> bool:
        if self.contact_list != "auto":
            return bool(self.contact_list)
        s = self._s
        if self._hist_pending or not np.isfinite(self._dmax).all():
            return False
        touch, inner = KC.touching_share(s.pos, s.radius, self._nbr, self._nn, self.inner_skin,
                                         self._box, self._per)
        return inner > 0 and touch >= CONTACT_LIST_MIN_TOUCHING * inner

    def _advance_inner(self, nsteps):
        use = self._use_contact_list()
        key = "contact_list_steps" if use else "neighbour_pass_steps"
        self.stats[key] = self.stats.get(key, 0) + int(nsteps)
        if use:
            return self._advance_contacts(nsteps)
        s, p = self._s, self.params
        done = 0
        pending = False
        while done < nsteps:
            self._ovmax[:] = 0
            k, code = K.advance(nsteps - done, True, pending, p.dt, p.skin, s.pos, s.vel, s.omega,
                                s.radius, s.mass, s.inertia, self._inv_mass, self._inv_inertia, s.kind,
                                self._cmask, self._nbr, self._nn, self._shear, self._chunk_a, self._chunk_b,
                                self._ptab, self._wtab, self._model, self._use_t, self._use_r,
                                self._box, self._per, self._planes, self._cyl_r, s.wall_hist,
                                p.gravity, self._drag, self._use_drag, self._bij, self._bk,
                                self._br0, self._bchunk, s.force, s.torque, self._fbuf,
                                self._tbuf, self._disp, self._dmax, self._ovmax, self._energy,
                                self._scal, self._radius_at_build, self._counters)
            done += k
            if code == 1:
                self._grow(int(self._counters[2]))
                self._rebuild_now()
                pending = True
                continue
            pending = False
            if code == 2:
                return done, 2
        self.stats["list_builds"] += int(self._counters[0])
        self._counters[0] = 0
        return done, 0

    def _advance_contacts(self, nsteps):
        s, p = self._s, self.params
        if self._cl is None:
            # room for every list entry and one wall slot per particle and wall:
            # grown on demand (code 3)
            self._cl_arrays(int(self._nn.sum()) + 64, s.n * max(1, p.container.n_walls) // 4 + 64)
        done = 0
        pending = False
        while done < nsteps:
            self._ovmax[:] = 0
            cl = self._cl_arrays(0, 0)
            k, code = KC.advance_c(
                nsteps - done, True, pending, p.dt, p.skin, self.inner_skin, s.pos, s.vel, s.omega,
                s.radius, s.mass, s.inertia, self._inv_mass, self._inv_inertia, s.kind,
                self._cmask, self._nbr, self._nn, self._shear, self._chunk_a, self._chunk_b,
                self._ptab, self._wtab, self._model, self._use_t, self._use_r, self._box,
                self._per, self._planes, self._cyl_r, s.wall_hist, p.gravity, self._drag,
                self._use_drag, self._bij, self._bk, self._br0, s.force, s.torque, self._disp,
                self._disp_in, self._dmax, self._dmax_in, self._ovmax, self._energy, self._scal,
                self._radius_at_build, self._counters, cl["pw"], cl["pi"], cl["ww"], cl["wi"],
                self._fbuf, self._tbuf, self._rows, self._bchunk)
            done += k
            if code == 1:
                self._grow(int(self._counters[2]))
                self._rebuild_now()
                pending = True
                continue
            if code == 3:
                self._cl_arrays(int(self._counters[3] * 1.25) + 64, int(self._counters[4] * 1.25) + 64)
                pending = True
                continue
            pending = False
            if code == 2:
                return done, 2
        self.stats["list_builds"] += int(self._counters[0])
        self.stats["inner_builds"] = self.stats.get("inner_builds", 0) + int(self._counters[1])
        self._counters[0] = 0
        self._counters[1] = 0
        return done, 0

    def run(self, nsteps: int, *, callback=None, every: int | None = None,
            progress: bool = False, desc: str = "dem") -> None:
        """Advance ``nsteps`` time steps.

        ``callback(engine)`` is called every ``every`` steps (and after the
        last); if it returns True the run stops early. The stability checks
        (finite values, overlap limit each step, energy growth) run every
        ``params.check_every`` steps and raise NumericalError naming the
        setting to change.
        """
        nsteps = int(nsteps)
        if nsteps < 0:
            raise InputError("run: nsteps must be >= 0")
        s, p = self._s, self.params
        if s.n == 0:
            s.step += nsteps
            s.time += nsteps * p.dt
            return
        t0 = _time.perf_counter()
        if self.sort_every and not self._sorted_once:
            # as LAMMPS sorts its atoms in the setup of every run: a state
            # read from a file (a dump in id order, a pour) is rarely in
            # cell order, and the first sort_every steps would run unsorted
            self._sorted_once = True
            self.sort_spatially()
        if not self._forces_ok or self._hist_pending:
            self._setup_forces()
            self._check(0, initial=True)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=nsteps, desc=desc, unit="step", unit_scale=True, leave=False,
                       mininterval=1.0)
        every = int(every) if every else nsteps
        done = 0
        try:
            while done < nsteps:
                chunk = min(nsteps - done, p.check_every, every - (done % every))
                k, code = self._advance(chunk)
                done += k
                s.step += k
                s.time += k * p.dt
                self.stats["steps"] += k
                if self.sort_every and code == 0 and \
                        s.step // self.sort_every > (s.step - k) // self.sort_every:
                    self.sort_spatially()
                if bar is not None:
                    bar.update(k)
                    bar.set_postfix_str(f"t={s.time:.4g}s KE/grain={self.kinetic_energy() / s.n:.3g}J",
                                        refresh=False)
                if code == 2:
                    self._raise_overlap()
                self._check(k)
                if callback is not None and (done % every == 0 or done == nsteps):
                    if callback(self):
                        break
        finally:
            if bar is not None:
                bar.close()
            self.stats["wall_s"] += _time.perf_counter() - t0

    # ------------------------------------------------------------- checks
    def _raise_overlap(self):
        ov, what = self._overlap_detail()
        raise NumericalError(
            f"overlap {ov:.3g} of the smaller diameter ({what}) exceeds the allowed "
            f"stability.max_overlap at step {self._s.step}: the contact is too soft for the "
            f"impact speeds or time.dt = {self.params.dt:.4g} s is too large; raise contact.kn, "
            f"or use time.dt <= {self.t_collision / 50:.4g} s (t_c/50)")

    def _check(self, k, initial=False):
        s, p = self._s, self.params
        if not (np.isfinite(s.pos).all() and np.isfinite(s.vel).all() and np.isfinite(s.omega).all()):
            raise NumericalError(
                f"non-finite positions or velocities at step {s.step}: the run went unstable; "
                f"use time.dt <= {self.t_collision / 50:.4g} s (t_c/50)")
        if initial:
            if self._ovmax.max() > 1.0:
                ov, what = self._overlap_detail()
                raise NumericalError(
                    f"particles created overlapping by {ov:.3g} of the smaller diameter ({what}), "
                    "beyond stability.max_overlap: space them further apart")
        if not p.check_energy:
            self._E_prev = None
            return
        E = self.mechanical_energy(elastic=float(self._energy.sum()))
        scale = self.kinetic_energy() + float(self._energy.sum()) + \
            1e-3 * s.n * float(s.mass.mean()) * max(self._g_ref, 1e-3) * 2 * float(s.radius.mean())
        if self._E_prev is not None and k > 0:
            grow = E - self._E_prev
            if grow > p.energy_tol * max(self._scale_prev, scale):
                self._grow_count += 1
            else:
                self._grow_count = 0
            if self._grow_count >= 2:
                raise NumericalError(
                    f"mechanical energy grew by {grow:.3g} J over {k} steps without input "
                    f"(step {s.step}): time.dt = {p.dt:.4g} s is unstable for these contacts; "
                    f"safe value time.dt = {self.t_collision / 50:.4g} s (t_c/50)")
        else:
            self._grow_count = 0
        self._E_prev = E
        self._scale_prev = scale

    def _overlap_detail(self):
        ratio = float(self._ovmax.max())
        lim = float(np.min(np.r_[self.params.overlap_limit.ravel(), self.params.wall_overlap_limit]))
        return ratio * lim, f"{ratio:.3g} x the allowed fraction {lim:.3g}"

    # --------------------------------------------------------- observables
    @property
    def forces(self) -> np.ndarray:
        """(N, 3) total force on each particle (N) at the current positions."""
        if not self._forces_ok:
            self._setup_forces()
        return self._s.force

    @property
    def torques(self) -> np.ndarray:
        if not self._forces_ok:
            self._setup_forces()
        return self._s.torque

    def kinetic_energy(self, kind: int | None = None) -> float:
        """Translational + rotational kinetic energy (J), of all particles or
        of those of one ``kind``."""
        s = self._s
        sel = slice(None) if kind is None else (s.kind == kind)
        # a grain at rest for long decays to ~1e-160 m/s: its square underflows
        # to 0, which is harmless (and must not raise under np.seterr(all="raise"))
        with np.errstate(under="ignore"):
            return 0.5 * float((s.mass[sel] * (s.vel[sel] ** 2).sum(1)).sum()
                               + (s.inertia[sel] * (s.omega[sel] ** 2).sum(1)).sum())

    def elastic_energy(self) -> float:
        """Energy stored in normal springs (pairs, walls) and bonds (J), at the current positions."""
        if not self._forces_ok or self._hist_pending:
            self._setup_forces()
        self._fbuf[:] = 0
        self._tbuf[:] = 0
        self._pair_pass(update=False, energy=True)
        self._fbuf[:] = 0
        self._tbuf[:] = 0
        return float(self._energy.sum())

    def mechanical_energy(self, elastic: float | None = None) -> float:
        """Kinetic + gravitational (along non-periodic axes) + elastic energy (J)."""
        s, p = self._s, self.params
        g = p.gravity[s.kind] * (1 - self._per)[None, :]
        pe = -float((s.mass[:, None] * g * s.pos).sum())
        el = self.elastic_energy() if elastic is None else elastic
        return self.kinetic_energy() + pe + el

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Touching pairs now: rows (i, j) with i < j and their overlaps (m)."""
        s = self._s
        if self._hist_pending or not self._forces_ok:
            self._setup_forces()
        M = self._M
        cols = np.arange(M)[None, :] < self._nn[:, None]
        i, k = np.nonzero(cols)
        j = self._nbr[i, k]
        d = s.pos[i] - s.pos[j]
        if self._per.any():
            d -= self._box * np.rint(d / np.where(self._box > 0, self._box, 1)) * self._per
        ov = s.radius[i] + s.radius[j] - np.sqrt((d**2).sum(1))
        m = ov > 0
        return i[m], j[m], ov[m]

    def max_overlap(self, kind: int | None = None) -> float:
        """Largest overlap over touching pairs and walls now, as a fraction of
        the smaller diameter of the pair (for a wall: the particle's).
        ``kind``: only pairs of two particles of that kind, and their walls."""
        s = self._s
        i, j, ov = self.contacts()
        if kind is not None:
            both = (s.kind[i] == kind) & (s.kind[j] == kind)
            i, j, ov = i[both], j[both], ov[both]
        best = float((ov / (2 * np.minimum(s.radius[i], s.radius[j]))).max(initial=0.0))
        sel = slice(None) if kind is None else (s.kind == kind)
        pos, r = s.pos[sel], s.radius[sel]
        for pl in self._planes:
            h = pos @ pl[:3] - pl[3]
            best = max(best, float(((r - h) / (2 * r)).max(initial=0.0)))
        if self._cyl_r > 0:
            h = self._cyl_r - np.hypot(pos[:, 0], pos[:, 1])
            best = max(best, float(((r - h) / (2 * r)).max(initial=0.0)))
        return best
