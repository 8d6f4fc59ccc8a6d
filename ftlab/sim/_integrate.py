"""The time step: velocity Verlet around the force pass (numba kernels).

Scheme (identical to LAMMPS ``fix nve/sphere``): forces evaluated with the
half-step velocities,

    v(n+1/2) = v(n) + dt/2 a(n);  x(n+1) = x(n) + dt v(n+1/2)
    F(n+1)   = F(x(n+1), v(n+1/2), w(n+1/2))
    v(n+1)   = v(n+1/2) + dt/2 a(n+1)

The second half kick of one step and the first of the next are one loop,
together with the sum of the threads' force buffers and the drift.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ftlab.sim._contacts import BLK, build_inner, force_pass, write_back
from ftlab.sim._law import FAST, fluid_drag_rate
from ftlab.sim._neighbours import rebuild


@njit(cache=True, error_model="numpy")
def kick_drift(first, drift, kick, dt, use_drag, use_fluid, parts, nl, inner, walls, law, bufs):
    """`_kick_drift` on the engine's array groups, unpacked here, outside
    the parallel loop (numba 0.60 loses some writes to arrays taken from a
    namedtuple in a parallel function: the neighbour list's displacement
    check did)."""
    _kick_drift(first, drift, kick, dt, use_drag, use_fluid, parts.pos, parts.vel, parts.omega,
                parts.force, parts.torque, parts.inv_mass, parts.inv_inertia, parts.mass,
                parts.inertia, parts.radius, parts.kind, bufs.fbuf, bufs.tbuf, bufs.rows,
                law.gkind, law.gscale, law.drag, law.fluid, nl.disp, nl.dmax, inner.disp, inner.dmax,
                nl.chunk_b, walls.box, walls.periodic)


@njit(cache=True, parallel=True, error_model="numpy")
def _kick_drift(first, drift, kick, dt, use_drag, use_fluid, pos, vel, omega, force, torque,
                inv_mass, inv_inertia, mass, inertia, radius, kind, fbuf, tbuf, rows, gkind, gscale, drag,
                fluid, disp, dmax, disp_in, dmax_in, chunk_b, box, periodic):
    """Unless ``first``: gravity and drag (``use_drag``: linear, per
    particle; ``use_fluid``: the water's, per kind, `fluid_drag_rate` on the
    half-step velocity and the Stokes torque) into force/torque, the force
    buffers added in and zeroed (buffer b only over the rows the pass
    wrote, rows[b, 0] to rows[b, 1]: with the rows in cell order each
    thread's buffer covers about its own chunk, so no thread reads the
    whole of the others'; the sum is in buffer order), and, if ``kick``,
    the previous step's second half kick. If ``drift``: this step's first
    half kick and drift (``kick`` is implied); nl.dmax[t] / inner.dmax[t]:
    the largest squared displacement in chunk t since the last neighbour-list
    / inner-list build. ``first``, not ``drift``, not ``kick``: nothing.
    Plain arrays only (see `kick_drift`)."""
    T = chunk_b.shape[0] - 1
    nb = fbuf.shape[0]
    h = 0.5 * dt
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    for t in prange(T):
        lo = chunk_b[t]
        hi = chunk_b[t + 1]
        if not first:
            for i_ in range(lo, hi):
                i = np.uint64(i_)
                ki = np.uint64(kind[i])
                mi = mass[i]
                gs = gscale[i]
                force[i, 0] = mi * gkind[ki, 0] * gs
                force[i, 1] = mi * gkind[ki, 1] * gs
                force[i, 2] = mi * gkind[ki, 2] * gs
                torque[i, 0] = 0.0
                torque[i, 1] = 0.0
                torque[i, 2] = 0.0
                if use_drag:
                    cd = drag[i, 0]
                    cr = drag[i, 1]
                    if cd != 0.0 or cr != 0.0:
                        for c_ in range(3):
                            c = np.uint64(c_)
                            force[i, c] -= cd * mi * vel[i, c]
                            torque[i, c] -= cr * inertia[i] * omega[i, c]
            if use_fluid:
                _fluid_drag(lo, hi, vel, omega, radius, kind, fluid, force, torque)
            for b_ in range(nb):
                b = np.uint64(b_)
                fb = fbuf[b]
                tb = tbuf[b]
                for i_ in range(max(lo, rows[b, 0]), min(hi, rows[b, 1])):
                    i = np.uint64(i_)
                    for c_ in range(3):
                        c = np.uint64(c_)
                        force[i, c] += fb[i, c]
                        torque[i, c] += tb[i, c]
                        fb[i, c] = 0.0
                        tb[i, c] = 0.0
            if kick and not drift:
                for i_ in range(lo, hi):
                    i = np.uint64(i_)
                    for c_ in range(3):
                        c = np.uint64(c_)
                        vel[i, c] += h * force[i, c] * inv_mass[i]
                        omega[i, c] += h * torque[i, c] * inv_inertia[i]
        if drift:
            dm = 0.0
            dmi = 0.0
            for i_ in range(lo, hi):
                i = np.uint64(i_)
                for c_ in range(3):
                    c = np.uint64(c_)
                    dv = h * force[i, c] * inv_mass[i]
                    dw = h * torque[i, c] * inv_inertia[i]
                    if not first:
                        # the previous step's second half kick, with the same forces
                        vel[i, c] += dv
                        omega[i, c] += dw
                    vel[i, c] += dv
                    omega[i, c] += dw
                    dxc = dt * vel[i, c]
                    pos[i, c] += dxc
                    disp[i, c] += dxc
                    disp_in[i, c] += dxc
                if anyper:
                    for c_ in range(3):
                        c = np.uint64(c_)
                        if periodic[c] != 0:
                            pos[i, c] -= box[c] * math.floor(pos[i, c] / box[c])
                d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
                dm = max(dm, d2)
                d2 = disp_in[i, 0] ** 2 + disp_in[i, 1] ** 2 + disp_in[i, 2] ** 2
                dmi = max(dmi, d2)
            dmax[t] = dm
            dmax_in[t] = dmi


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _fluid_drag(lo, hi, vel, omega, radius, kind, fluid, force, torque):
    """The water's drag on rows lo..hi-1 (`fluid_drag_rate` on the half-step
    velocity, the Stokes torque), subtracted from force/torque. Its own
    loop, not a branch in the gravity loop of `_kick_drift`: that loop stays
    as it was for dry runs, and this one, with its square root and power per
    particle, is compiled with the force pass's fast-math flags."""
    for i_ in range(lo, hi):
        i = np.uint64(i_)
        ki = np.uint64(kind[i])
        lin = fluid[ki, 0]
        r = radius[i]
        if lin != 0.0:
            sp = math.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
            cf = fluid_drag_rate(lin, fluid[ki, 1], 2.0 * r, sp)
            force[i, 0] -= cf * vel[i, 0]
            force[i, 1] -= cf * vel[i, 1]
            force[i, 2] -= cf * vel[i, 2]
        rot = fluid[ki, 2] * r * r * r
        torque[i, 0] -= rot * omega[i, 0]
        torque[i, 1] -= rot * omega[i, 1]
        torque[i, 2] -= rot * omega[i, 2]


@njit(cache=True, error_model="numpy")
def draw_inner(model, use_t, inner_skin, parts, nl, inner, walls, law, counters):
    """Draw the inner contact list (`build_inner`) and reset its
    displacements. Returns (pairs, walls, ok): not ok when the blocks are
    too small, counters[3] / counters[4] then hold the slots needed."""
    npair, nwall = build_inner(parts.pos, parts.radius, parts.mass, parts.kind, nl.nbr, nl.nn,
                               nl.shear, walls.whist, law.ptab, law.wtab, model, use_t, inner_skin,
                               walls.box, walls.periodic, walls.planes, walls.cyl_r, inner.pw,
                               inner.pi, inner.ww, inner.wi)
    if npair > inner.pw.shape[0] * BLK or nwall > inner.ww.shape[0] * BLK:
        counters[3] = npair
        counters[4] = nwall
        return npair, nwall, False
    counters[1] += 1
    inner.disp[:] = 0.0
    inner.dmax[:] = 0.0
    return npair, nwall, True


@njit(cache=True, error_model="numpy")
def advance(nsteps, first, pending, drawn, npair_in, nwall_in, dt, skin, inner_skin, model, use_t,
            use_r, use_drag, use_fluid, parts, nl, inner, walls, bonds, law, bufs):
    """Take up to ``nsteps`` velocity-Verlet steps.

    ``first``: force/torque are current and the buffers empty (start of a
    run). ``pending``: the drift of the first step is done already
    (resuming after a code 1 or 3): start with the list builds and the
    force pass. Returns (steps done, code): 0 all done, velocities at the
    full step; 1 the neighbour list needs counters[2] slots per row; 2
    overlap beyond the limit (the run finished consistently at the step
    that saw it); 3 the inner list needs counters[3] pair and counters[4]
    wall slots. Codes 1 and 3: grow, call again with pending=True.
    counters[0] / [1] count the neighbour-list / inner-list builds. The
    histories are in the neighbour-list slots on return. ``drawn``: the
    inner list holds ``npair_in`` / ``nwall_in`` entries drawn at the current
    positions and radii with nothing changed since (the force set-up's draw,
    `Engine._forces_now`): it is used as it is, not drawn again; its
    displacements count from that draw.

    The inner list holds every pair within ``inner_skin`` of contact, so a
    list drawn a step earlier holds the same contacts in the same order, and
    the pairs it holds besides them add nothing: one thread's forces are the
    same to the bit. With several threads the blocks a thread takes can
    shift, and with them the order of the buffer sums (round-off)."""
    s = 0
    code = 0
    npair = npair_in if drawn else 0
    nwall = nwall_in if drawn else 0
    built = drawn
    counters = bufs.counters
    while s < nsteps:
        if not pending:
            kick_drift(first and s == 0, True, True, dt, use_drag, use_fluid, parts, nl, inner,
                       walls, law, bufs)
        pending = False
        outer = 2.0 * math.sqrt(nl.dmax.max()) + 2.0 * nl.scal[0] > skin
        if outer or not built or 2.0 * math.sqrt(inner.dmax.max()) > inner_skin:
            if built and use_t:
                write_back(npair, nwall, inner.pw, inner.pi, inner.ww, inner.wi, nl.shear,
                           walls.whist)
            built = False
            if outer:
                need = rebuild(parts.pos, parts.radius, parts.kind, law.cmask, skin, walls.periodic,
                               walls.box, nl.nbr, nl.nn, nl.shear, use_t, nl.chunk_a, nl.chunk_b,
                               nl.disp, nl.scal, nl.rbuild, law.excl_ptr, law.excl_j)
                if need > nl.nbr.shape[1]:
                    counters[2] = need
                    return s, 1
                counters[0] += 1
                nl.dmax[:] = 0.0
            npair, nwall, ok = draw_inner(model, use_t, inner_skin, parts, nl, inner, walls, law,
                                          counters)
            if not ok:
                return s, 3
            built = True
        force_pass(model, use_t, use_r, s == nsteps - 1, dt, npair, nwall, inner, parts, walls,
                   bonds, bufs)
        s += 1
        if bufs.ovmax.max() > 1.0:
            code = 2
            break
    # finish the last step: its forces into force/torque, the second half kick
    if built:
        kick_drift(False, False, True, dt, use_drag, use_fluid, parts, nl, inner, walls, law, bufs)
    if built and use_t:
        write_back(npair, nwall, inner.pw, inner.pi, inner.ww, inner.wi, nl.shear, walls.whist)
    return s, code
