"""The named groups of arrays the step kernels take (numba accepts namedtuples).

The engine owns and allocates them; `ftlab.sim._integrate.advance` takes
the groups and hands their arrays to the parallel kernels as plain
arguments. Never pass a group into a ``parallel=True`` function: numba
0.60 loses writes to arrays taken from a namedtuple there, even when they
are unpacked before the ``prange`` loop (the neighbour list's displacement
maximum stayed 0, so the list was never rebuilt; caught by the energy test).
"""
from __future__ import annotations

from collections import namedtuple

# (N, 3) pos, vel, omega, force, torque; (N,) radius, mass, inertia, their
# inverses and kind
Particles = namedtuple("Particles", "pos vel omega radius mass inertia inv_mass inv_inertia kind "
                                    "force torque")
# the half Verlet list (`ftlab.sim._neighbours`): nbr (N, M), nn (N,), shear
# (N, M, 3); chunk_a / chunk_b (T+1,) row shares by work / by rows; disp
# (N, 3) displacement since the build, dmax (T,) its largest square per
# chunk, scal[0] the radius growth since the build, rbuild (N,) the radii then
Neighbours = namedtuple("Neighbours", "nbr nn shear chunk_a chunk_b disp dmax scal rbuild")
# the inner contact list (`ftlab.sim._contacts`): pair and wall blocks, and
# the displacement since it was drawn
Inner = namedtuple("Inner", "pw pi ww wi disp dmax")
# planes (P, 4), cyl_r (m, <= 0: none), box (3,), periodic (3,) int, whist (N, W, 3)
Walls = namedtuple("Walls", "planes cyl_r box periodic whist")
# harmonic bonds: ij (B, 2), k (B,) N/m, r0 (B,) m, chunk (T+1,)
Bonds = namedtuple("Bonds", "ij k r0 chunk")
# the contact tables (`Params.pair_table` / `wall_table`), the kinds that
# collide, gravity per kind (K, 3), drag per particle (N,) 1/s, the water's
# drag per kind (K, 3) (`ftlab.sim.params.Params.fluid`; zeros: off), and the
# pairs left out of contact (bonded pairs, `Engine.set_bonds`): a CSR table
# excl_ptr (N + 1,) / excl_j, or excl_ptr of shape (1,) for none
Law = namedtuple("Law", "ptab wtab cmask gkind gscale drag fluid excl_ptr excl_j")
# per-thread force buffers (T, N, 3), the rows each wrote (T, 2), the
# largest overlap ratio and the elastic energy per thread (T,), counters (5,)
Buffers = namedtuple("Buffers", "fbuf tbuf rows ovmax energy counters")
