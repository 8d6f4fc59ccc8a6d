"""The state of a DEM system: plain arrays in one dataclass."""
from __future__ import annotations

import json
from dataclasses import dataclass, fields

import numpy as np

from ftlab.sim._libm import cube

GRAIN = 0
VOID = 1


@dataclass
class State:
    """Everything needed to continue a simulation exactly.

    SI units. N particles, W wall slots (planes, then the cylinder).

    Attributes
    ----------
    pos, vel, omega : (N, 3) float64
        Centre positions (m), velocities (m/s), angular velocities (rad/s),
        all at the same (full) time step.
    radius, mass, inertia : (N,) float64
        Radius (m), mass (kg), moment of inertia (kg m^2; 2/5 m r^2 for spheres).
    kind : (N,) int64
        Particle kind, indexing the engine's contact tables (0 = grain, 1 = void).
    id : (N,) int64
        Persistent particle ids; contact histories refer to them, so they
        survive reordering, removal and addition of particles.
    force, torque : (N, 3) float64
        Total force (N) and torque (N m) at ``pos`` (valid if ``forces_valid``).
    pair_ids : (M, 2) int64, pair_shear : (M, 3) float64
        Tangential spring (shear) displacement of each touching pair (m),
        as seen from ``pair_ids[:, 0]`` (vector x_a - x_b convention).
    wall_hist : (N, W, 3) float64
        Shear displacement of each particle against each wall.
    step, time : int, float
        Time steps taken, simulated time (s).
    rng_state : str
        JSON of ``numpy.random.Generator.bit_generator.state``.
    """

    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    kind: np.ndarray
    id: np.ndarray
    force: np.ndarray = None
    torque: np.ndarray = None
    forces_valid: bool = False
    pair_ids: np.ndarray = None
    pair_shear: np.ndarray = None
    wall_hist: np.ndarray = None
    step: int = 0
    time: float = 0.0
    rng_state: str = ""

    def __post_init__(self):
        n = len(self.radius)
        f64 = lambda a, shape: np.ascontiguousarray(np.broadcast_to(np.asarray(a, np.float64), shape)).copy()  # noqa: E731
        self.pos = f64(self.pos, (n, 3))
        self.vel = f64(self.vel, (n, 3))
        self.omega = f64(self.omega, (n, 3))
        self.radius = f64(self.radius, (n,))
        self.mass = f64(self.mass, (n,))
        self.inertia = f64(self.inertia, (n,))
        self.kind = np.ascontiguousarray(np.broadcast_to(np.asarray(self.kind, np.int64), (n,))).copy()
        self.id = np.ascontiguousarray(np.asarray(self.id, np.int64)).copy()
        if self.id.shape != (n,):
            raise ValueError(f"State: id has shape {self.id.shape}, expected ({n},)")
        self.force = np.zeros((n, 3)) if self.force is None else f64(self.force, (n, 3))
        self.torque = np.zeros((n, 3)) if self.torque is None else f64(self.torque, (n, 3))
        if self.pair_ids is None:
            self.pair_ids = np.zeros((0, 2), np.int64)
            self.pair_shear = np.zeros((0, 3))
        self.pair_ids = np.ascontiguousarray(self.pair_ids, np.int64).reshape(-1, 2)
        self.pair_shear = np.ascontiguousarray(self.pair_shear, np.float64).reshape(-1, 3)
        if self.wall_hist is None:
            self.wall_hist = np.zeros((n, 0, 3))
        self.wall_hist = np.ascontiguousarray(self.wall_hist, np.float64)
        self.step = int(self.step)
        self.time = float(self.time)
        self.forces_valid = bool(self.forces_valid)

    @property
    def n(self) -> int:
        return len(self.radius)

    @classmethod
    def spheres(cls, pos, radius, density, *, kind=0, vel=None, omega=None, seed=0) -> "State":
        """Solid spheres at ``pos`` (N,3) m with ``radius`` (N,) m and
        ``density`` kg/m^3 (scalar or (N,)); ids 0..N-1."""
        radius = np.asarray(radius, np.float64).reshape(-1)
        pos = np.asarray(pos, np.float64).reshape(-1, 3)
        if radius.size == 1 and len(pos) != 1:
            radius = np.full(len(pos), radius[0])
        mass = np.asarray(density, np.float64) * 4.0 / 3.0 * np.pi * cube(radius)
        n = len(radius)
        rng = np.random.default_rng(seed)
        return cls(pos=pos, vel=np.zeros((n, 3)) if vel is None else vel,
                   omega=np.zeros((n, 3)) if omega is None else omega, radius=radius,
                   mass=mass, inertia=0.4 * mass * radius**2, kind=kind, id=np.arange(n),
                   rng_state=json.dumps(rng.bit_generator.state))

    def rng(self) -> np.random.Generator:
        """A Generator restored from ``rng_state`` (PCG64)."""
        g = np.random.default_rng()
        if self.rng_state:
            g.bit_generator.state = json.loads(self.rng_state)
        return g

    def select(self, idx) -> "State":
        """A new State with the particles ``idx`` (indices or bool mask);
        pair histories between kept particles survive."""
        idx = np.arange(self.n)[idx]
        keep = np.isin(self.pair_ids, self.id[idx]).all(axis=1) if len(self.pair_ids) else np.zeros(0, bool)
        return State(pos=self.pos[idx], vel=self.vel[idx], omega=self.omega[idx],
                     radius=self.radius[idx], mass=self.mass[idx], inertia=self.inertia[idx],
                     kind=self.kind[idx], id=self.id[idx], force=self.force[idx],
                     torque=self.torque[idx], forces_valid=False,
                     pair_ids=self.pair_ids[keep], pair_shear=self.pair_shear[keep],
                     wall_hist=self.wall_hist[idx], step=self.step, time=self.time,
                     rng_state=self.rng_state)

    def concat(self, other: "State") -> "State":
        """This state plus the particles of ``other`` (their ids are shifted
        past this state's largest id when they collide; other's pair
        histories are kept with the shifted ids)."""
        oid = other.id.copy()
        opairs = other.pair_ids.copy()
        if np.intersect1d(self.id, oid).size:
            shift = int(self.id.max(initial=-1)) + 1 - int(oid.min(initial=0))
            oid += shift
            opairs += shift
        w = max(self.wall_hist.shape[1], other.wall_hist.shape[1])

        def pad(h):
            out = np.zeros((h.shape[0], w, 3))
            out[:, :h.shape[1]] = h
            return out

        cat = np.concatenate
        return State(pos=cat([self.pos, other.pos]), vel=cat([self.vel, other.vel]),
                     omega=cat([self.omega, other.omega]), radius=cat([self.radius, other.radius]),
                     mass=cat([self.mass, other.mass]), inertia=cat([self.inertia, other.inertia]),
                     kind=cat([self.kind, other.kind]), id=cat([self.id, oid]),
                     force=cat([self.force, other.force]), torque=cat([self.torque, other.torque]),
                     forces_valid=False, pair_ids=cat([self.pair_ids, opairs]),
                     pair_shear=cat([self.pair_shear, other.pair_shear]),
                     wall_hist=cat([pad(self.wall_hist), pad(other.wall_hist)]),
                     step=self.step, time=self.time, rng_state=self.rng_state)

    def copy(self) -> "State":
        return State(**{f.name: (getattr(self, f.name).copy() if isinstance(getattr(self, f.name), np.ndarray)
                                 else getattr(self, f.name)) for f in fields(self)})


ARRAY_FIELDS = ("pos", "vel", "omega", "radius", "mass", "inertia", "kind", "id", "force",
                "torque", "pair_ids", "pair_shear", "wall_hist")
SCALAR_FIELDS = ("forces_valid", "step", "time", "rng_state")

# one row per particle (permuted together by Engine.sort_spatially)
PARTICLE_FIELDS = ("pos", "vel", "omega", "radius", "mass", "inertia", "kind", "id", "force",
                   "torque", "wall_hist")


def spatial_order(pos, cell):
    """Indices that sort points by cell (z, then y, then x; cubic cells of
    side ``cell``): points close in space end up close in the arrays."""
    pos = np.asarray(pos, np.float64)
    if len(pos) == 0:
        return np.zeros(0, np.int64)
    c = np.floor((pos - pos.min(axis=0)) / cell).astype(np.int64)
    return np.lexsort((c[:, 0], c[:, 1], c[:, 2]))
