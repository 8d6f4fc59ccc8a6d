"""The contact law, written once: small stateless numba functions.

Each sub-model is one function of scalars (the LAMMPS GRANULAR
``gran_sub_mod`` layout); the force pass of `ftlab.sim._contacts` walks the
contacts and calls them, and the force setup and `Engine.elastic_energy`
run that same pass, so every path evaluates the same expressions. The
functions are inlined into the caller's loop (``inline="always"``, numba's
IR inliner), so LLVM still vectorises it.

Conventions (LAMMPS): del = x_i - x_j, r = |del|, n = del / r, overlap
delta = r_i + r_j - r (walls: r_i - h, h the centre's distance to the wall,
del = h n with n the wall's inward normal); v_rel = v_i - v_j.

    F_n = k_n delta - c_n v_n                   (linear), or
    F_n = K_h sqrt(R* delta) delta - c_n v_n    (Hertz, K_h = 4/3 E*)
    c_n = 2 zeta sqrt(k_n m*),  zeta = -ln e / sqrt(pi^2 + ln^2 e)        (linear: exact e)
    c_n = 2 sqrt(5/6) zeta sqrt(S_n m*), S_n = 1.5 K_h sqrt(R* delta)      (Hertz, the
          LIGGGHTS/EDEM Hertz-Mindlin damping: e nearly independent of speed)
    s  += v_t,rel dt, projected on the tangent plane every step
    F_t = -(k_t s + c_t v_t,rel), k_t = kt_ratio k_n, c_t = damping_t_ratio c_n
    |F_t| <= mu |F_n|: F_t -> ratio F_t, s -> s + (1 - ratio) F_t / k_t (LAMMPS)
    M_roll = -mu_r R* |F_n,el| w_rel/|w_rel|     (constant-torque model A)
    bonds: F = -k (r - r0) n, energy k (r - r0)^2 / 2

Lever arms: the contact point is the middle of the overlap (l_i = r_i -
delta/2), where LAMMPS uses r_i; the difference is O(delta/d) ~ 1e-4 in a
pile, and it makes angular momentum conserved to round-off. References:
Cundall & Strack, Geotechnique 29 (1979) 47; LAMMPS ``pair granular`` and
``pair gran/hooke/history`` documentation; Tsuji et al., Powder Technol. 71
(1992) 239 (Hertz damping).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# LLVM may fuse a*b+c into one FMA (more accurate, not bit-identical to the
# unfused form), use reciprocals and ignore the sign of zero in the force
# pass: -13 % per particle-step. NaN and inf keep their IEEE meaning (no
# 'nnan'/'ninf'), so a blown-up run is still caught.
FAST = {"contract", "arcp", "nsz"}

HERTZ_DAMPING = 1.8257418583505538  # 2 sqrt(5/6)


@njit(cache=True, inline="always")
def damping_constant(model, zeta, kn_, meff):
    """Normal damping constant (set once per contact): linear c_n = 2 zeta
    sqrt(k_n m*) (N s/m); Hertz c_n / (R* delta)^(1/4) = 2 sqrt(5/6) zeta
    sqrt(1.5 K_h m*), the overlap factor added by `normal_spring`."""
    if model == 0:
        return 2.0 * zeta * math.sqrt(kn_ * meff)
    return HERTZ_DAMPING * zeta * math.sqrt(1.5 * kn_ * meff)


@njit(cache=True, inline="always")
def normal_spring(model, kn_, cn_, reff, dp):
    """(F_el, k_n, c_n) at overlap dp >= 0 (m): the elastic normal force (N),
    the normal stiffness (N/m; Hertz: dF/d delta) and the damping
    coefficient (N s/m) from the contact's constants kn_ and cn_."""
    if model == 0:
        return kn_ * dp, kn_, cn_
    sq = math.sqrt(reff * dp)
    return kn_ * sq * dp, 1.5 * kn_ * sq, cn_ * math.sqrt(sq)


@njit(cache=True, inline="always")
def normal_force(fel, cn, vnnr, rinv, rsqinv):
    """The normal force over r (N/m): F_n n = ccel del, with the damping
    -c_n v_n; vnnr = v_rel . del."""
    return fel * rinv - cn * vnnr * rsqinv


@njit(cache=True, inline="always")
def lever_arms(wall, ra, rb, r, delta):
    """Distances from the two centres to the contact point (m): the middle
    of the overlap for a pair; for a wall the centre's (clamped) distance h."""
    if wall:
        return r, 0.0
    return ra - 0.5 * delta, rb - 0.5 * delta


@njit(cache=True, inline="always")
def slip_velocity(vrx, vry, vrz, dx, dy, dz, vnnr, rsqinv, rinv, la, lb, wxi, wyi, wzi,
                  wjx, wjy, wjz):
    """Tangential velocity of the contact point, i relative to j (m/s):
    v_t - (l_i w_i + l_j w_j) x n."""
    vtx = vrx - dx * vnnr * rsqinv
    vty = vry - dy * vnnr * rsqinv
    vtz = vrz - dz * vnnr * rsqinv
    wr1 = (la * wxi + lb * wjx) * rinv
    wr2 = (la * wyi + lb * wjy) * rinv
    wr3 = (la * wzi + lb * wjz) * rinv
    return vtx - (dz * wr2 - dy * wr3), vty - (dx * wr3 - dz * wr1), vtz - (dy * wr1 - dx * wr2)


@njit(cache=True, inline="always")
def shear_step(o0, o1, o2, vt1, vt2, vt3, dt, dx, dy, dz, rsqinv):
    """The tangential spring's history after one step (m): s + v_t dt,
    projected on the tangent plane of del."""
    s0 = o0 + vt1 * dt
    s1 = o1 + vt2 * dt
    s2 = o2 + vt3 * dt
    rsht = (s0 * dx + s1 * dy + s2 * dz) * rsqinv
    return s0 - rsht * dx, s1 - rsht * dy, s2 - rsht * dz


@njit(cache=True, inline="always")
def tangential_force(kt, ct, s0, s1, s2, vt1, vt2, vt3):
    """Cundall-Strack spring-dashpot before the Coulomb limit (N):
    F_t = -(k_t s + c_t v_t)."""
    return -(kt * s0 + ct * vt1), -(kt * s1 + ct * vt2), -(kt * s2 + ct * vt3)


@njit(cache=True, inline="always")
def sliding(fs1, fs2, fs3, fnmax):
    """True where |F_t| > mu |F_n| = fnmax (no square root)."""
    return fs1 * fs1 + fs2 * fs2 + fs3 * fs3 > fnmax * fnmax


@njit(cache=True, inline="always")
def coulomb_ratio(fs1, fs2, fs3, fnmax, s0, s1, s2, kt):
    """(ratio, g) of a sliding contact: F_t -> ratio F_t with ratio =
    mu |F_n| / |F_t|, the history s -> s + g F_t with g = (1 - ratio) / k_t
    (the spring cut back to the limit). With no history to cut (s = 0 or
    k_t = 0) the tangential force is zero: ratio = g = 0."""
    fs = math.sqrt(fs1 * fs1 + fs2 * fs2 + fs3 * fs3)
    if (s0 != 0.0 or s1 != 0.0 or s2 != 0.0) and kt > 0.0:
        ratio = fnmax / fs
        return ratio, (1.0 - ratio) / kt
    return 0.0, 0.0


@njit(cache=True, inline="always")
def contact_torque(dx, dy, dz, f1, f2, f3, rinv):
    """n x F_t (N); the torque on i is -l_i times it, on j -l_j times it."""
    return rinv * (dy * f3 - dz * f2), rinv * (dz * f1 - dx * f3), rinv * (dx * f2 - dy * f1)


@njit(cache=True, inline="always")
def rolling_torque(mur, reff, fel, ox, oy, oz):
    """Constant rolling resistance (N m): mu_r R* |F_el| w_rel / |w_rel|
    (to be subtracted on i, added on j); zero when w_rel = 0."""
    om = math.sqrt(ox * ox + oy * oy + oz * oz)
    mr = mur * reff * abs(fel) / (om + np.float64(om == 0.0))
    return mr * ox, mr * oy, mr * oz


@njit(cache=True, inline="always")
def wall_gap(p, xi, yi, zi, radi, planes, cyl_r):
    """(h, n): distance h (m) from a particle centre to wall p (planes
    first, then the cylinder about z of radius cyl_r) and the wall's inward
    unit normal. A centre clearly inside the cylinder (h > radi) answers
    h = radi without a square root."""
    P = planes.shape[0]
    if p < P:
        return (planes[p, 0] * xi + planes[p, 1] * yi + planes[p, 2] * zi - planes[p, 3],
                planes[p, 0], planes[p, 1], planes[p, 2])
    rho2 = xi * xi + yi * yi
    hin = cyl_r - radi
    if hin > 0.0 and rho2 < hin * hin:
        return radi, 1.0, 0.0, 0.0
    rho = math.sqrt(rho2)
    if rho > 0.0:
        return cyl_r - rho, -xi / rho, -yi / rho, 0.0
    return cyl_r - rho, 1.0, 0.0, 0.0


@njit(cache=True, inline="always")
def spring_energy(model, kn_, reff, dl):
    """Elastic energy of a normal contact at overlap dl (J): k_n dl^2 / 2,
    Hertz 2/5 K_h sqrt(R*) dl^(5/2)."""
    if model == 0:
        return 0.5 * kn_ * dl * dl
    return 0.4 * kn_ * math.sqrt(reff) * dl * dl * math.sqrt(dl)


@njit(cache=True, inline="always")
def bond_force(k, r0, r):
    """(F / r, energy) of a harmonic bond at length r > 0 (N/m, J):
    F = -k (r - r0) along del."""
    ext = r - r0
    return -k * ext / r, 0.5 * k * ext * ext


@njit(cache=True, inline="always")
def fluid_drag_rate(lin, re_per, d, speed):
    """Schiller–Naumann drag per unit velocity (N s/m) on a sphere of
    diameter d (m) at ``speed`` (m/s) through water at rest: lin d (1 +
    0.15 Re^0.687), Re = re_per d speed (lin = 3 pi mu f_h, re_per =
    rho_w / mu); Newton's C_d = 0.44, lin d 0.44 Re / 24, from Re = 1000
    (continuous there within 0.1 %). Schiller & Naumann, Z. Ver. Dtsch.
    Ing. 77 (1933) 318; `ftlab.sim.water` has the frame and its limits."""
    re = re_per * d * speed
    if re < 1000.0:
        return lin * d * (1.0 + 0.15 * re**0.687)
    return lin * d * (0.44 / 24.0) * re
