"""numba kernels of the DEM engine: plain functions on arrays.

Nothing here knows files, units or configs; `ftlab.sim.engine` validates,
allocates and raises. All arrays are float64 / int64, C-contiguous.

Scheme (identical to LAMMPS ``fix nve/sphere`` + ``pair gran/hooke/history``):
velocity Verlet, forces evaluated with the half-step velocities,

    v(n+1/2) = v(n) + dt/2 a(n);  x(n+1) = x(n) + dt v(n+1/2)
    F(n+1)   = F(x(n+1), v(n+1/2), w(n+1/2))
    v(n+1)   = v(n+1/2) + dt/2 a(n+1)

Indices used on the hot paths are cast to unsigned (``np.uint64``): numba
then emits no negative-index wraparound code for each array access, which
made a settled-pile step 13 % cheaper (the pass is instruction-bound).

Parallelism: every parallel loop runs over ``T`` static chunks (``prange(T)``),
chunk ``t`` writing only its own rows or its own force buffer ``fbuf[t]``, so
there are no data races and the summation order is fixed: the same input and
the same ``T`` give bit-identical output whatever the thread scheduling.
Pairs come from a half neighbour list (j > i, stored in row i); both sides of
a pair are accumulated into the buffer of the chunk that owns row i.

Contact law of one pair (LAMMPS conventions: del = x_i - x_j, n = del/r):

    F_n = k_n delta - c_n v_n                   (linear), or
    F_n = K_h sqrt(R* delta) delta - c_n v_n    (Hertz, K_h = 4/3 E*)
    c_n = 2 zeta sqrt(k_n m*),  zeta = -ln e / sqrt(pi^2 + ln^2 e)        (linear: exact e)
    c_n = 2 sqrt(5/6) zeta sqrt(S_n m*), S_n = 1.5 K_h sqrt(R* delta)      (Hertz, the
          LIGGGHTS/EDEM Hertz-Mindlin damping: e nearly independent of speed)
    s  += v_t,rel dt, projected on the tangent plane every step
    F_t = -(k_t s + c_t v_t,rel), |F_t| <= mu |F_n| (s rescaled, LAMMPS style)
    M_roll = -mu_r R* |F_n,el| w_rel/|w_rel|     (constant-torque model A)

Lever arms: the contact point is the middle of the overlap (l_i = r_i -
delta/2), where LAMMPS uses r_i; the difference is O(delta/d) ~ 1e-4 in a
pile, and it makes angular momentum conserved to round-off.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# LLVM may fuse a*b+c into one FMA (more accurate, not bit-identical to the
# unfused form), use reciprocals and ignore the sign of zero in the force
# pass: -13 % per particle-step. NaN and inf keep their IEEE meaning (no
# 'nnan'/'ninf'), so a blown-up run is still caught.
_FAST = {"contract", "arcp", "nsz"}

# indices into the per-kind-pair table ``ptab[ki, kj, :]``
P_KN = 0        # normal stiffness: N/m (linear) or K_h = 4/3 E* in Pa (Hertz)
P_ZETA = 1      # damping ratio from restitution
P_KT = 2        # kt/kn
P_GT = 3        # c_t / c_n
P_MU = 4        # sliding friction
P_MUR = 5       # rolling friction
P_OVINV = 6     # 1 / (allowed overlap as a fraction of the smaller diameter); 0 = unchecked
NPTAB = 7

# wall table ``wtab[kind, :]`` uses the same slots


@njit(cache=True, error_model="numpy")
def _min_image(dx, dy, dz, box, periodic):
    """The separation on periodic axes folded into [-L/2, L/2]."""
    if periodic[0] != 0:
        dx -= box[0] * np.rint(dx / box[0])
    if periodic[1] != 0:
        dy -= box[1] * np.rint(dy / box[1])
    if periodic[2] != 0:
        dz -= box[2] * np.rint(dz / box[2])
    return dx, dy, dz


@njit(cache=True, parallel=True, error_model="numpy", fastmath=_FAST)
def pair_and_body_forces(pos, vel, omega, radius, mass, inertia, kind, nbr, nn, shear, chunk_a,
                         ptab, wtab, model, use_t, use_r, update, dt,
                         box, periodic, planes, cyl_r, whist,
                         gkind, drag, use_drag, bonds_ij, bonds_k, bonds_r0, bond_chunk,
                         fbuf, tbuf, ovmax, energy, want_energy):
    """Accumulate all forces at the current positions into fbuf[t], tbuf[t].

    Parameters (shapes): pos, vel, omega (N,3); radius, mass (N,); kind (N,)
    int; nbr (N,M) int half list, nn (N,) row lengths; shear (N,M,3) history
    aligned with nbr; chunk_a (T+1,) row ranges; ptab (K,K,7); wtab (K,7);
    box (3,) periodic lengths, periodic (3,) int flags; planes (P,4): unit
    inward normal and offset (n.x >= c inside); cyl_r: cylinder radius about
    the z axis (<= 0: none); whist (N, P+1, 3) wall histories (last slot:
    cylinder); gkind (K,3) gravity per kind; drag (N,) in 1/s; bonds (B,2),
    (B,), (B,), bond_chunk (T+1,); fbuf, tbuf (T,N,3) zeroed on entry;
    ovmax (T,) running max of overlap/allowed; energy (T,) elastic energy
    (only when want_energy).

    Row i's contact candidates are its list pairs k < nn[i] followed by the
    walls (planes, then the cylinder); the contact law is written once, in
    line, for both (a called function costs about a third of the pass: numba
    does not inline it and passes its 30 arguments through memory).
    """
    T = chunk_a.shape[0] - 1
    P = planes.shape[0]
    NW = P + (1 if cyl_r > 0.0 else 0)
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    need_reff = model != 0 or use_r or want_energy
    for t in prange(T):
        fb = fbuf[t]
        tb = tbuf[t]
        omx = ovmax[t]
        en = 0.0
        for i_ in range(chunk_a[t], chunk_a[t + 1]):
            i = np.uint64(i_)
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            radi = radius[i]
            mi = mass[i]
            ki = np.uint64(kind[i])
            vxi = vel[i, 0]
            vyi = vel[i, 1]
            vzi = vel[i, 2]
            wxi = omega[i, 0]
            wyi = omega[i, 1]
            wzi = omega[i, 2]
            fix = 0.0
            fiy = 0.0
            fiz = 0.0
            tix = 0.0
            tiy = 0.0
            tiz = 0.0
            nni = nn[i]
            for k in range(nni + NW):
                p = 0
                # ---- geometry of candidate k: a list pair, or a wall ----
                if k < nni:
                    j = np.uint64(nbr[i, k])
                    dx = xi - pos[j, 0]
                    dy = yi - pos[j, 1]
                    dz = zi - pos[j, 2]
                    if anyper:
                        dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
                    rsq = dx * dx + dy * dy + dz * dz
                    radj = radius[j]
                    radsum = radi + radj
                    if rsq >= radsum * radsum:
                        if use_t and update:
                            shear[i, k, 0] = 0.0
                            shear[i, k, 1] = 0.0
                            shear[i, k, 2] = 0.0
                        continue
                    r = math.sqrt(rsq)
                    rinv = 1.0 / r
                    delta = radsum - r
                    dl = delta
                    kj = np.uint64(kind[j])
                    mj = mass[j]
                    meff = mi * mj / (mi + mj)
                    reff = radi * radj / radsum if need_reff else 0.0
                    kn_ = ptab[ki, kj, P_KN]
                    zeta = ptab[ki, kj, P_ZETA]
                    ktr = ptab[ki, kj, P_KT]
                    gtr = ptab[ki, kj, P_GT]
                    mu = ptab[ki, kj, P_MU]
                    mur = ptab[ki, kj, P_MUR]
                    ovinv = ptab[ki, kj, P_OVINV]
                    la = radi - 0.5 * delta
                    lb = radj - 0.5 * delta
                    vrx = vxi - vel[j, 0]
                    vry = vyi - vel[j, 1]
                    vrz = vzi - vel[j, 2]
                    wjx = omega[j, 0]
                    wjy = omega[j, 1]
                    wjz = omega[j, 2]
                    s0 = shear[i, k, 0]
                    s1 = shear[i, k, 1]
                    s2 = shear[i, k, 2]
                    dmin = 2.0 * min(radi, radj)
                else:
                    j = np.uint64(0)
                    p = k - nni
                    if p < P:
                        ux = planes[p, 0]
                        uy = planes[p, 1]
                        uz = planes[p, 2]
                        h = ux * xi + uy * yi + uz * zi - planes[p, 3]
                    else:
                        # cylinder about z: inward normal -(x, y)/rho
                        rho2 = xi * xi + yi * yi
                        hin = cyl_r - radi
                        if hin > 0.0 and rho2 < hin * hin:
                            h = radi            # clearly inside: no sqrt
                            ux = 1.0
                            uy = 0.0
                        else:
                            rho = math.sqrt(rho2)
                            h = cyl_r - rho
                            if rho > 0.0:
                                ux = -xi / rho
                                uy = -yi / rho
                            else:
                                ux = 1.0
                                uy = 0.0
                        uz = 0.0
                    if h >= radi:
                        if use_t and update:
                            whist[i, p, 0] = 0.0
                            whist[i, p, 1] = 0.0
                            whist[i, p, 2] = 0.0
                        continue
                    hh = max(h, 1e-3 * radi)
                    r = hh
                    rinv = 1.0 / hh
                    delta = radi - hh
                    dl = radi - h
                    dx = ux * hh
                    dy = uy * hh
                    dz = uz * hh
                    meff = mi
                    reff = radi
                    kn_ = wtab[ki, P_KN]
                    zeta = wtab[ki, P_ZETA]
                    ktr = wtab[ki, P_KT]
                    gtr = wtab[ki, P_GT]
                    mu = wtab[ki, P_MU]
                    mur = wtab[ki, P_MUR]
                    ovinv = wtab[ki, P_OVINV]
                    la = hh
                    lb = 0.0
                    vrx = vxi
                    vry = vyi
                    vrz = vzi
                    wjx = 0.0
                    wjy = 0.0
                    wjz = 0.0
                    s0 = whist[i, p, 0]
                    s1 = whist[i, p, 1]
                    s2 = whist[i, p, 2]
                    dmin = 2.0 * radi
                # ---- the contact law (la, lb: lever arms to the contact point) ----
                rsqinv = rinv * rinv
                vnnr = vrx * dx + vry * dy + vrz * dz
                if model == 0:
                    kn = kn_
                    fel = kn * delta
                    cn = 2.0 * zeta * math.sqrt(kn * meff)
                else:
                    sq = math.sqrt(reff * delta)
                    fel = kn_ * sq * delta
                    kn = 1.5 * kn_ * sq
                    cn = 1.8257418583505538 * zeta * math.sqrt(kn * meff)  # 2 sqrt(5/6): Tsuji-type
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
                if use_t and mu > 0.0:
                    vtx = vrx - dx * vnnr * rsqinv
                    vty = vry - dy * vnnr * rsqinv
                    vtz = vrz - dz * vnnr * rsqinv
                    wr1 = (la * wxi + lb * wjx) * rinv
                    wr2 = (la * wyi + lb * wjy) * rinv
                    wr3 = (la * wzi + lb * wjz) * rinv
                    vtr1 = vtx - (dz * wr2 - dy * wr3)
                    vtr2 = vty - (dx * wr3 - dz * wr1)
                    vtr3 = vtz - (dy * wr1 - dx * wr2)
                    if update:
                        s0 += vtr1 * dt
                        s1 += vtr2 * dt
                        s2 += vtr3 * dt
                        rsht = (s0 * dx + s1 * dy + s2 * dz) * rsqinv
                        s0 -= rsht * dx
                        s1 -= rsht * dy
                        s2 -= rsht * dz
                    kt = ktr * kn
                    ct = gtr * cn
                    fs1 = -(kt * s0 + ct * vtr1)
                    fs2 = -(kt * s1 + ct * vtr2)
                    fs3 = -(kt * s2 + ct * vtr3)
                    fs = math.sqrt(fs1 * fs1 + fs2 * fs2 + fs3 * fs3)
                    fn = mu * abs(ccel * r)
                    if fs > fn:
                        if (s0 != 0.0 or s1 != 0.0 or s2 != 0.0) and kt > 0.0:
                            ratio = fn / fs
                            a = ct / kt
                            if update:
                                s0 = ratio * (s0 + a * vtr1) - a * vtr1
                                s1 = ratio * (s1 + a * vtr2) - a * vtr2
                                s2 = ratio * (s2 + a * vtr3) - a * vtr3
                            fs1 *= ratio
                            fs2 *= ratio
                            fs3 *= ratio
                        else:
                            fs1 = 0.0
                            fs2 = 0.0
                            fs3 = 0.0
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
                if use_r and mur > 0.0:
                    ox = wxi - wjx
                    oy = wyi - wjy
                    oz = wzi - wjz
                    om = math.sqrt(ox * ox + oy * oy + oz * oz)
                    if om > 0.0:
                        mr = mur * reff * abs(fel) / om
                        ti1 -= mr * ox
                        ti2 -= mr * oy
                        ti3 -= mr * oz
                        tj1 += mr * ox
                        tj2 += mr * oy
                        tj3 += mr * oz
                # ---- write back ----
                if k < nni:
                    if use_t and update:
                        shear[i, k, 0] = s0
                        shear[i, k, 1] = s1
                        shear[i, k, 2] = s2
                    fb[j, 0] -= fx
                    fb[j, 1] -= fy
                    fb[j, 2] -= fz
                    tb[j, 0] += tj1
                    tb[j, 1] += tj2
                    tb[j, 2] += tj3
                elif use_t and update:
                    whist[i, p, 0] = s0
                    whist[i, p, 1] = s1
                    whist[i, p, 2] = s2
                fix += fx
                fiy += fy
                fiz += fz
                tix += ti1
                tiy += ti2
                tiz += ti3
                # overlap / allowed overlap, without a division unless it is a new maximum
                dov = dl * ovinv
                if dov > omx * dmin:
                    omx = dov / dmin
                if want_energy:
                    if model == 0:
                        en += 0.5 * kn_ * dl * dl
                    else:
                        en += 0.4 * kn_ * math.sqrt(reff) * dl ** 2.5
            # ---- body forces ----
            fix += mi * gkind[ki, 0]
            fiy += mi * gkind[ki, 1]
            fiz += mi * gkind[ki, 2]
            if use_drag:
                c = drag[i]
                if c != 0.0:
                    fix -= c * mi * vxi
                    fiy -= c * mi * vyi
                    fiz -= c * mi * vzi
                    ci = c * inertia[i]
                    tix -= ci * wxi
                    tiy -= ci * wyi
                    tiz -= ci * wzi
            fb[i, 0] += fix
            fb[i, 1] += fiy
            fb[i, 2] += fiz
            tb[i, 0] += tix
            tb[i, 1] += tiy
            tb[i, 2] += tiz
        # ---- harmonic bonds of this chunk ----
        for b in range(bond_chunk[t], bond_chunk[t + 1]):
            i = bonds_ij[b, 0]
            j = bonds_ij[b, 1]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            if anyper:
                dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if r > 0.0:
                ext = r - bonds_r0[b]
                f = -bonds_k[b] * ext / r
                fb[i, 0] += f * dx
                fb[i, 1] += f * dy
                fb[i, 2] += f * dz
                fb[j, 0] -= f * dx
                fb[j, 1] -= f * dy
                fb[j, 2] -= f * dz
                if want_energy:
                    en += 0.5 * bonds_k[b] * ext * ext
        ovmax[t] = omx
        energy[t] = en


@njit(cache=True, parallel=True, error_model="numpy")
def kick_drift(first, dt, pos, vel, omega, force, torque, fbuf, tbuf, inv_mass, inv_inertia,
               disp, box, periodic, chunk_b, dmax):
    """Reduce the force buffers of the last force pass into force/torque
    (unless ``first``: then force/torque are already current), finish the
    previous step's kick, start this step's kick, drift. Zeroes fbuf/tbuf.
    dmax[t] = max |displacement since the last list build|^2 in chunk t."""
    T = chunk_b.shape[0] - 1
    nb = fbuf.shape[0]
    h = 0.5 * dt
    for t in prange(T):
        dm = 0.0
        for i_ in range(chunk_b[t], chunk_b[t + 1]):
            i = np.uint64(i_)
            for c_ in range(3):
                c = np.uint64(c_)
                if not first:
                    f = 0.0
                    q = 0.0
                    for b_ in range(nb):
                        b = np.uint64(b_)
                        fb = fbuf[b, i, c]
                        tq = tbuf[b, i, c]
                        f += fb
                        q += tq
                        # zero only what was written: a store to a line the
                        # other thread never touched would pull it over
                        if fb != 0.0:
                            fbuf[b, i, c] = 0.0
                        if tq != 0.0:
                            tbuf[b, i, c] = 0.0
                    force[i, c] = f
                    torque[i, c] = q
                    vel[i, c] += h * f * inv_mass[i]
                    omega[i, c] += h * q * inv_inertia[i]
                vel[i, c] += h * force[i, c] * inv_mass[i]
                omega[i, c] += h * torque[i, c] * inv_inertia[i]
                dxc = dt * vel[i, c]
                pos[i, c] += dxc
                disp[i, c] += dxc
                if periodic[c] != 0:
                    pos[i, c] -= box[c] * math.floor(pos[i, c] / box[c])
            d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
            if d2 > dm:
                dm = d2
        dmax[t] = dm


@njit(cache=True, parallel=True, error_model="numpy")
def reduce_kick(kick, dt, vel, omega, force, torque, fbuf, tbuf, inv_mass, inv_inertia, chunk_b):
    """Reduce the force buffers into force/torque, zero them, and (if ``kick``)
    finish the step: v += dt/2 a."""
    T = chunk_b.shape[0] - 1
    nb = fbuf.shape[0]
    h = 0.5 * dt
    for t in prange(T):
        for i in range(chunk_b[t], chunk_b[t + 1]):
            for c in range(3):
                f = 0.0
                q = 0.0
                for b in range(nb):
                    f += fbuf[b, i, c]
                    q += tbuf[b, i, c]
                    fbuf[b, i, c] = 0.0
                    tbuf[b, i, c] = 0.0
                force[i, c] = f
                torque[i, c] = q
                if kick:
                    vel[i, c] += h * f * inv_mass[i]
                    omega[i, c] += h * q * inv_inertia[i]


@njit(cache=True, error_model="numpy")
def bin_particles(pos, cell, lo, ncell, periodic, box):
    """Counting sort of particles into cells. Returns (cell_start, cell_list)."""
    N = pos.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cid = np.empty(N, np.int64)
    cnt = np.zeros(nc + 1, np.int64)
    for i in range(N):
        ijk = np.empty(3, np.int64)
        for c in range(3):
            x = pos[i, c]
            if periodic[c] != 0:
                x -= box[c] * math.floor(x / box[c])
            q = int(math.floor((x - lo[c]) / cell[c]))
            if q < 0:
                q = 0
            if q >= ncell[c]:
                q = ncell[c] - 1
            ijk[c] = q
        cid[i] = (ijk[0] * ncell[1] + ijk[1]) * ncell[2] + ijk[2]
        cnt[cid[i] + 1] += 1
    for c in range(nc):
        cnt[c + 1] += cnt[c]
    start = cnt.copy()
    fill = cnt[:-1].copy()
    lst = np.empty(N, np.int64)
    for i in range(N):
        lst[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return start, lst


@njit(cache=True, parallel=True, error_model="numpy")
def build_rows(pos, radius, kind, cmask, skin, cell, lo, ncell, periodic, box, start, lst, nbr,
               nn, chunk_b):
    """Half neighbour list: row i holds every j > i with |x_i - x_j| <
    r_i + r_j + skin (minimum image on periodic axes) whose kinds collide
    (cmask[kind[i], kind[j]] != 0; pairs of kinds that never touch are not
    listed at all). Returns the largest row
    length needed; if it exceeds nbr.shape[1] the rows are incomplete and the
    caller must grow nbr and call again."""
    T = chunk_b.shape[0] - 1
    M = nbr.shape[1]
    anyper = periodic[0] != 0 or periodic[1] != 0 or periodic[2] != 0
    need = np.zeros(T, np.int64)
    for t in prange(T):
        offs = np.empty((3, 3), np.int64)
        noff = np.empty(3, np.int64)
        ci = np.empty(3, np.int64)
        mx = 0
        for i in range(chunk_b[t], chunk_b[t + 1]):
            for c in range(3):
                x = pos[i, c]
                if periodic[c] != 0:
                    x -= box[c] * math.floor(x / box[c])
                q = int(math.floor((x - lo[c]) / cell[c]))
                q = min(max(q, 0), ncell[c] - 1)
                ci[c] = q
                n = 0
                if periodic[c] != 0 and ncell[c] < 3:
                    for qq in range(ncell[c]):
                        offs[c, n] = qq
                        n += 1
                else:
                    for d in range(-1, 2):
                        qq = q + d
                        if periodic[c] != 0:
                            qq = (qq + ncell[c]) % ncell[c]
                        elif qq < 0 or qq >= ncell[c]:
                            continue
                        offs[c, n] = qq
                        n += 1
                noff[c] = n
            cnt = 0
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            ri = radius[i]
            cm = cmask[kind[i]]
            for a in range(noff[0]):
                for b in range(noff[1]):
                    for g in range(noff[2]):
                        cc = (offs[0, a] * ncell[1] + offs[1, b]) * ncell[2] + offs[2, g]
                        for s in range(start[cc], start[cc + 1]):
                            j = lst[s]
                            if j <= i or cm[kind[j]] == 0:
                                continue
                            dx = xi - pos[j, 0]
                            dy = yi - pos[j, 1]
                            dz = zi - pos[j, 2]
                            if anyper:
                                dx, dy, dz = _min_image(dx, dy, dz, box, periodic)
                            cut = ri + radius[j] + skin
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if cnt < M:
                                    nbr[i, cnt] = j
                                cnt += 1
            nn[i] = min(cnt, M)
            if cnt > mx:
                mx = cnt
        need[t] = mx
    return need.max()


@njit(cache=True, parallel=True, error_model="numpy")
def remap_history(old_nbr, old_nn, old_shear, nbr, nn, shear, chunk_b):
    """Carry the shear history of pair (i, j) from its old slot in row i to
    its new slot (pairs keep their row: the list is half by index)."""
    T = chunk_b.shape[0] - 1
    for t in prange(T):
        for i in range(chunk_b[t], chunk_b[t + 1]):
            for k in range(nn[i]):
                j = nbr[i, k]
                shear[i, k, 0] = 0.0
                shear[i, k, 1] = 0.0
                shear[i, k, 2] = 0.0
                for q in range(old_nn[i]):
                    if old_nbr[i, q] == j:
                        shear[i, k, 0] = old_shear[i, q, 0]
                        shear[i, k, 1] = old_shear[i, q, 1]
                        shear[i, k, 2] = old_shear[i, q, 2]
                        break


@njit(cache=True, error_model="numpy")
def balance_chunks(nn, T, chunk_a):
    """Split rows into T ranges with about equal work (pairs + 4 per row)."""
    N = nn.shape[0]
    total = 0.0
    for i in range(N):
        total += nn[i] + 4.0
    chunk_a[0] = 0
    acc = 0.0
    t = 1
    for i in range(N):
        acc += nn[i] + 4.0
        while t < T and acc >= total * t / T:
            chunk_a[t] = i + 1
            t += 1
    while t <= T:
        chunk_a[t] = N
        t += 1


@njit(cache=True, error_model="numpy")
def fill_history(nbr, nn, shear, hi, hj, hs):
    """Put pair histories (hi[m] < hj[m], row indices) into their list slots."""
    for m in range(hi.shape[0]):
        i = hi[m]
        j = hj[m]
        for k in range(nn[i]):
            if nbr[i, k] == j:
                shear[i, k, 0] = hs[m, 0]
                shear[i, k, 1] = hs[m, 1]
                shear[i, k, 2] = hs[m, 2]
                break


@njit(cache=True, error_model="numpy")
def rebuild(pos, radius, kind, cmask, skin, periodic, box, nbr, nn, shear, use_t, chunk_a,
            chunk_b, disp, scal, rbuild):
    """Rebuild the half list (cell lists), carry shear histories to the new
    slots, rebalance the force chunks, reset displacements. Returns the
    largest row length needed; when it exceeds nbr.shape[1] nothing is
    changed and the caller must grow the list arrays first.
    scal[0]: radius growth since the last build (reset here)."""
    N = pos.shape[0]
    if N == 0:
        return 0
    rmax = radius.max()
    cs = 2.0 * rmax + skin
    lo = np.empty(3)
    cell = np.empty(3)
    ncell = np.empty(3, np.int64)
    ncap = max(4, int(round((8.0 * N) ** (1.0 / 3.0))) + 2)
    for c in range(3):
        if periodic[c] != 0:
            lo[c] = 0.0
            n = max(1, int(math.floor(box[c] / cs)))
            ncell[c] = n
            cell[c] = box[c] / n
        else:
            a = pos[:, c].min()
            b = pos[:, c].max()
            lo[c] = a
            ext = b - a
            n = max(1, min(ncap, int(math.floor(ext / cs)) + 1))
            ncell[c] = n
            cell[c] = max(cs, ext / n * (1.0 + 1e-12))
    start, lst = bin_particles(pos, cell, lo, ncell, periodic, box)
    old_nbr = nbr.copy()
    old_nn = nn.copy()
    need = build_rows(pos, radius, kind, cmask, skin, cell, lo, ncell, periodic, box, start, lst,
                      nbr, nn, chunk_b)
    if need > nbr.shape[1]:
        nbr[:] = old_nbr
        nn[:] = old_nn
        return need
    if use_t:
        old_shear = shear.copy()
        remap_history(old_nbr, old_nn, old_shear, nbr, nn, shear, chunk_b)
    balance_chunks(nn, chunk_a.shape[0] - 1, chunk_a)
    disp[:] = 0.0
    scal[0] = 0.0
    rbuild[:] = radius
    return need


@njit(cache=True, error_model="numpy")
def advance(nsteps, first, pending, dt, skin, pos, vel, omega, radius, mass, inertia, inv_mass,
            inv_inertia, kind, cmask, nbr, nn, shear, chunk_a, chunk_b, ptab, wtab, model, use_t,
            use_r, box, periodic, planes, cyl_r, whist, gkind, drag, use_drag, bonds_ij,
            bonds_k, bonds_r0, bond_chunk, force, torque, fbuf, tbuf, disp, dmax, ovmax,
            energy, scal, rbuild, counters):
    """Take up to ``nsteps`` velocity-Verlet steps.

    ``first``: force/torque are current and fbuf is empty (start of a run).
    ``pending``: the drift of the first step is already done (resuming after
    a list overflow): start with the list rebuild and the force pass.
    Returns (steps_done, code): code 0 = all done, velocities at full step;
    1 = the neighbour list needs ``counters[2]`` slots per row (grow and call
    again with pending=True); 2 = overlap beyond the allowed limit (run
    finished consistently at the step that saw it).
    counters: [0] list builds, [1] unused, [2] row length needed.
    """
    s = 0
    code = 0
    while s < nsteps:
        if not pending:
            kick_drift(first and s == 0, dt, pos, vel, omega, force, torque, fbuf, tbuf,
                       inv_mass, inv_inertia, disp, box, periodic, chunk_a, dmax)
        pending = False
        if 2.0 * math.sqrt(dmax.max()) + 2.0 * scal[0] > skin:
            need = rebuild(pos, radius, kind, cmask, skin, periodic, box, nbr, nn, shear, use_t,
                           chunk_a, chunk_b, disp, scal, rbuild)
            if need > nbr.shape[1]:
                counters[2] = need
                return s, 1
            counters[0] += 1
            dmax[:] = 0.0
        pair_and_body_forces(pos, vel, omega, radius, mass, inertia, kind, nbr, nn, shear, chunk_a,
                             ptab, wtab, model, use_t, use_r, True, dt, box, periodic, planes,
                             cyl_r, whist, gkind, drag, use_drag, bonds_ij, bonds_k, bonds_r0,
                             bond_chunk, fbuf, tbuf, ovmax, energy, s == nsteps - 1)
        s += 1
        if ovmax.max() > 1.0:
            code = 2
            break
    reduce_kick(True, dt, vel, omega, force, torque, fbuf, tbuf, inv_mass, inv_inertia, chunk_a)
    return s, code
