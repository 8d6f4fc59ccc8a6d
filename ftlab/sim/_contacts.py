"""The force pass: the inner contact list and the walk over it (numba kernels).

The half neighbour list of `ftlab.sim._neighbours` (skin ``skin``) owns the
pairs and their shear histories. From it an *inner contact list* is drawn:
the list entries closer than r_i + r_j + ``inner_skin`` and the walls
closer than r_i + ``inner_skin``. Until some particle has moved
``inner_skin / 2`` since that draw, nothing outside it can touch, so the
force pass looks at the inner list only. In the settled bench pile (skin
0.15 d, inner skin 0.01 d) it holds 2.5 pairs per grain, against 3.7 list
entries for 2.0 touching pairs: whether an entry touches is no longer a
coin flip for the branch predictor, and the per-step work is the contact
law itself (`ftlab.sim._law`, the only place it is written).

The inner list is stored in blocks of ``BLK`` contacts. A block is one row
of a float array, each field at a constant offset (``F_* * BLK + c``), so
LLVM sees every access of a loop as the same base plus constants and needs
no run-time alias checks. Per step and block, four loops:
1. gather (scalar): the positions, velocities and spins of the block's
   particles into the block;
2. the contact law, branch-free (selects only), which LLVM vectorises
   (AVX2 on this machine's CPU); sliding is only flagged here;
3. the Coulomb limit on the flagged (sliding) contacts, scalar: no square
   root or division for the contacts that stick;
4. scatter (scalar) into the thread's force buffer.
The model flags (linear/Hertz, friction, rolling, wall or pair) are
compile-time constants of the law (`numba.literally`): as run-time values
they cost a quarter of it.

The histories live in the blocks while an inner list is in use and are
written back to the neighbour list's slots before any rebuild and at the end
of every `ftlab.sim._integrate.advance` call. Every parallel loop runs over
``T`` static shares, share t writing only its own force buffer, so the
summation order is fixed: the same input and the same ``T`` give
bit-identical output whatever the thread scheduling.

Indices on the hot paths are cast to unsigned (``np.uint64``): numba then
emits no negative-index wraparound code for each array access (-13 % per
particle-step when measured; the pass is instruction-bound)."""
from __future__ import annotations

import math

import numpy as np
from numba import literally, njit, prange

from ftlab.sim._law import (FAST, bond_force, contact_torque, coulomb_ratio, damping_constant,
                            lever_arms, normal_force, normal_spring, rolling_torque, shear_step,
                            slip_velocity, sliding, spring_energy, tangential_force, wall_gap)
from ftlab.sim._neighbours import min_image
from ftlab.sim.params import P_GT, P_KN, P_KT, P_MU, P_MUR, P_OVINV, P_ZETA

BLK = 64
# float fields of a block (each BLK long)
# fields kept from step to step (the first NPF: the per-contact constants
# and the shear history), in the contact list's blocks
F_RA = 0        # r_i
F_RB = 1        # r_j (walls: 0)
F_KN = 2        # k_n (linear) or K_h (Hertz)
F_CN = 3        # damping: linear c_n; Hertz c_n / (R* delta)^(1/4)
F_KT = 4        # kt / kn
F_GT = 5        # c_t / c_n
F_MU = 6
F_MUR = 7
F_OVD = 8       # 1 / (allowed overlap * smaller diameter)
F_REFF = 9      # R*
F_S0 = 10       # shear history
F_S1 = 11
F_S2 = 12
NPF = 13
# scratch fields of one step, in a per-thread work block (stays in L1: a
# block of all fields for every contact is 360 B a contact, more than the
# caches hold beyond ~5000 grains)
F_DX = 13       # contact vector (pairs: x_i - x_j; walls: inward normal * h)
F_DY = 14
F_DZ = 15
F_VX = 16       # relative velocity v_i - v_j
F_VY = 17
F_VZ = 18
F_WIX = 19      # spins
F_WIY = 20
F_WIZ = 21
F_WJX = 22
F_WJY = 23
F_WJZ = 24
F_RW = 25       # distance: pairs |x_i - x_j|, walls the clamped h
F_DLX = 26      # walls: overlap beyond the clamp (hh - h), for the overlap check
F_FX = 27       # outputs: force on i
F_FY = 28
F_FZ = 29
F_TI1 = 30      # torque on i
F_TI2 = 31
F_TI3 = 32
F_TJ1 = 33      # torque on j
F_TJ2 = 34
F_TJ3 = 35
F_DOV = 36      # overlap / allowed overlap
F_DL = 37       # overlap (0 if not touching)
F_FT1 = 38      # tangential force before the Coulomb limit
F_FT2 = 39
F_FT3 = 40
F_SL = 41       # 1: sliding, the Coulomb limit is applied after the vector loop
F_KTE = 42      # tangential stiffness of this step
F_FNM = 43      # mu |F_n| of this step
NF = 44
# int fields
I_I = 0
I_J = 1         # pairs: j; walls: the wall index p
I_K = 2         # pairs: slot k in row i of the neighbour list
NI = 3


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _block_law(n, w, wall, model, use_t, use_r, dt):
    """The contact law (`ftlab.sim._law`) on the n contacts of block w, all
    at once (LLVM vectorises this loop: no branches, only selects).
    Non-touching entries get zero force, torque and history. The flags are
    compile-time constants (one specialisation each): as run-time values
    they cost a quarter of the loop."""
    literally(wall)
    literally(model)
    literally(use_t)
    literally(use_r)
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        dx = w[F_DX * B + c]
        dy = w[F_DY * B + c]
        dz = w[F_DZ * B + c]
        ra = w[F_RA * B + c]
        rb = w[F_RB * B + c]
        if wall:
            r = w[F_RW * B + c]
            delta = ra - r
        else:
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            delta = ra + rb - r
            w[F_RW * B + c] = r
        touch = delta > 0.0
        # masks as 0/1 factors, not conditional expressions: LLVM merges
        # those into one branch with the stores on both sides, which it
        # vectorises as masked stores, microcoded on AMD Zen 3 (the law ran
        # 2.9x slower there, docs/performance.md)
        tm = np.float64(touch)
        dp = max(delta, 0.0)
        rinv = 1.0 / r
        rsqinv = rinv * rinv
        vrx = w[F_VX * B + c]
        vry = w[F_VY * B + c]
        vrz = w[F_VZ * B + c]
        vnnr = vrx * dx + vry * dy + vrz * dz
        fel, kn, cn = normal_spring(model, w[F_KN * B + c], w[F_CN * B + c], w[F_REFF * B + c], dp)
        ccel = normal_force(fel, cn, vnnr, rinv, rsqinv)
        fx = dx * ccel
        fy = dy * ccel
        fz = dz * ccel
        ti1 = 0.0
        ti2 = 0.0
        ti3 = 0.0
        tj1 = 0.0
        tj2 = 0.0
        tj3 = 0.0
        if use_t:
            mu = w[F_MU * B + c]
            la, lb = lever_arms(wall, ra, rb, r, delta)
            vt1, vt2, vt3 = slip_velocity(
                vrx, vry, vrz, dx, dy, dz, vnnr, rsqinv, rinv, la, lb, w[F_WIX * B + c],
                w[F_WIY * B + c], w[F_WIZ * B + c], w[F_WJX * B + c], w[F_WJY * B + c],
                w[F_WJZ * B + c])
            o0 = w[F_S0 * B + c]
            o1 = w[F_S1 * B + c]
            o2 = w[F_S2 * B + c]
            s0, s1, s2 = shear_step(o0, o1, o2, vt1, vt2, vt3, dt, dx, dy, dz, rsqinv)
            kt = w[F_KT * B + c] * kn
            fs1, fs2, fs3 = tangential_force(kt, w[F_GT * B + c] * cn, s0, s1, s2, vt1, vt2, vt3)
            fn = mu * abs(ccel * r)
            w[F_FNM * B + c] = fn
            on = mu > 0.0
            # sliding is decided here and the force cut back after this
            # loop (`_block_coulomb`): no sqrt or division for the contacts
            # that stick
            w[F_SL * B + c] = np.float64(sliding(fs1, fs2, fs3, fn) & on & touch)
            mon = np.float64(on)
            fs1 = fs1 * mon
            fs2 = fs2 * mon
            fs3 = fs3 * mon
            w[F_FT1 * B + c] = fs1
            w[F_FT2 * B + c] = fs2
            w[F_FT3 * B + c] = fs3
            w[F_KTE * B + c] = kt
            # mu = 0 for this pair: the history is carried unchanged
            moff = 1.0 - mon
            s0 = s0 * mon + o0 * moff
            s1 = s1 * mon + o1 * moff
            s2 = s2 * mon + o2 * moff
            w[F_S0 * B + c] = s0 * tm
            w[F_S1 * B + c] = s1 * tm
            w[F_S2 * B + c] = s2 * tm
            fx += fs1
            fy += fs2
            fz += fs3
            tor1, tor2, tor3 = contact_torque(dx, dy, dz, fs1, fs2, fs3, rinv)
            ti1 = -la * tor1
            ti2 = -la * tor2
            ti3 = -la * tor3
            tj1 = -lb * tor1
            tj2 = -lb * tor2
            tj3 = -lb * tor3
        if use_r:
            m1, m2, m3 = rolling_torque(w[F_MUR * B + c], w[F_REFF * B + c], fel,
                                        w[F_WIX * B + c] - w[F_WJX * B + c],
                                        w[F_WIY * B + c] - w[F_WJY * B + c],
                                        w[F_WIZ * B + c] - w[F_WJZ * B + c])
            ti1 -= m1
            ti2 -= m2
            ti3 -= m3
            tj1 += m1
            tj2 += m2
            tj3 += m3
        w[F_FX * B + c] = fx * tm
        w[F_FY * B + c] = fy * tm
        w[F_FZ * B + c] = fz * tm
        w[F_TI1 * B + c] = ti1 * tm
        w[F_TI2 * B + c] = ti2 * tm
        w[F_TI3 * B + c] = ti3 * tm
        w[F_TJ1 * B + c] = tj1 * tm
        w[F_TJ2 * B + c] = tj2 * tm
        w[F_TJ3 * B + c] = tj3 * tm
        dl = dp + w[F_DLX * B + c]
        w[F_DL * B + c] = dl * tm
        w[F_DOV * B + c] = dl * w[F_OVD * B + c] * tm


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _block_coulomb(n, w, wall):
    """The Coulomb limit (`ftlab.sim._law.coulomb_ratio`) on the sliding
    contacts of block w: the tangential force, its torques and the history
    cut back to mu |F_n|."""
    literally(wall)
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        if w[F_SL * B + c] == 0.0:
            continue
        ft1 = w[F_FT1 * B + c]
        ft2 = w[F_FT2 * B + c]
        ft3 = w[F_FT3 * B + c]
        s0 = w[F_S0 * B + c]
        s1 = w[F_S1 * B + c]
        s2 = w[F_S2 * B + c]
        ratio, g = coulomb_ratio(ft1, ft2, ft3, w[F_FNM * B + c], s0, s1, s2, w[F_KTE * B + c])
        w[F_S0 * B + c] = s0 + g * ft1
        w[F_S1 * B + c] = s1 + g * ft2
        w[F_S2 * B + c] = s2 + g * ft3
        w[F_FX * B + c] = w[F_FX * B + c] - ft1 + ratio * ft1
        w[F_FY * B + c] = w[F_FY * B + c] - ft2 + ratio * ft2
        w[F_FZ * B + c] = w[F_FZ * B + c] - ft3 + ratio * ft3
        r = w[F_RW * B + c]
        ra = w[F_RA * B + c]
        rb = w[F_RB * B + c]
        la, lb = lever_arms(wall, ra, rb, r, ra + rb - r)
        # the torques had -l (n x F_t) of the uncut force: take off the part cut
        tor1, tor2, tor3 = contact_torque(w[F_DX * B + c], w[F_DY * B + c], w[F_DZ * B + c],
                                          ft1, ft2, ft3, (1.0 - ratio) * (1.0 / r))
        w[F_TI1 * B + c] += la * tor1
        w[F_TI2 * B + c] += la * tor2
        w[F_TI3 * B + c] += la * tor3
        w[F_TJ1 * B + c] += lb * tor1
        w[F_TJ2 * B + c] += lb * tor2
        w[F_TJ3 * B + c] += lb * tor3


@njit(cache=True, error_model="numpy")
def _constants(w, c, tab, ra, rb, meff, model):
    """Per-contact constants of slot c from the kind table row ``tab``
    (`ftlab.sim.params.P_*`; set when the inner list is drawn)."""
    B = BLK
    kn_ = tab[P_KN]
    w[F_RA * B + c] = ra
    w[F_RB * B + c] = rb
    w[F_KN * B + c] = kn_
    w[F_CN * B + c] = damping_constant(model, tab[P_ZETA], kn_, meff)
    w[F_KT * B + c] = tab[P_KT]
    w[F_GT * B + c] = tab[P_GT]
    w[F_MU * B + c] = tab[P_MU]
    w[F_MUR * B + c] = tab[P_MUR]
    dmin = 2.0 * min(ra, rb) if rb > 0.0 else 2.0 * ra
    w[F_OVD * B + c] = tab[P_OVINV] / dmin
    w[F_REFF * B + c] = ra * rb / (ra + rb) if rb > 0.0 else ra


@njit(cache=True, error_model="numpy")
def _put(pw, pi_, q, i, j, k, s0, s1, s2):
    """Slot q of the blocks: its indices and its history."""
    B = BLK
    b = q // B
    c = q % B
    pw[b, F_S0 * B + c] = s0
    pw[b, F_S1 * B + c] = s1
    pw[b, F_S2 * B + c] = s2
    pi_[b, I_I * B + c] = i
    pi_[b, I_J * B + c] = j
    pi_[b, I_K * B + c] = k


@njit(cache=True, error_model="numpy")
def build_inner(pos, radius, mass, kind, nbr, nn, shear, whist, ptab, wtab, model, use_t,
                inner_skin, box, periodic, planes, cyl_r, pw, pi_, ww, wi):
    """Draw the inner contact list from the neighbour list (and the walls).

    pw/pi_: pair blocks (nb, NPF*BLK) / (nb, NI*BLK), slot q in block q // BLK
    at entry q % BLK, in row order; ww/wi: the wall blocks. Entries left out
    do not touch: their histories are zeroed, as the force pass would.
    Returns (pairs, walls) needed: when a count exceeds the blocks given,
    nothing usable is written and the caller must grow the blocks to the
    counts and call again."""
    N = pos.shape[0]
    B = BLK
    NW = planes.shape[0] + (1 if cyl_r > 0.0 else 0)
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    capp = pw.shape[0] * B
    capw = ww.shape[0] * B
    q = 0
    qw = 0
    for i in range(N):
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        ri = radius[i]
        ki = kind[i]
        for k in range(nn[i]):
            j = nbr[i, k]
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            dz = zi - pos[j, 2]
            if anyper:
                dx, dy, dz = min_image(dx, dy, dz, box, periodic)
            cut = ri + radius[j] + inner_skin
            if dx * dx + dy * dy + dz * dz >= cut * cut:
                if use_t:
                    shear[i, k, :] = 0.0
                continue
            if q < capp:
                mi = mass[i]
                mj = mass[j]
                _constants(pw[q // B], q % B, ptab[ki, kind[j]], ri, radius[j], mi * mj / (mi + mj),
                           model)
                _put(pw, pi_, q, i, j, k, shear[i, k, 0], shear[i, k, 1], shear[i, k, 2])
            q += 1
        for p in range(NW):
            # (its 'clearly inside' shortcut answers h = ri + inner_skin)
            h, ux, uy, uz = wall_gap(p, xi, yi, zi, ri + inner_skin, planes, cyl_r)
            if h >= ri + inner_skin:
                if use_t:
                    whist[i, p, :] = 0.0
                continue
            if qw < capw:
                _constants(ww[qw // B], qw % B, wtab[ki], ri, 0.0, mass[i], model)
                _put(ww, wi, qw, i, p, 0, whist[i, p, 0], whist[i, p, 1], whist[i, p, 2])
            qw += 1
    return q, qw


@njit(cache=True, error_model="numpy")
def write_back(npair, nwall, pw, pi_, ww, wi, shear, whist):
    """Histories from the blocks back into the neighbour-list slots."""
    B = BLK
    for s in range(npair):
        b = s // B
        c = s % B
        i = pi_[b, I_I * B + c]
        k = pi_[b, I_K * B + c]
        shear[i, k, 0] = pw[b, F_S0 * B + c]
        shear[i, k, 1] = pw[b, F_S1 * B + c]
        shear[i, k, 2] = pw[b, F_S2 * B + c]
    for s in range(nwall):
        b = s // B
        c = s % B
        i = wi[b, I_I * B + c]
        p = wi[b, I_J * B + c]
        whist[i, p, 0] = ww[b, F_S0 * B + c]
        whist[i, p, 1] = ww[b, F_S1 * B + c]
        whist[i, p, 2] = ww[b, F_S2 * B + c]


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _gather_pairs(n, w, iw, pos, vel, omega, spin, anyper, box, periodic):
    """Copy the particle data of the block's pairs into it."""
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        i = np.uint64(iw[I_I * B + c])
        j = np.uint64(iw[I_J * B + c])
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2]
        if anyper:
            dx, dy, dz = min_image(dx, dy, dz, box, periodic)
        w[F_DX * B + c] = dx
        w[F_DY * B + c] = dy
        w[F_DZ * B + c] = dz
        w[F_VX * B + c] = vel[i, 0] - vel[j, 0]
        w[F_VY * B + c] = vel[i, 1] - vel[j, 1]
        w[F_VZ * B + c] = vel[i, 2] - vel[j, 2]
        w[F_DLX * B + c] = 0.0
        if spin:
            w[F_WIX * B + c] = omega[i, 0]
            w[F_WIY * B + c] = omega[i, 1]
            w[F_WIZ * B + c] = omega[i, 2]
            w[F_WJX * B + c] = omega[j, 0]
            w[F_WJY * B + c] = omega[j, 1]
            w[F_WJZ * B + c] = omega[j, 2]


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _gather_walls(n, w, iw, pos, vel, omega, spin, planes, cyl_r):
    """The wall distance and normal and the particle data of the block's wall contacts."""
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        i = np.uint64(iw[I_I * B + c])
        radi = w[F_RA * B + c]
        h, ux, uy, uz = wall_gap(iw[I_J * B + c], pos[i, 0], pos[i, 1], pos[i, 2], radi, planes,
                                  cyl_r)
        hh = max(h, 1e-3 * radi)
        w[F_RW * B + c] = hh
        w[F_DLX * B + c] = hh - h
        w[F_DX * B + c] = ux * hh
        w[F_DY * B + c] = uy * hh
        w[F_DZ * B + c] = uz * hh
        w[F_VX * B + c] = vel[i, 0]
        w[F_VY * B + c] = vel[i, 1]
        w[F_VZ * B + c] = vel[i, 2]
        if spin:
            w[F_WIX * B + c] = omega[i, 0]
            w[F_WIY * B + c] = omega[i, 1]
            w[F_WIZ * B + c] = omega[i, 2]
            w[F_WJX * B + c] = 0.0
            w[F_WJY * B + c] = 0.0
            w[F_WJZ * B + c] = 0.0


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _load(n, w, pb):
    """The kept fields of a contact-list block into the work block."""
    B = BLK
    for f in range(NPF):
        o = np.uint64(f * B)
        for c_ in range(n):
            c = np.uint64(c_)
            w[o + c] = pb[o + c]


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _store_history(n, w, pb):
    """The updated shear histories back into the contact-list block."""
    B = BLK
    for f in range(F_S0, F_S2 + 1):
        o = np.uint64(f * B)
        for c_ in range(n):
            c = np.uint64(c_)
            pb[o + c] = w[o + c]


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _scatter(n, w, iw, fb, tb, wall, spin, omx, rlo, rhi):
    """Add the block's forces and torques into the thread's buffers (the
    zeros of the entries that do not touch too: cheaper than a branch on
    them); returns the running maximum overlap ratio and the range of rows
    written so far, [rlo, rhi)."""
    literally(wall)
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        i_ = iw[I_I * B + c]
        rlo = min(rlo, i_)
        rhi = max(rhi, i_ + 1)
        i = np.uint64(i_)
        fx = w[F_FX * B + c]
        fy = w[F_FY * B + c]
        fz = w[F_FZ * B + c]
        fb[i, 0] += fx
        fb[i, 1] += fy
        fb[i, 2] += fz
        if spin:
            tb[i, 0] += w[F_TI1 * B + c]
            tb[i, 1] += w[F_TI2 * B + c]
            tb[i, 2] += w[F_TI3 * B + c]
        if not wall:
            j_ = iw[I_J * B + c]
            rlo = min(rlo, j_)
            rhi = max(rhi, j_ + 1)
            j = np.uint64(j_)
            fb[j, 0] -= fx
            fb[j, 1] -= fy
            fb[j, 2] -= fz
            if spin:
                tb[j, 0] += w[F_TJ1 * B + c]
                tb[j, 1] += w[F_TJ2 * B + c]
                tb[j, 2] += w[F_TJ3 * B + c]
        omx = max(omx, w[F_DOV * B + c])
    return omx, rlo, rhi


@njit(cache=True, error_model="numpy", fastmath=FAST)
def _energy(n, w, model):
    """Elastic energy of the block's contacts (J)."""
    B = BLK
    en = 0.0
    for c_ in range(n):
        c = np.uint64(c_)
        en += spring_energy(model, w[F_KN * B + c], w[F_REFF * B + c], w[F_DL * B + c])
    return en


@njit(cache=True, parallel=True, error_model="numpy", fastmath=FAST)
def contact_pass(model, use_t, use_r, want_energy, dt, npair, nwall, pw, pi_, ww, wi, pos, vel,
                 omega, planes, cyl_r, box, periodic, bij, bk, br0, bchunk, fbuf, tbuf, rows, ovmax,
                 energy):
    """Forces of every inner-list contact (and bond) at the current state,
    added into thread t's buffers fbuf[t], tbuf[t] (zero on entry); rows[t]:
    the rows it wrote, [rows[t, 0], rows[t, 1]). Thread t takes a
    contiguous share of the pair blocks and of the wall blocks (the blocks
    are in row order, so it writes mostly its own rows); ovmax[t] keeps its
    running maximum overlap ratio, energy[t] its elastic energy (when
    want_energy). The histories in the blocks advance by dt; dt = 0: the
    forces of the state as it is, histories untouched (the force setup and
    `Engine.elastic_energy`). Per block: gather, law, Coulomb limit,
    scatter, each its own loop.

    model, use_t and use_r are compile-time constants (`numba.literally`):
    call it through `force_pass`, which passes them as constants. (Called
    from Python, a function that asks for literals re-runs type inference
    at every call: 2x the cost of a settled-pile step when `advance` did.)"""
    literally(model)
    literally(use_t)
    literally(use_r)
    T = fbuf.shape[0]
    B = BLK
    nbp = (npair + B - 1) // B
    nbw = (nwall + B - 1) // B
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    spin = use_t or use_r
    update = dt != 0.0
    for t in prange(T):
        fb = fbuf[t]
        tb = tbuf[t]
        omx = ovmax[t]
        rlo = fbuf.shape[1]
        rhi = 0
        en = 0.0
        w = np.empty(NF * B)
        for b in range((nbp * t) // T, (nbp * (t + 1)) // T):
            iw = pi_[b]
            n = min(B, npair - b * B)
            _load(n, w, pw[b])
            _gather_pairs(n, w, iw, pos, vel, omega, spin, anyper, box, periodic)
            _block_law(n, w, False, model, use_t, use_r, dt)
            if use_t:
                _block_coulomb(n, w, False)
                if update:
                    _store_history(n, w, pw[b])
            omx, rlo, rhi = _scatter(n, w, iw, fb, tb, False, spin, omx, rlo, rhi)
            if want_energy:
                en += _energy(n, w, model)
        for b in range((nbw * t) // T, (nbw * (t + 1)) // T):
            iw = wi[b]
            n = min(B, nwall - b * B)
            _load(n, w, ww[b])
            _gather_walls(n, w, iw, pos, vel, omega, spin, planes, cyl_r)
            _block_law(n, w, True, model, use_t, use_r, dt)
            if use_t:
                _block_coulomb(n, w, True)
                if update:
                    _store_history(n, w, ww[b])
            omx, rlo, rhi = _scatter(n, w, iw, fb, tb, True, spin, omx, rlo, rhi)
            if want_energy:
                en += _energy(n, w, model)
        # harmonic bonds of this chunk
        for q in range(bchunk[t], bchunk[t + 1]):
            i = bij[q, 0]
            j = bij[q, 1]
            rlo = min(rlo, min(i, j))
            rhi = max(rhi, max(i, j) + 1)
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            if anyper:
                dx, dy, dz = min_image(dx, dy, dz, box, periodic)
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if r > 0.0:
                f, eb = bond_force(bk[q], br0[q], r)
                fb[i, 0] += f * dx
                fb[i, 1] += f * dy
                fb[i, 2] += f * dz
                fb[j, 0] -= f * dx
                fb[j, 1] -= f * dy
                fb[j, 2] -= f * dz
                if want_energy:
                    en += eb
        ovmax[t] = omx
        energy[t] = en
        rows[t, 0] = rlo
        rows[t, 1] = rhi


@njit(cache=True, error_model="numpy")
def force_pass(model, use_t, use_r, want_energy, dt, npair, nwall, inner, parts, walls, bonds, bufs):
    """`contact_pass` on the engine's array groups, with the model flags as
    compile-time constants (one specialisation per combination, all
    compiled with the caller). The groups are unpacked here, outside any
    parallel loop: numba 0.60 loses some writes to arrays taken from a
    namedtuple in a parallel function. want_energy and dt must be run-time
    values (a constant there is typed as a literal: another set of
    specialisations)."""
    pw, pi_, ww, wi = inner.pw, inner.pi, inner.ww, inner.wi
    pos, vel, om = parts.pos, parts.vel, parts.omega
    pl, cyl, box, per = walls.planes, walls.cyl_r, walls.box, walls.periodic
    bij, bk, br0, bch = bonds.ij, bonds.k, bonds.r0, bonds.chunk
    fb, tb, rows, ovm, en = bufs.fbuf, bufs.tbuf, bufs.rows, bufs.ovmax, bufs.energy
    we, n, m = want_energy, npair, nwall
    if model == 0:
        if use_t:
            if use_r:
                contact_pass(0, True, True, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                             box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
            else:
                contact_pass(0, True, False, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                             box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
        elif use_r:
            contact_pass(0, False, True, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                         box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
        else:
            contact_pass(0, False, False, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                         box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
    elif use_t:
        if use_r:
            contact_pass(1, True, True, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                         box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
        else:
            contact_pass(1, True, False, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                         box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
    elif use_r:
        contact_pass(1, False, True, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                     box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
    else:
        contact_pass(1, False, False, we, dt, n, m, pw, pi_, ww, wi, pos, vel, om, pl, cyl,
                     box, per, bij, bk, br0, bch, fb, tb, rows, ovm, en)
