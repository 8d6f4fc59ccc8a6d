"""Numbers of docs/freeze_thaw.md, "Water": the paper scene's grains (1 mm glass, 2500 kg/m^3)
in water (998 kg/m^3, 1.0e-3 Pa s): terminal velocity, Reynolds and Stokes numbers, the
hindered factor, relaxation times, and the time to fall a gap of 0.05 d dry and wet.

    PYTHONPATH=. python benchmarks/water/physics_note.py
"""
import math

import numpy as np
from scipy.integrate import solve_ivp

from ftlab.sim import water as W
from ftlab.sim.scene import load_scene

sc = load_scene("scenes/paper_loose.toml")
d, rg, g = sc.grains.diameter, sc.grains.density, sc.gravity.g
rw, mu = 998.0, 1.0e-3
m = rg * math.pi / 6 * d**3
gw = g * (1 - rw / rg)
vt = W.terminal_velocity(d, rg, rw, mu, g)
re = rw * vt * d / mu
n = W.rz_exponent(re)
dt = sc.resolved_dt()
print(f"buoyant weight factor 1 - rho_w/rho_g = {1 - rw / rg:.4f}")
print(f"terminal velocity v_t = {vt * 1e3:.1f} mm/s, Re_t = {re:.1f}, RZ exponent n = {n:.3f}")
print(f"particle Stokes number St = rho_g v_t d / (9 mu) = {rg * vt * d / (9 * mu):.1f}")
print(f"Stokes relaxation time rho_g d^2 / (18 mu) = {rg * d * d / (18 * mu) * 1e3:.1f} ms; "
      f"at v_t (Schiller-Naumann) v_t / g' = {vt / gw * 1e3:.1f} ms")
for phi in (0.57, 0.60, 0.62):
    fh = W.hindered_factor(phi, d, rg, rw, mu, g)
    print(f"phi = {phi}: hindered v = {vt * (1 - phi) ** n * 1e3:.2f} mm/s, f_h = {fh:.1f}")
fh60 = W.hindered_factor(0.60, d, rg, rw, mu, g)
r = d / 2
tab = [3 * math.pi * mu * fh60, rw / mu, 8 * math.pi * mu]

rate = W.drag_rate_max(np.array([tab]), np.zeros(1, int), np.array([r]), np.array([m]),
                       np.array([0.4 * m * r * r]), np.array([2 * vt]))
print(f"paper scene dt = {dt:.3g} s; largest drag rate (phi 0.60, 2 v_t) = {rate:.4g} 1/s, "
      f"dt x rate = {dt * rate:.2g} (limit {W.DRAG_DT_MAX})")


def fall_time(gap, geff, fh):
    """Time to fall ``gap`` from rest under geff with fh x Schiller–Naumann drag (0: none)."""
    def rhs(t, y):
        v = y[1]
        f = fh * W.drag_force(v, d, rw, mu) / m if fh else 0.0
        return [v, geff - f]
    hit = lambda t, y: y[0] - gap  # noqa: E731
    hit.terminal = True
    s = solve_ivp(rhs, (0, 10), [0, 0], events=hit, rtol=1e-9, atol=1e-12, max_step=1e-4)
    return s.t_events[0][0]


gap = 0.05 * d
print(f"fall of 0.05 d from rest: dry {fall_time(gap, g, 0) * 1e3:.2f} ms; wet, buoyancy only "
      f"{fall_time(gap, gw, 0) * 1e3:.2f} ms; buoyancy + drag {fall_time(gap, gw, 1.0) * 1e3:.2f} ms; "
      f"+ hindered (phi 0.60) {fall_time(gap, gw, fh60) * 1e3:.2f} ms")
print(f"collision time t_c = {sc.collision_time() * 1e6:.1f} us")
