"""The DEM engine: a `State` advanced under `Params` by the numba kernels.

`Engine(state, params)` advances a `State` in place with `run(nsteps)`.
Where each part lives: parameters and time step in `ftlab.sim.params`,
the container in `ftlab.containers`; the neighbour search in `ftlab.sim._neighbours`; the
contact law in `ftlab.sim._law`; the force pass over the inner contact list
in `ftlab.sim._contacts`; the integrator in `ftlab.sim._integrate`. The
engine owns the arrays (a few named groups, `ftlab.sim._arrays`), validates,
and turns kernel return codes into errors that name the setting to change.
"""
from __future__ import annotations

import contextlib
import math
import time as _time
from dataclasses import replace

import numpy as np

from ftlab.errors import InputError, NumericalError
from ftlab.sim import _contacts as KC
from ftlab.sim import _integrate as KI
from ftlab.sim import _neighbours as KN
from ftlab.sim._arrays import Bonds, Buffers, Inner, Law, Neighbours, Particles, Walls
# re-exported: the engine's public names before the parameters had their module
from ftlab.sim.params import (MODELS, Container, Params, collision_time,  # noqa: F401
                              restitution_from_zeta, stable_dt, verlet_dt_limit,
                              zeta_from_restitution)
from ftlab.sim.state import PARTICLE_FIELDS, State, spatial_order

PARALLEL_MIN_PER_THREAD = 400  # particles per thread below which fewer threads are used
INNER_SKIN_DIV = 15.0  # default inner_skin = skin / this (0.01 d at the paper scenes' 0.15 d skin)
M_START = 16           # neighbour-list slots per row at the start (grown on demand)


def _exclusions(ij, n):
    """The pairs (rows i < j) of ``ij`` as a CSR table for the neighbour
    search (`ftlab.sim._neighbours.build_rows`): ptr (n + 1,), the partners
    j > i of row i in ``js[ptr[i]:ptr[i + 1]]``."""
    a = np.minimum(ij[:, 0], ij[:, 1])
    b = np.maximum(ij[:, 0], ij[:, 1])
    o = np.lexsort((b, a))
    a, b = a[o], b[o]
    ptr = np.zeros(n + 1, np.int64)
    np.add.at(ptr, a + 1, 1)
    return np.cumsum(ptr), np.ascontiguousarray(b, np.int64)


class Engine:
    """Advance a `State` under `Params`.

    ``Engine(state, params)`` keeps references to the state's arrays and
    updates them in place; `state` returns it with the contact histories
    exported. ``threads``: the number of parallel chunks (default: numba's
    thread count); the same state, params and ``threads`` give bit-identical
    results.
    """

    def __init__(self, state: State, params: Params, *, threads: int | None = None,
                 sort_every: int = 0, contact_list: bool = True,
                 inner_skin: float | None = None):
        """``sort_every`` > 0: at the start of the first `run` and every time
        the step count passes a multiple of it, `sort_spatially` puts the
        particles back in cell order (as LAMMPS sorts its atoms at the setup
        of a run and every 1000 steps): a pour scrambles the rows, and
        neighbours far apart in memory cost cache misses on one thread and
        cache-line traffic between threads. The rows of ``state`` are then
        permuted in place (ids, histories, bonds and drag travel along):
        leave it 0 when the caller keeps row indices.

        ``inner_skin`` (m, default skin / 15): the inner contact list's
        skin (`ftlab.sim._contacts`); it sets only the speed.

        ``contact_list``: deprecated, no effect. The inner contact list is
        the only force path; the neighbour-list pass it selected against
        (``False``, ``"auto"``) was removed, and those values are refused.
        """
        import numba

        if contact_list is not True:
            raise InputError(
                f"engine: contact_list = {contact_list!r}: the neighbour-list force pass was "
                "removed, the inner contact list is the only force path; drop the argument")
        self._inner_skin_given = inner_skin
        if inner_skin is not None and not (inner_skin > 0 and inner_skin <= params.skin):
            raise InputError(f"engine: inner_skin = {inner_skin}, expected 0 < inner_skin <= skin "
                             f"({params.skin:g} m)")
        self.params = params
        self.sort_every = int(sort_every)
        if self.sort_every < 0:
            raise InputError(f"engine: sort_every = {sort_every}, expected >= 0 (0 = never)")
        self._threads_given = threads
        self._threads_max = int(threads or numba.get_num_threads())
        self.stats = {"list_builds": 0, "inner_builds": 0, "steps": 0, "wall_s": 0.0}
        self._exclude_bonded = False  # bonded pairs left out of contact (`set_bonds`)
        self._start(state)

    @classmethod
    def from_state(cls, state: State, params: Params, **kw) -> "Engine":
        """Same as the constructor (histories are taken from ``state.pair_ids``)."""
        return cls(state, params, **kw)

    def restart(self) -> None:
        """Forget everything derived from the state, as a new Engine on
        `state` would: the lists (rebuilt and the histories re-imported
        before the next force pass), the sort flag, the energy check's
        memory. `stats` keep counting."""
        st = self.state
        p = self.params
        if p.bonds is not None and len(p.bonds[0]):
            # the rest lengths as they are now (`bonds_r0` is changed in place)
            i, j, k, _ = p.bonds
            self.params = replace(p, bonds=(i, j, k, self._bonds.r0.copy()))
        self._start(st)

    # ------------------------------------------------------------------ setup
    def _start(self, state: State) -> None:
        self._sorted_once = False
        self._load_state(state)
        self._set_params_arrays()
        self._reset_checks()

    def _reset_checks(self):
        self._E_prev = None
        self._scale_prev = None
        self._grow_count = 0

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
        T = max(1, min(self._threads_max, n // PARALLEL_MIN_PER_THREAD)) \
            if self._threads_given is None else max(1, min(self._threads_max, max(1, n)))
        self._T = T
        rows = np.zeros((T, 2), np.int64)
        rows[:, 1] = n  # rows of the force buffers the last pass wrote, per thread
        self._bufs = Buffers(fbuf=np.zeros((T, n, 3)), tbuf=np.zeros((T, n, 3)), rows=rows,
                             ovmax=np.zeros(T), energy=np.zeros(T), counters=np.zeros(5, np.int64))
        chunk = np.linspace(0, n, T + 1).round().astype(np.int64)
        # dmax = inf forces a list build before the first force pass
        self._nl = Neighbours(nbr=np.zeros((n, M_START), np.int64), nn=np.zeros(n, np.int64),
                              shear=np.zeros((n, M_START, 3)), chunk_a=chunk.copy(), chunk_b=chunk,
                              disp=np.zeros((n, 3)), dmax=np.full(T, np.inf), scal=np.zeros(1),
                              rbuild=s.radius.copy())
        self._inner = None       # inner contact-list blocks, allocated on first use
        self._drawn = None       # (pairs, walls) of an inner list drawn by the force set-up, unused yet
        # the force set-up's inner list goes to the first step (False: drawn again, as before;
        # the same numbers at one thread: tests/test_sim_engine.py,
        # test_force_setup_draw_handed_to_the_first_step_same_bits)
        self.hand_off_draw = True
        self._inv_mass = 1.0 / s.mass
        self._inv_inertia = 1.0 / s.inertia
        self._hist_pending = True
        self._forces_ok = bool(s.forces_valid)

    def _set_params_arrays(self):
        p = self.params
        s = self._s
        n = s.n
        self._model = MODELS[p.model]
        self._use_t = bool((p.mu > 0).any() or (p.wall_mu > 0).any())
        self._use_r = bool((p.mu_roll > 0).any() or (p.wall_mu_roll > 0).any())
        c = p.container
        self._walls = Walls(planes=c.planes(), cyl_r=c.cyl_r, box=c.box_array(),
                            periodic=c.periodic_array(), whist=s.wall_hist)
        if c.kind == "box":
            cut = 2 * (2 * (s.radius.max() if n else 0) + p.skin)
            for k in range(3):
                if self._walls.periodic[k] and self._walls.box[k] < cut:
                    raise InputError(f"container: periodic box side {self._walls.box[k]:.4g} m is "
                                     f"shorter than 2 x (2 r_max + skin) = {cut:.4g} m")
        if p.drag is not None:
            d = np.asarray(p.drag, np.float64)
            if d.shape == (n,):
                d = np.repeat(d[:, None], 2, axis=1)  # the same rate on translation and rotation
            if d.shape != (n, 2):
                raise InputError(f"engine params: drag has shape {d.shape}, expected ({n},) or ({n}, 2)")
            drag = np.array(d, np.float64)  # writable copy: one compiled signature
            self._use_drag = bool((d != 0).any())
        else:
            drag = np.zeros((1, 2))
            self._use_drag = False
        if p.gravity_scale is not None:
            gs = np.array(p.gravity_scale, np.float64)
            if gs.shape != (n,) or not np.isfinite(gs).all():
                raise InputError(f"engine params: gravity_scale has shape {gs.shape} or a non-finite "
                                 f"value, expected ({n},) finite factors")
        else:
            gs = np.ones(n)
        if p.fluid is not None:
            fluid = np.array(p.fluid, np.float64)
            self._use_fluid = bool((fluid != 0).any())
        else:
            fluid = np.zeros((p.n_kinds, 3))
            self._use_fluid = False
        self._law = Law(ptab=p.pair_table(), wtab=p.wall_table(), cmask=p.collide_mask(),
                        gkind=p.gravity, gscale=gs, drag=drag, fluid=fluid,
                        excl_ptr=np.zeros(1, np.int64), excl_j=np.zeros(0, np.int64))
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
        self._check_drag()

    def _check_drag(self) -> None:
        """The water's drag (`Params.fluid`) at the particles' speeds now
        must be soft enough for dt (`ftlab.sim.water.check_drag_dt`)."""
        s = self._s
        if self._use_fluid and s.n:
            from ftlab.sim.water import check_drag_dt, drag_rate_max

            with np.errstate(under="ignore"):
                sp = np.sqrt((s.vel**2).sum(1))
            rate = drag_rate_max(self._law.fluid, s.kind, s.radius, s.mass, s.inertia, sp)
            check_drag_dt(rate, self.params.dt, f"at step {s.step}")

    def _set_bonds(self, bonds):
        n = self._s.n
        if bonds is None or len(bonds[0]) == 0:
            ij, k, r0 = np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0)
        else:
            i, j, k, r0 = bonds
            ij = np.column_stack([np.asarray(i, np.int64), np.asarray(j, np.int64)])
            if ((ij < 0) | (ij >= n)).any() or (ij[:, 0] == ij[:, 1]).any():
                raise InputError(f"bonds: indices must be distinct rows in 0..{n - 1}")
            ij = np.ascontiguousarray(ij)
            # writable copies (a read-only array would be a second compiled signature)
            k = np.array(np.broadcast_to(np.asarray(k, np.float64), (len(ij),)))
            r0 = np.array(np.broadcast_to(np.asarray(r0, np.float64), (len(ij),)))
        chunk = np.linspace(0, len(k), self._T + 1).round().astype(np.int64)
        self._bonds = Bonds(ij=ij, k=k, r0=r0, chunk=chunk)
        if self._exclude_bonded and len(ij):
            ptr, js = _exclusions(ij, n)
            self._law = self._law._replace(excl_ptr=ptr, excl_j=js)
        else:
            self._law = self._law._replace(excl_ptr=np.zeros(1, np.int64), excl_j=np.zeros(0, np.int64))
        self._forces_ok = False

    def set_params(self, params: Params) -> None:
        """Replace the parameters (tables, gravity, drag, bonds...) between runs;
        contact histories are kept."""
        self.params = params
        self._set_params_arrays()
        self._forces_ok = False

    def set_bonds(self, i, j, k, r0, *, exclude_contact: bool = False) -> None:
        """Set the harmonic bonds (rows i, j; k N/m; r0 m); empty arrays remove them.

        ``exclude_contact``: bonded pairs have no contact (left out of the
        neighbour list, as LAMMPS's ``special_bonds lj/coul 0`` does), so a
        bond is their only interaction even where their kinds collide: for
        voids that touch each other by contact but are held by their links
        where they overlap at insertion. It stays in force (through sorts
        and restarts) until the next `set_bonds`."""
        was = self._exclude_bonded
        self._exclude_bonded = bool(exclude_contact)
        self.params = replace(self.params, bonds=(i, j, k, r0))
        self._set_bonds(self.params.bonds)
        if was or self._exclude_bonded:
            self._nl.dmax[:] = np.inf  # the exclusions changed: rebuild before the next pass
        self._check_dt()

    @property
    def bonds_r0(self) -> np.ndarray:
        """Rest lengths of the bonds (m): may be modified in place between runs."""
        self._forces_ok = False
        return self._bonds.r0

    @property
    def threads(self) -> int:
        """The number of parallel chunks the kernels run on (the results
        depend on it through the order of the force sums)."""
        return self._T

    @property
    def inner_skin(self) -> float:
        """The inner contact list's skin (m)."""
        g = self._inner_skin_given
        return float(g) if g is not None else self.params.skin / INNER_SKIN_DIV

    def set_radii(self, new_radii, *, mass=None, inertia=None) -> None:
        """Change particle radii (m) between runs (and optionally masses /
        inertias). The neighbour list stays valid: it is rebuilt when twice
        the largest displacement plus twice the largest radius growth since
        the last build exceeds the skin."""
        s, nl = self._s, self._nl
        r = np.asarray(new_radii, np.float64)
        if r.shape != (s.n,) or not (r > 0).all() or not np.isfinite(r).all():
            raise InputError(f"set_radii: expected ({s.n},) positive radii")
        growth = float(np.max(r - nl.rbuild, initial=0.0))
        s.radius[:] = r
        nl.scal[0] = max(nl.scal[0], growth)
        if mass is not None:
            s.mass[:] = mass
            self._inv_mass[:] = 1.0 / s.mass
        if inertia is not None:
            s.inertia[:] = inertia
            self._inv_inertia[:] = 1.0 / s.inertia
        if nl.scal[0] * 2 > self.params.skin:
            nl.dmax[:] = np.inf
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
        if p.gravity_scale is not None:
            kw["gravity_scale"] = np.asarray(p.gravity_scale)[order]
        if p.bonds is not None and len(p.bonds[0]):
            i, j, k, _ = p.bonds
            kw["bonds"] = (inv[np.asarray(i, np.int64)], inv[np.asarray(j, np.int64)], k,
                           self._bonds.r0.copy())
        if kw:
            self.params = replace(p, **kw)
        forces_ok = self._forces_ok
        bufs = self._bufs
        keep = (bufs.energy.copy(), bufs.ovmax.copy())
        s.forces_valid = False
        self._load_state(s)
        self._set_params_arrays()
        # the energy check carries on across the permutation
        self._bufs.energy[:], self._bufs.ovmax[:] = keep
        if forces_ok:
            # the permuted force/torque arrays are still the current forces:
            # only the list and the histories in it are rebuilt
            self._rebuild_now()
            self._import_history()
            self._forces_ok = True
        return True

    # ------------------------------------------------------------ histories
    def _rebuild_now(self):
        while True:
            nl = self._nl  # a new tuple after _grow
            with self._threads_set():
                need = KN.rebuild(self._s.pos, self._s.radius, self._s.kind, self._law.cmask,
                                  self.params.skin, self._walls.periodic, self._walls.box, nl.nbr,
                                  nl.nn, nl.shear, self._use_t, nl.chunk_a, nl.chunk_b, nl.disp,
                                  nl.scal, nl.rbuild, self._law.excl_ptr, self._law.excl_j)
            if need <= nl.nbr.shape[1]:
                break
            self._grow(need)
        nl.dmax[:] = 0.0
        self.stats["list_builds"] += 1

    def _grow(self, need):
        """Room for ``need`` neighbours per row (and a quarter more)."""
        M = int(need * 1.25) + 4
        nl = self._nl
        n, M0 = nl.nbr.shape
        nbr = np.zeros((n, M), np.int64)
        nbr[:, :M0] = nl.nbr
        sh = np.zeros((n, M, 3))
        sh[:, :M0] = nl.shear
        self._nl = nl._replace(nbr=nbr, shear=sh)

    def _grow_inner(self, npair, nwall):
        """Inner contact-list blocks for at least npair pair and nwall wall slots."""
        B = KC.BLK
        nbp = max(1, -(-int(npair) // B))
        nbw = max(1, -(-int(nwall) // B))
        n = self._s.n
        self._inner = Inner(pw=np.zeros((nbp, KC.NPF * B)), pi=np.zeros((nbp, KC.NI * B), np.int64),
                            ww=np.zeros((nbw, KC.NPF * B)), wi=np.zeros((nbw, KC.NI * B), np.int64),
                            disp=np.zeros((n, 3)), dmax=np.zeros(self._T))

    def _need_inner(self):
        if self._inner is None:
            # room for every list entry and one wall slot per particle and
            # wall: grown on demand (code 3)
            p = self.params
            self._grow_inner(int(self._nl.nn.sum()) + 64,
                             self._s.n * max(1, p.container.n_walls) // 4 + 64)

    @property
    def inner_capacity(self) -> tuple[int, int]:
        """(pair, wall) slots of the inner contact list now (0, 0 before the first pass)."""
        if self._inner is None:
            return 0, 0
        return self._inner.pw.shape[0] * KC.BLK, self._inner.ww.shape[0] * KC.BLK

    def _import_history(self):
        s, nl = self._s, self._nl
        if len(s.pair_ids) and self._use_t:
            row = {int(v): k for k, v in enumerate(s.id)}
            a = np.array([row.get(int(x), -1) for x in s.pair_ids[:, 0]], np.int64)
            b = np.array([row.get(int(x), -1) for x in s.pair_ids[:, 1]], np.int64)
            ok = (a >= 0) & (b >= 0)
            a, b, sh = a[ok], b[ok], s.pair_shear[ok].copy()
            swap = a > b
            a[swap], b[swap] = b[swap], a[swap].copy()
            sh[swap] *= -1.0  # history stored as seen from the lower row
            KN.fill_history(nl.nbr, nl.nn, nl.shear, a, b, sh)
        self._hist_pending = False

    def _export_history(self):
        s, nl = self._s, self._nl
        if not self._use_t or s.n == 0:
            s.pair_ids = np.zeros((0, 2), np.int64)
            s.pair_shear = np.zeros((0, 3))
            return
        cols = np.arange(nl.nbr.shape[1])[None, :] < nl.nn[:, None]
        nz = cols & (np.abs(nl.shear).sum(axis=2) > 0)
        i, k = np.nonzero(nz)
        j = nl.nbr[i, k]
        s.pair_ids = np.column_stack([s.id[i], s.id[j]])
        s.pair_shear = nl.shear[i, k].copy()

    @property
    def state(self) -> State:
        """The state (same arrays as the engine advances), histories exported."""
        if not self._hist_pending:
            self._export_history()
        self._s.forces_valid = self._forces_ok
        return self._s

    # ----------------------------------------------------------------- run
    def _parts(self) -> Particles:
        s = self._s
        return Particles(pos=s.pos, vel=s.vel, omega=s.omega, radius=s.radius, mass=s.mass,
                         inertia=s.inertia, inv_mass=self._inv_mass, inv_inertia=self._inv_inertia,
                         kind=s.kind, force=s.force, torque=s.torque)

    def _lists_current(self):
        """The neighbour list valid for the current positions, histories in it."""
        nl = self._nl
        if self._hist_pending or not np.isfinite(nl.dmax).all() or \
                2 * math.sqrt(nl.dmax.max()) + 2 * nl.scal[0] > self.params.skin:
            self._rebuild_now()
        if self._hist_pending:
            self._import_history()
        self._need_inner()

    def _forces_now(self, collect: bool):
        """One force pass at the current state (dt = 0: histories not
        advanced), its elastic energy and overlap ratio into the buffers;
        if ``collect``, the totals (with gravity and drag) into force/torque,
        else the buffers zeroed. Called with run-time flags only: the
        kernels' specialisations are the stepping ones (`KC.force_pass`)."""
        self._lists_current()
        bufs = self._bufs
        bufs.ovmax[:] = 0
        parts = self._parts()
        with self._threads_set():
            while True:
                npair, nwall, ok = KI.draw_inner(self._model, self._use_t, self.inner_skin, parts,
                                                 self._nl, self._inner, self._walls, self._law,
                                                 bufs.counters)
                if ok:
                    break
                self._grow_inner(int(bufs.counters[3] * 1.25) + 64, int(bufs.counters[4] * 1.25) + 64)
            KC.force_pass(self._model, self._use_t, self._use_r, True, 0.0, npair, nwall,
                          self._inner, parts, self._walls, self._bonds, bufs)
            if collect:
                KI.kick_drift(False, False, False, 0.0, self._use_drag, self._use_fluid, parts,
                              self._nl, self._inner, self._walls, self._law, bufs)
        if not collect:
            bufs.fbuf[:] = 0.0
            bufs.tbuf[:] = 0.0
        self._count_builds()
        return int(npair), int(nwall)

    def _setup_forces(self):
        """The forces at the current state; returns (pairs, walls) of the inner list it drew."""
        drawn = self._forces_now(collect=True)
        self._forces_ok = True
        return drawn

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

    def _count_builds(self):
        c = self._bufs.counters
        self.stats["list_builds"] += int(c[0])
        self.stats["inner_builds"] += int(c[1])
        c[0] = 0
        c[1] = 0

    def _advance(self, nsteps):
        """Up to nsteps steps; grows the lists when a kernel asks. Returns
        (steps done, code 0 or 2 = overlap beyond the limit)."""
        p = self.params
        self._need_inner()
        done = 0
        pending = False
        with self._threads_set():
            while done < nsteps:
                self._bufs.ovmax[:] = 0
                drawn, self._drawn = self._drawn, None
                k, code = KI.advance(nsteps - done, True, pending, drawn is not None,
                                     *(drawn or (0, 0)), p.dt, p.skin, self.inner_skin,
                                     self._model, self._use_t, self._use_r, self._use_drag,
                                     self._use_fluid, self._parts(), self._nl, self._inner, self._walls,
                                     self._bonds, self._law, self._bufs)
                done += k
                c = self._bufs.counters
                pending = code in (1, 3)
                if code == 1:
                    self._grow(int(c[2]))
                    self._rebuild_now()
                elif code == 3:
                    self._grow_inner(int(c[3] * 1.25) + 64, int(c[4] * 1.25) + 64)
                elif code == 2:
                    break
        self._drawn = None
        self._count_builds()
        return done, code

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
            drawn = self._setup_forces()
            self._check(0, initial=True)
            # nothing moves between this draw and the first step: the step uses it
            # (`KI.advance`, ``drawn``) rather than drawing the same list again
            self._drawn = drawn if self.hand_off_draw else None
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
            self._drawn = None  # a draw is handed to the step right after it, never later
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
        self._check_drag()
        if initial and self._bufs.ovmax.max() > 1.0:
            ov, what = self._overlap_detail()
            raise NumericalError(
                f"particles created overlapping by {ov:.3g} of the smaller diameter ({what}), "
                "beyond stability.max_overlap: space them further apart")
        if not p.check_energy:
            self._E_prev = None
            return
        el = float(self._bufs.energy.sum())
        E = self.mechanical_energy(elastic=el)
        scale = self.kinetic_energy() + el + \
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
        ratio = float(self._bufs.ovmax.max())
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
        """(N, 3) total torque on each particle (N m) at the current positions."""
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
        """Energy stored in normal springs (pairs, walls) and bonds (J), at
        the current positions (`ftlab.sim._law.spring_energy`, `bond_force`)."""
        if not self._forces_ok or self._hist_pending:
            self._setup_forces()
        self._forces_now(collect=False)
        return float(self._bufs.energy.sum())

    def mechanical_energy(self, elastic: float | None = None) -> float:
        """Kinetic + gravitational (along non-periodic axes) + elastic energy (J)."""
        s, p = self._s, self.params
        g = p.gravity[s.kind] * (1 - self._walls.periodic)[None, :]
        if p.gravity_scale is not None:
            g = g * np.asarray(p.gravity_scale)[:, None]
        pe = -float((s.mass[:, None] * g * s.pos).sum())
        el = self.elastic_energy() if elastic is None else elastic
        return self.kinetic_energy() + pe + el

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Touching pairs now: rows (i, j) with i < j and their overlaps (m)."""
        s, nl, w = self._s, self._nl, self._walls
        if self._hist_pending or not self._forces_ok:
            self._setup_forces()
        cols = np.arange(nl.nbr.shape[1])[None, :] < nl.nn[:, None]
        i, k = np.nonzero(cols)
        j = nl.nbr[i, k]
        d = s.pos[i] - s.pos[j]
        if w.periodic.any():
            d -= w.box * np.rint(d / np.where(w.box > 0, w.box, 1)) * w.periodic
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
        for pl in self._walls.planes:
            h = pos @ pl[:3] - pl[3]
            best = max(best, float(((r - h) / (2 * r)).max(initial=0.0)))
        if self._walls.cyl_r > 0:
            h = self._walls.cyl_r - np.hypot(pos[:, 0], pos[:, 1])
            best = max(best, float(((r - h) / (2 * r)).max(initial=0.0)))
        return best
