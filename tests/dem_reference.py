"""A plain twin of the DEM engine for the tests: per-pair NumPy, no numba.

No fastmath, no lists, no blocks: every step looks at every pair (O(N^2),
meant for up to ~64 grains), and the contact law is written out again from
its definition (`ftlab.sim._law`'s docstring) in vector form. The analytic
tests run against this engine as well as the numba one, and the numba
trajectories are compared to it.

Model (SI): velocity Verlet with the forces at the half-step velocities
(LAMMPS ``fix nve/sphere``); linear or Hertz normal spring with a dashpot
set from the restitution e; Cundall-Strack tangential spring with Coulomb
limit (history cut back to the limit); constant rolling resistance;
plane and cylinder walls; periodic box axes; gravity per kind. Not
covered: drag and bonds (the engine's tests check those analytically).
"""
from __future__ import annotations

import math

import numpy as np


def zeta_of(e):
    """Damping ratio of a linear spring-dashpot with restitution e
    (e = exp(-pi zeta / sqrt(1 - zeta^2)); e = 0: critical)."""
    if e <= 0.0:
        return 1.0
    return -math.log(e) / math.sqrt(math.pi**2 + math.log(e) ** 2)


class ReferenceEngine:
    """Advance a `ftlab.sim.state.State` in place under `ftlab.sim.params.Params`."""

    def __init__(self, state, params):
        if params.drag is not None or params.bonds is not None:
            raise ValueError("the reference engine has no drag or bonds")
        self.params, self._s = params, state
        c = params.container
        self.planes = c.planes()
        self.cyl_r = c.cyl_r
        self.box = c.box_array()
        self.per = c.periodic_array().astype(bool)
        self.hist = {}            # (i, j) or (i, "wall", p) -> shear displacement (3,)
        names = ("kn", "restitution", "kt_ratio", "damping_t_ratio", "mu", "mu_roll")
        K = params.kn.shape[0]
        self.pair_tab = {(a, b): {n: float(getattr(params, n)[a, b]) for n in names}
                         for a in range(K) for b in range(K)}
        self.wall_tab = {a: {n: float(getattr(params, "wall_" + n)[a]) for n in names}
                         for a in range(K)}
        self.energy = 0.0
        self.f, self.t = self._forces(update=False)

    @property
    def state(self):
        return self._s

    @property
    def forces(self):
        return self.f

    def run(self, nsteps, callback=None, every=None):
        s, dt = self._s, self.params.dt
        every = every or nsteps
        for k in range(1, nsteps + 1):
            s.vel += 0.5 * dt * self.f / s.mass[:, None]
            s.omega += 0.5 * dt * self.t / s.inertia[:, None]
            s.pos += dt * s.vel
            s.pos[:, self.per] %= self.box[self.per]
            self.f, self.t = self._forces(update=True)
            s.vel += 0.5 * dt * self.f / s.mass[:, None]
            s.omega += 0.5 * dt * self.t / s.inertia[:, None]
            s.step += 1
            s.time += dt
            if callback is not None and (k % every == 0 or k == nsteps) and callback(self):
                break

    # ---------------------------------------------------------------- energies
    def kinetic_energy(self):
        s = self._s
        return 0.5 * float((s.mass * (s.vel**2).sum(1)).sum() + (s.inertia * (s.omega**2).sum(1)).sum())

    def elastic_energy(self):
        self._forces(update=False)
        return self.energy

    def mechanical_energy(self):
        s = self._s
        g = self.params.gravity[s.kind] * ~self.per[None, :]
        return self.kinetic_energy() - float((s.mass[:, None] * g * s.pos).sum()) + self.elastic_energy()

    # ------------------------------------------------------------------ forces
    def _forces(self, update):
        s, p = self._s, self.params
        f = s.mass[:, None] * p.gravity[s.kind]
        t = np.zeros_like(s.pos)
        self.energy = 0.0
        touched = {}
        for i, j in self._touching_pairs():
            d = s.pos[i] - s.pos[j]
            d[self.per] -= self.box[self.per] * np.rint(d[self.per] / self.box[self.per])
            r = float(np.linalg.norm(d))
            delta = s.radius[i] + s.radius[j] - r
            tab = self.pair_tab[s.kind[i], s.kind[j]]
            fi, ti, tj = self._contact(
                (i, j), d / r, delta, s.vel[i] - s.vel[j], s.omega[i], s.omega[j],
                s.radius[i] - delta / 2, s.radius[j] - delta / 2,
                s.mass[i] * s.mass[j] / (s.mass[i] + s.mass[j]),
                s.radius[i] * s.radius[j] / (s.radius[i] + s.radius[j]), tab, update, touched)
            f[i] += fi
            f[j] -= fi
            t[i] += ti
            t[j] += tj
        for i in range(s.n):
            for w, (h, n) in enumerate(self._walls(s.pos[i])):
                delta = s.radius[i] - h
                if delta <= 0.0:
                    continue
                lever = max(h, 1e-3 * s.radius[i])  # the engine's clamp of a deep wall contact
                tab = self.wall_tab[s.kind[i]]
                fi, ti, _ = self._contact((i, "wall", w), n, s.radius[i] - lever, s.vel[i], s.omega[i],
                                          np.zeros(3), lever, 0.0, s.mass[i], s.radius[i], tab, update,
                                          touched)
                self.energy += self._spring_energy(tab["kn"], s.radius[i], delta) - \
                    self._spring_energy(tab["kn"], s.radius[i], s.radius[i] - lever)
                f[i] += fi
                t[i] += ti
        if update:
            self.hist = touched   # contacts that ended forget their history
        return f, t

    def _touching_pairs(self):
        """(i, j), i < j, of the pairs that overlap now and whose kinds collide."""
        s, p = self._s, self.params
        d = s.pos[:, None, :] - s.pos[None, :, :]
        d[..., self.per] -= self.box[self.per] * np.rint(d[..., self.per] / self.box[self.per])
        reach = s.radius[:, None] + s.radius[None, :]
        hit = np.triu((d**2).sum(-1) < reach**2, 1)
        if p.collide is not None:
            hit &= np.asarray(p.collide)[s.kind[:, None], s.kind[None, :]]
        return [tuple(ij) for ij in np.argwhere(hit)]

    def _walls(self, x):
        """(h, inward normal) of every wall: planes, then the cylinder."""
        out = [(float(pl[:3] @ x - pl[3]), pl[:3].copy()) for pl in self.planes]
        if self.cyl_r > 0:
            rho = math.hypot(x[0], x[1])
            n = np.array([-x[0], -x[1], 0.0]) / rho if rho > 0 else np.array([1.0, 0.0, 0.0])
            out.append((self.cyl_r - rho, n))
        return out

    def _spring_energy(self, kn, reff, delta):
        if self.params.model == "linear":
            return 0.5 * kn * delta**2
        return 0.4 * kn * math.sqrt(reff) * delta**2.5

    def _contact(self, key, n, delta, vr, wi, wj, li, lj, meff, reff, tab, update, touched):
        """Force on i, torques on i and j of one contact (n from j to i)."""
        kn, zeta = tab["kn"], zeta_of(tab["restitution"])
        if self.params.model == "linear":
            fel, stiff = kn * delta, kn
            cn = 2.0 * zeta * math.sqrt(kn * meff)
        else:
            stiff = 1.5 * kn * math.sqrt(reff * delta)
            fel = kn * math.sqrt(reff * delta) * delta
            cn = 2.0 * math.sqrt(5.0 / 6.0) * zeta * math.sqrt(stiff * meff)
        self.energy += self._spring_energy(kn, reff, delta)
        vn = float(vr @ n)
        fn = (fel - cn * vn) * n
        ti = np.zeros(3)
        tj = np.zeros(3)
        ft = np.zeros(3)
        s = self.hist.get(key, np.zeros(3))
        if tab["mu"] > 0:
            vt = vr - vn * n - np.cross(li * wi + lj * wj, n)
            if update:
                s = s + vt * self.params.dt
                s = s - (s @ n) * n
            kt, ct = tab["kt_ratio"] * stiff, tab["damping_t_ratio"] * cn
            ft = -(kt * s + ct * vt)
            limit = tab["mu"] * abs(fel - cn * vn)
            fmag = float(np.linalg.norm(ft))
            if fmag > limit:
                if np.any(s != 0.0) and kt > 0:
                    ratio = limit / fmag
                    s = s + (1.0 - ratio) * ft / kt
                    ft = ratio * ft
                else:
                    ft = np.zeros(3)
            ti = -li * np.cross(n, ft)
            tj = -lj * np.cross(n, ft)
        touched[key] = s
        if tab["mu_roll"] > 0:
            w = wi - wj
            om = float(np.linalg.norm(w))
            if om > 0:
                m = tab["mu_roll"] * reff * abs(fel) * w / om
                ti = ti - m
                tj = tj + m
        return fn + ft, ti, tj
