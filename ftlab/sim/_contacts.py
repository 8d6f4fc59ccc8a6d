"""The contact-list force path: numba kernels on plain arrays.

Same physics, integrator and contact law as `ftlab.sim._kernels` (see its
docstring); a different data layout, made for one core's vector units.

Two lists. The half neighbour list of `_kernels` (skin ``skin``, rebuilt from
cell lists) stays the owner of the pairs and their shear histories. From it
an *inner contact list* is drawn: the list entries closer than r_i + r_j +
``inner_skin`` and the walls closer than r_i + ``inner_skin``. Until some
particle has moved ``inner_skin / 2`` since that draw, nothing outside it
can touch, so the force pass looks at the inner list only. In the settled
bench pile (skin 0.15 d, inner skin 0.01 d) it holds 2.5 pairs per grain,
against 3.7 list entries for 2.0 touching pairs: whether an entry touches
is no longer a coin flip for the branch predictor, and the per-step work is
the contact law itself.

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
4. scatter (scalar) into the thread's force buffer, as `_kernels` does.
The model flags (linear/Hertz, friction, rolling, wall or pair) are
compile-time constants of the law (`numba.literally`): as run-time values
they cost a quarter of it.

The histories live in the blocks while an inner list is in use and are
written back to the neighbour list's slots before any rebuild and at the end
of every ``advance_c`` call, so the rest of the engine sees them where
`_kernels` keeps them. Results depend on the thread count only through the
order in which the force buffers are summed, as in `_kernels`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import literally, njit, prange

from ftlab.sim._kernels import (P_GT, P_KN, P_KT, P_MU, P_MUR, P_OVINV, P_ZETA,
                                _FAST, _min_image, rebuild)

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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _law(n, w, wall, model, use_t, use_r, dt):
    """The contact law on the n contacts of block w, all at once (LLVM
    vectorises this loop: no branches, only selects). Non-touching entries
    get zero force, torque and history. The flags are compile-time
    constants (one specialisation each): as run-time values they cost a
    quarter of the loop."""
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
        kn_ = w[F_KN * B + c]
        if model == 0:
            kn = kn_
            fel = kn * dp
            cn = w[F_CN * B + c]
        else:
            sq = math.sqrt(w[F_REFF * B + c] * dp)
            fel = kn_ * sq * dp
            kn = 1.5 * kn_ * sq
            cn = w[F_CN * B + c] * math.sqrt(sq)
        ccel = fel * rinv - cn * vnnr * rsqinv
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
            wxi = w[F_WIX * B + c]
            wyi = w[F_WIY * B + c]
            wzi = w[F_WIZ * B + c]
            wjx = w[F_WJX * B + c]
            wjy = w[F_WJY * B + c]
            wjz = w[F_WJZ * B + c]
            if wall:
                la = r
                lb = 0.0
            else:
                la = ra - 0.5 * delta
                lb = rb - 0.5 * delta
            vtx = vrx - dx * vnnr * rsqinv
            vty = vry - dy * vnnr * rsqinv
            vtz = vrz - dz * vnnr * rsqinv
            wr1 = (la * wxi + lb * wjx) * rinv
            wr2 = (la * wyi + lb * wjy) * rinv
            wr3 = (la * wzi + lb * wjz) * rinv
            vtr1 = vtx - (dz * wr2 - dy * wr3)
            vtr2 = vty - (dx * wr3 - dz * wr1)
            vtr3 = vtz - (dy * wr1 - dx * wr2)
            o0 = w[F_S0 * B + c]
            o1 = w[F_S1 * B + c]
            o2 = w[F_S2 * B + c]
            s0 = o0 + vtr1 * dt
            s1 = o1 + vtr2 * dt
            s2 = o2 + vtr3 * dt
            rsht = (s0 * dx + s1 * dy + s2 * dz) * rsqinv
            s0 -= rsht * dx
            s1 -= rsht * dy
            s2 -= rsht * dz
            kt = w[F_KT * B + c] * kn
            ct = w[F_GT * B + c] * cn
            fs1 = -(kt * s0 + ct * vtr1)
            fs2 = -(kt * s1 + ct * vtr2)
            fs3 = -(kt * s2 + ct * vtr3)
            fn = mu * abs(ccel * r)
            w[F_FNM * B + c] = fn
            on = mu > 0.0
            # sliding (|F_t| > mu |F_n|) is decided here and the force cut
            # back after this loop (`_coulomb`): no sqrt or division for
            # the contacts that stick
            slide = fs1 * fs1 + fs2 * fs2 + fs3 * fs3 > fn * fn
            w[F_SL * B + c] = np.float64(slide & on & touch)
            mon = np.float64(on)
            fs1 = fs1 * mon
            fs2 = fs2 * mon
            fs3 = fs3 * mon
            w[F_FT1 * B + c] = fs1
            w[F_FT2 * B + c] = fs2
            w[F_FT3 * B + c] = fs3
            w[F_KTE * B + c] = kt
            # mu = 0 for this pair: the history is carried unchanged, as in _kernels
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
            tor1 = rinv * (dy * fs3 - dz * fs2)
            tor2 = rinv * (dz * fs1 - dx * fs3)
            tor3 = rinv * (dx * fs2 - dy * fs1)
            ti1 = -la * tor1
            ti2 = -la * tor2
            ti3 = -la * tor3
            tj1 = -lb * tor1
            tj2 = -lb * tor2
            tj3 = -lb * tor3
        if use_r:
            mur = w[F_MUR * B + c]
            ox = w[F_WIX * B + c] - w[F_WJX * B + c]
            oy = w[F_WIY * B + c] - w[F_WJY * B + c]
            oz = w[F_WIZ * B + c] - w[F_WJZ * B + c]
            om = math.sqrt(ox * ox + oy * oy + oz * oz)
            # om = 0: the spin difference is zero, so is the torque
            mr = mur * w[F_REFF * B + c] * abs(fel) / (om + np.float64(om == 0.0))
            ti1 -= mr * ox
            ti2 -= mr * oy
            ti3 -= mr * oz
            tj1 += mr * ox
            tj2 += mr * oy
            tj3 += mr * oz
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _coulomb(n, w, wall):
    """The Coulomb limit on the sliding contacts of block w: F_t -> ratio F_t
    with ratio = mu |F_n| / |F_t|, the torques likewise, and the history cut
    back to the limit, s -> s + (1 - ratio) F_t / k_t (LAMMPS style; the same
    as _kernels' ratio (s + a v) - a v). With no history to cut (s = 0 or
    k_t = 0) the tangential force is zero."""
    literally(wall)
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        if w[F_SL * B + c] == 0.0:
            continue
        ft1 = w[F_FT1 * B + c]
        ft2 = w[F_FT2 * B + c]
        ft3 = w[F_FT3 * B + c]
        dx = w[F_DX * B + c]
        dy = w[F_DY * B + c]
        dz = w[F_DZ * B + c]
        s0 = w[F_S0 * B + c]
        s1 = w[F_S1 * B + c]
        s2 = w[F_S2 * B + c]
        kt = w[F_KTE * B + c]
        fx = w[F_FX * B + c] - ft1
        fy = w[F_FY * B + c] - ft2
        fz = w[F_FZ * B + c] - ft3
        r = w[F_RW * B + c]
        rinv = 1.0 / r
        fn = w[F_FNM * B + c]
        fs = math.sqrt(ft1 * ft1 + ft2 * ft2 + ft3 * ft3)
        if (s0 != 0.0 or s1 != 0.0 or s2 != 0.0) and kt > 0.0:
            ratio = fn / fs
            g = (1.0 - ratio) / kt
            w[F_S0 * B + c] = s0 + g * ft1
            w[F_S1 * B + c] = s1 + g * ft2
            w[F_S2 * B + c] = s2 + g * ft3
        else:
            ratio = 0.0
        q = 1.0 - ratio
        w[F_FX * B + c] = fx + ratio * ft1
        w[F_FY * B + c] = fy + ratio * ft2
        w[F_FZ * B + c] = fz + ratio * ft3
        if wall:
            la = r
            lb = 0.0
        else:
            delta = w[F_RA * B + c] + w[F_RB * B + c] - r
            la = w[F_RA * B + c] - 0.5 * delta
            lb = w[F_RB * B + c] - 0.5 * delta
        tor1 = q * rinv * (dy * ft3 - dz * ft2)
        tor2 = q * rinv * (dz * ft1 - dx * ft3)
        tor3 = q * rinv * (dx * ft2 - dy * ft1)
        # the torques had -l tor of the uncut force: take off the part cut
        w[F_TI1 * B + c] += la * tor1
        w[F_TI2 * B + c] += la * tor2
        w[F_TI3 * B + c] += la * tor3
        w[F_TJ1 * B + c] += lb * tor1
        w[F_TJ2 * B + c] += lb * tor2
        w[F_TJ3 * B + c] += lb * tor3



@njit(cache=True, error_model="numpy")
def _constants(w, iw, c, kn_, zeta, ktr, gtr, mu, mur, ovinv, ra, rb, meff, model):
    """Per-contact constants of slot c (set when the inner list is drawn)."""
    B = BLK
    w[F_RA * B + c] = ra
    w[F_RB * B + c] = rb
    w[F_KN * B + c] = kn_
    if model == 0:
        w[F_CN * B + c] = 2.0 * zeta * math.sqrt(kn_ * meff)
    else:
        # c_n = 2 sqrt(5/6) zeta sqrt(1.5 K_h sqrt(R* delta) m*)
        w[F_CN * B + c] = 1.8257418583505538 * zeta * math.sqrt(1.5 * kn_ * meff)
    w[F_KT * B + c] = ktr
    w[F_GT * B + c] = gtr
    w[F_MU * B + c] = mu
    w[F_MUR * B + c] = mur
    dmin = 2.0 * min(ra, rb) if rb > 0.0 else 2.0 * ra
    w[F_OVD * B + c] = ovinv / dmin
    w[F_REFF * B + c] = ra * rb / (ra + rb) if rb > 0.0 else ra


@njit(cache=True, error_model="numpy")
def _wall_gap(p, xi, yi, zi, radi, planes, cyl_r):
    """Distance h from a particle centre to wall p and the wall's inward normal."""
    P = planes.shape[0]
    if p < P:
        return (planes[p, 0] * xi + planes[p, 1] * yi + planes[p, 2] * zi - planes[p, 3],
                planes[p, 0], planes[p, 1], planes[p, 2])
    rho2 = xi * xi + yi * yi
    hin = cyl_r - radi
    if hin > 0.0 and rho2 < hin * hin:
        return radi, 1.0, 0.0, 0.0          # clearly inside: no sqrt
    rho = math.sqrt(rho2)
    if rho > 0.0:
        return cyl_r - rho, -xi / rho, -yi / rho, 0.0
    return cyl_r - rho, 1.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def build_inner(pos, radius, mass, kind, nbr, nn, shear, whist, ptab, wtab, model, use_t,
                inner_skin, box, periodic, planes, cyl_r, pw, pi_, ww, wi):
    """Draw the inner contact list from the neighbour list (and the walls).

    pw/pi_: pair blocks (nb, NF*BLK) / (nb, NI*BLK), slot q in block q // BLK
    at entry q % BLK, in row order; ww/wi: the wall blocks. Entries left out
    do not touch: their histories are zeroed, as the force pass would.
    Returns (pairs, walls, pairs needed, walls needed): when a count exceeds
    the blocks given, nothing usable is written and the caller must grow
    the arrays to the needed counts and call again."""
    N = pos.shape[0]
    B = BLK
    P = planes.shape[0]
    NW = P + (1 if cyl_r > 0.0 else 0)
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
                dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
            cut = ri + radius[j] + inner_skin
            if dx * dx + dy * dy + dz * dz >= cut * cut:
                if use_t:
                    shear[i, k, 0] = 0.0
                    shear[i, k, 1] = 0.0
                    shear[i, k, 2] = 0.0
                continue
            if q < capp:
                b = q // B
                c = q % B
                w = pw[b]
                iw = pi_[b]
                kj = kind[j]
                mi = mass[i]
                mj = mass[j]
                _constants(w, iw, c, ptab[ki, kj, P_KN], ptab[ki, kj, P_ZETA], ptab[ki, kj, P_KT],
                           ptab[ki, kj, P_GT], ptab[ki, kj, P_MU], ptab[ki, kj, P_MUR],
                           ptab[ki, kj, P_OVINV], ri, radius[j], mi * mj / (mi + mj), model)
                w[F_S0 * B + c] = shear[i, k, 0]
                w[F_S1 * B + c] = shear[i, k, 1]
                w[F_S2 * B + c] = shear[i, k, 2]
                iw[I_I * B + c] = i
                iw[I_J * B + c] = j
                iw[I_K * B + c] = k
            q += 1
        for p in range(NW):
            # (its 'clearly inside' shortcut answers h = ri + inner_skin)
            h, ux, uy, uz = _wall_gap(p, xi, yi, zi, ri + inner_skin, planes, cyl_r)
            if h >= ri + inner_skin:
                if use_t:
                    whist[i, p, 0] = 0.0
                    whist[i, p, 1] = 0.0
                    whist[i, p, 2] = 0.0
                continue
            if qw < capw:
                b = qw // B
                c = qw % B
                w = ww[b]
                iw = wi[b]
                _constants(w, iw, c, wtab[ki, P_KN], wtab[ki, P_ZETA], wtab[ki, P_KT],
                           wtab[ki, P_GT], wtab[ki, P_MU], wtab[ki, P_MUR], wtab[ki, P_OVINV],
                           ri, 0.0, mass[i], model)
                w[F_S0 * B + c] = whist[i, p, 0]
                w[F_S1 * B + c] = whist[i, p, 1]
                w[F_S2 * B + c] = whist[i, p, 2]
                iw[I_I * B + c] = i
                iw[I_J * B + c] = p
                iw[I_K * B + c] = 0
            qw += 1
    return q, qw, q, qw


@njit(cache=True, error_model="numpy")
def touching_share(pos, radius, nbr, nn, inner_skin, box, periodic):
    """(touching pairs, inner-list pairs) of the neighbour list now: the
    engine's choice between the two force paths."""
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    touch = 0
    inner = 0
    for i in range(pos.shape[0]):
        for k in range(nn[i]):
            j = nbr[i, k]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            if anyper:
                dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
            rsq = dx * dx + dy * dy + dz * dz
            rs = radius[i] + radius[j]
            if rsq < (rs + inner_skin) ** 2:
                inner += 1
                if rsq < rs * rs:
                    touch += 1
    return touch, inner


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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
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
            dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _gather_walls(n, w, iw, pos, vel, omega, spin, planes, cyl_r):
    """The wall distance and normal and the particle data of the block's wall contacts."""
    B = BLK
    for c_ in range(n):
        c = np.uint64(c_)
        i = np.uint64(iw[I_I * B + c])
        radi = w[F_RA * B + c]
        h, ux, uy, uz = _wall_gap(iw[I_J * B + c], pos[i, 0], pos[i, 1], pos[i, 2], radi, planes,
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _load(n, w, pb):
    """The kept fields of a contact-list block into the work block."""
    B = BLK
    for f in range(NPF):
        o = np.uint64(f * B)
        for c_ in range(n):
            c = np.uint64(c_)
            w[o + c] = pb[o + c]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _store_history(n, w, pb):
    """The updated shear histories back into the contact-list block."""
    B = BLK
    for f in range(F_S0, F_S2 + 1):
        o = np.uint64(f * B)
        for c_ in range(n):
            c = np.uint64(c_)
            pb[o + c] = w[o + c]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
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


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _energy(n, w, model):
    """Elastic energy of the block's contacts."""
    B = BLK
    en = 0.0
    for c_ in range(n):
        c = np.uint64(c_)
        dl = w[F_DL * B + c]
        kn_ = w[F_KN * B + c]
        if model == 0:
            en += 0.5 * kn_ * dl * dl
        else:
            en += 0.4 * kn_ * math.sqrt(w[F_REFF * B + c]) * dl * dl * math.sqrt(dl)
    return en


@njit(cache=True, parallel=True, error_model="numpy", fastmath=_FAST)
def contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, model, use_t, use_r, dt, box,
                 periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0, bond_chunk, fbuf, tbuf,
                 rows, ovmax, energy, want_energy):
    """Forces of every inner-list contact (and bond) at the current state,
    added into thread t's buffers fbuf[t], tbuf[t] (zero on entry); rows[t]:
    the rows it wrote, [rows[t, 0], rows[t, 1]). Thread t
    takes a contiguous share of the pair blocks and of the wall blocks (the
    blocks are in row order, so it writes mostly its own rows); ovmax[t]
    keeps its running maximum overlap ratio, energy[t] its elastic energy
    (when want_energy). Per block: gather, law, Coulomb limit, scatter, each
    its own loop."""
    literally(model)
    literally(use_t)
    literally(use_r)
    T = fbuf.shape[0]
    B = BLK
    nbp = (npair + B - 1) // B
    nbw = (nwall + B - 1) // B
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    spin = use_t or use_r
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
            _law(n, w, False, model, use_t, use_r, dt)
            if use_t:
                _coulomb(n, w, False)
                _store_history(n, w, pw[b])
            omx, rlo, rhi = _scatter(n, w, iw, fb, tb, False, spin, omx, rlo, rhi)
            if want_energy:
                en += _energy(n, w, model)
        for b in range((nbw * t) // T, (nbw * (t + 1)) // T):
            iw = wi[b]
            n = min(B, nwall - b * B)
            _load(n, w, ww[b])
            _gather_walls(n, w, iw, pos, vel, omega, spin, planes, cyl_r)
            _law(n, w, True, model, use_t, use_r, dt)
            if use_t:
                _coulomb(n, w, True)
                _store_history(n, w, ww[b])
            omx, rlo, rhi = _scatter(n, w, iw, fb, tb, True, spin, omx, rlo, rhi)
            if want_energy:
                en += _energy(n, w, model)
        # harmonic bonds of this chunk
        for q in range(bond_chunk[t], bond_chunk[t + 1]):
            i = bonds_ij[q, 0]
            j = bonds_ij[q, 1]
            rlo = min(rlo, min(i, j))
            rhi = max(rhi, max(i, j) + 1)
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            if anyper:
                dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if r > 0.0:
                ext = r - bonds_r0[q]
                f = -bonds_k[q] * ext / r
                fb[i, 0] += f * dx
                fb[i, 1] += f * dy
                fb[i, 2] += f * dz
                fb[j, 0] -= f * dx
                fb[j, 1] -= f * dy
                fb[j, 2] -= f * dz
                if want_energy:
                    en += 0.5 * bonds_k[q] * ext * ext
        ovmax[t] = omx
        energy[t] = en
        rows[t, 0] = rlo
        rows[t, 1] = rhi


@njit(cache=True, error_model="numpy")
def _pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, model, use_t, use_r, dt, box, periodic,
          planes, cyl_r, bonds_ij, bonds_k, bonds_r0, bond_chunk, fbuf, tbuf, rows, ovmax,
          energy, want_energy):
    """`contact_pass` with the model flags as compile-time constants."""
    if model == 0:
        if use_t:
            if use_r:
                contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 0, True, True, dt,
                             box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                             bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
            else:
                contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 0, True, False, dt,
                             box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                             bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
        elif use_r:
            contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 0, False, True, dt,
                         box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                         bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
        else:
            contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 0, False, False, dt,
                         box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                         bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
    elif use_t:
        if use_r:
            contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 1, True, True, dt,
                         box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                         bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
        else:
            contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 1, True, False, dt,
                         box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                         bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
    elif use_r:
        contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 1, False, True, dt,
                     box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                     bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)
    else:
        contact_pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, 1, False, False, dt,
                     box, periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0,
                     bond_chunk, fbuf, tbuf, rows, ovmax, energy, want_energy)


@njit(cache=True, parallel=True, error_model="numpy")
def kick_drift_c(first, drift, dt, pos, vel, omega, force, torque, fbuf, tbuf, rows, inv_mass,
                 inv_inertia, mass, inertia, kind, gkind, drag, use_drag, disp, disp_in, box,
                 periodic, chunk_b, dmax, dmax_in):
    """`_kernels.kick_drift` for the contact pass, which leaves out the body
    forces: unless ``first``, gravity and drag into force/torque, the force
    buffers added in and zeroed, and the previous step's kick finished.
    Buffer b is read only over the rows the pass wrote, rows[b, 0] to
    rows[b, 1]: with the rows in cell order each thread's buffer covers
    about its own chunk, so no thread reads (or pulls over) the whole of
    the others'. The sum is in buffer order, as in `_kernels`. If
    ``drift``: start this step's kick and drift; dmax[t] / dmax_in[t]: the
    largest squared displacement in chunk t since the last neighbour-list
    / inner-list build."""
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
                force[i, 0] = mi * gkind[ki, 0]
                force[i, 1] = mi * gkind[ki, 1]
                force[i, 2] = mi * gkind[ki, 2]
                torque[i, 0] = 0.0
                torque[i, 1] = 0.0
                torque[i, 2] = 0.0
                if use_drag:
                    cd = drag[i]
                    if cd != 0.0:
                        for c_ in range(3):
                            c = np.uint64(c_)
                            force[i, c] -= cd * mi * vel[i, c]
                            torque[i, c] -= cd * inertia[i] * omega[i, c]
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
            if not drift:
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


@njit(cache=True, error_model="numpy")
def advance_c(nsteps, first, pending, dt, skin, inner_skin, pos, vel, omega, radius, mass,
              inertia, inv_mass, inv_inertia, kind, cmask, nbr, nn, shear, chunk_a, chunk_b,
              ptab, wtab, model, use_t, use_r, box, periodic, planes, cyl_r, whist, gkind, drag,
              use_drag, bonds_ij, bonds_k, bonds_r0, force, torque, disp, disp_in, dmax,
              dmax_in, ovmax, energy, scal, rbuild, counters, pw, pi_, ww, wi, fbuf, tbuf, rows,
              bond_chunk):
    """`_kernels.advance` on the inner contact list. Returns (steps done,
    code): 0 all done; 1 the neighbour list needs counters[2] slots per row;
    2 overlap beyond the limit; 3 the inner list needs counters[3] pair and
    counters[4] wall slots. Codes 1 and 3: grow, call again with pending=True.
    The histories are in the neighbour-list slots on return."""
    s = 0
    code = 0
    npair = 0
    nwall = 0
    built = False
    while s < nsteps:
        if not pending:
            f0 = first and s == 0
            kick_drift_c(f0, True, dt, pos, vel, omega, force, torque, fbuf, tbuf, rows,
                         inv_mass, inv_inertia, mass, inertia, kind, gkind, drag, use_drag, disp, disp_in,
                         box, periodic, chunk_b, dmax, dmax_in)
        pending = False
        outer = 2.0 * math.sqrt(dmax.max()) + 2.0 * scal[0] > skin
        if outer or not built or 2.0 * math.sqrt(dmax_in.max()) > inner_skin:
            if built and use_t:
                write_back(npair, nwall, pw, pi_, ww, wi, shear, whist)
            built = False
            if outer:
                need = rebuild(pos, radius, kind, cmask, skin, periodic, box, nbr, nn, shear,
                               use_t, chunk_a, chunk_b, disp, scal, rbuild)
                if need > nbr.shape[1]:
                    counters[2] = need
                    return s, 1
                counters[0] += 1
                dmax[:] = 0.0
            npair, nwall, needp, needw = build_inner(
                pos, radius, mass, kind, nbr, nn, shear, whist, ptab, wtab, model, use_t,
                inner_skin, box, periodic, planes, cyl_r, pw, pi_, ww, wi)
            if needp > pw.shape[0] * BLK or needw > ww.shape[0] * BLK:
                counters[3] = needp
                counters[4] = needw
                return s, 3
            built = True
            counters[1] += 1
            disp_in[:] = 0.0
            dmax_in[:] = 0.0
        last = s == nsteps - 1
        _pass(npair, nwall, pw, pi_, ww, wi, pos, vel, omega, model, use_t, use_r, dt, box,
              periodic, planes, cyl_r, bonds_ij, bonds_k, bonds_r0, bond_chunk, fbuf, tbuf, rows,
              ovmax, energy, last)
        s += 1
        if ovmax.max() > 1.0:
            code = 2
            break
    # finish the last step: its forces into force/torque, the second half kick
    if built:
        kick_drift_c(False, False, dt, pos, vel, omega, force, torque, fbuf, tbuf, rows,
                     inv_mass, inv_inertia, mass, inertia, kind, gkind, drag, use_drag, disp, disp_in,
                     box, periodic, chunk_b, dmax, dmax_in)
    if built and use_t:
        write_back(npair, nwall, pw, pi_, ww, wi, shear, whist)
    return s, code
