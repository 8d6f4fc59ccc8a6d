"""Engine parameters: the container, the contact tables, the time step.

Frozen dataclasses the engine validates once (`Params.make`) and turns into
the plain tables the kernels read (`Params.pair_table`, `Params.wall_table`);
`stable_dt` gives the time step the contacts allow. SI units throughout.
``Container`` is `ftlab.containers.Container` (the scene's and the
structure's type too), re-exported here and from `ftlab.sim.engine`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ftlab.containers import Container
from ftlab.errors import InputError
from ftlab.sim.state import State

MODELS = {"linear": 0, "hertz": 1}

# indices into the per-kind-pair table ``ptab[ki, kj, :]`` (the wall table
# ``wtab[kind, :]`` uses the same slots)
P_KN = 0        # normal stiffness: N/m (linear) or K_h = 4/3 E* in Pa (Hertz)
P_ZETA = 1      # damping ratio from restitution
P_KT = 2        # kt/kn
P_GT = 3        # c_t / c_n
P_MU = 4        # sliding friction
P_MUR = 5       # rolling friction
P_OVINV = 6     # 1 / (allowed overlap as a fraction of the smaller diameter); 0 = unchecked
NPTAB = 7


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
    drag : (N,) 1/s viscous drag per particle, F = -c m v, M = -c I w (None: off);
        or (N, 2): column 0 the translational rate c (F = -c m v), column 1
        the rotational one c_r (M = -c_r I w).
    gravity_scale : (N,) per-particle factor on its kind's gravity: the weight
        of particle i is s_i m_i g_kind (None: 1 for every particle).
    fluid : (K, 3) per-kind water drag (`ftlab.sim.water`: columns F_LIN =
        3 pi mu f_h, F_RE = rho_w / mu, F_ROT = 8 pi mu), F = -F_LIN d v (1 +
        0.15 Re^0.687) (Schiller–Naumann; Newton's C_d = 0.44 beyond Re =
        1000), Re = F_RE d |v|, M = -F_ROT r^3 w; a kind's zero row: no drag
        (None: off).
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
    gravity_scale: np.ndarray | None = None
    fluid: np.ndarray | None = None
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
             drag=None, fluid=None, bonds=None, check_energy=True, check_every=200,
             energy_tol=0.05, gravity_scale=None) -> "Params":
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
                gravity_scale=None if gravity_scale is None else np.asarray(gravity_scale, np.float64),
                fluid=None if fluid is None else np.asarray(fluid, np.float64),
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
        if kw.get("fluid") is not None:
            kw["fluid"] = np.asarray(kw["fluid"], np.float64)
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
        if self.fluid is not None:
            f = self.fluid
            if f.shape != (self.n_kinds, 3):
                raise InputError(f"engine params: fluid has shape {f.shape}, expected "
                                 f"({self.n_kinds}, 3) (per kind: 3 pi mu f_h, rho_w / mu, 8 pi mu)")
            if not (np.isfinite(f).all() and (f >= 0).all()):
                raise InputError("engine params: fluid must be finite and >= 0")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise InputError(f"engine params: dt = {self.dt}, expected a positive time step in s")
        if not self.skin > 0:
            raise InputError(f"engine params: skin = {self.skin}, expected > 0 (m)")
        c = self.container
        if not isinstance(c, Container):
            raise InputError(f"engine params: container must be a ftlab.containers.Container, got {type(c).__name__}")
        # the kernels take the tube's axis as the z axis and the box from the origin
        if c.kind == "cylinder" and c.center != (0.0, 0.0):
            raise InputError(f"container: center = {c.center}: the engine's tube axis is the z axis; "
                             "give center=(0, 0) and shift the positions")
        if c.kind == "box" and c.lo != (0.0, 0.0, 0.0):
            raise InputError(f"container: lo = {c.lo}: the engine's box starts at the origin; "
                             "give lo=(0, 0, 0) and shift the positions")

    def pair_table(self) -> np.ndarray:
        Kk = self.n_kinds
        t = np.zeros((Kk, Kk, NPTAB))
        t[..., P_KN] = self.kn
        t[..., P_ZETA] = zeta_from_restitution(self.restitution)
        t[..., P_KT] = self.kt_ratio
        t[..., P_GT] = self.damping_t_ratio
        t[..., P_MU] = self.mu
        t[..., P_MUR] = self.mu_roll
        t[..., P_OVINV] = 1.0 / self.overlap_limit
        return t

    def collide_mask(self) -> np.ndarray:
        """(K, K) int64: 1 where the two kinds touch."""
        if self.collide is None:
            return np.ones(self.kn.shape, np.int64)
        return np.asarray(self.collide, np.int64).copy()

    def wall_table(self) -> np.ndarray:
        t = np.zeros((self.n_kinds, NPTAB))
        t[:, P_KN] = self.wall_kn
        t[:, P_ZETA] = zeta_from_restitution(self.wall_restitution)
        t[:, P_KT] = self.wall_kt_ratio
        t[:, P_GT] = self.wall_damping_t_ratio
        t[:, P_MU] = self.wall_mu
        t[:, P_MUR] = self.wall_mu_roll
        t[:, P_OVINV] = 1.0 / self.wall_overlap_limit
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
