"""The water around the grains: buoyancy and a settling drag (the ``[water]`` table).

The grains of the paper's tube are immersed (the tube is filled with water
before the grains are poured in, so the water line is above every grain):

- **Buoyancy**: an immersed grain weighs (1 - rho_w / rho_g) of its dry
  weight (Archimedes); applied as the grains' per-kind gravity.
- **Settling drag** (``drag = "schiller_naumann"``): the drag on a sphere of
  diameter d moving at v through water at rest,

      F = -3 pi mu d v (1 + 0.15 Re^0.687) f_h,   Re = rho_w |v| d / mu,

  Schiller & Naumann (1933), Z. Ver. Dtsch. Ing. 77, 318 (C_d = 24/Re (1 +
  0.15 Re^0.687), valid for Re < 1000; beyond, the Newton regime C_d = 0.44,
  to which it is continuous within 0.1 %). Frame: the water is at rest in
  the tube (no back-flow, no pore flow driven by the grains, no lubrication
  between grains, no added mass, no Basset force). Rotation: the Stokes
  torque M = -8 pi mu r^3 w (Lamb 1932), no Reynolds correction.
- **Hindered settling** (``hindered = true``): f_h makes a grain in a bed of
  solid fraction phi settle at the Richardson–Zaki velocity v_t (1 - phi)^n
  (Richardson & Zaki 1954, Trans. Inst. Chem. Eng. 32, 35), n from the
  Garside & Al-Dibouni (1977) correlation (Ind. Eng. Chem. Process Des. Dev.
  16, 206) at the single grain's terminal Reynolds number Re_t:

      (5.1 - n) / (n - 2.7) = 0.1 Re_t^0.9.

  f_h = W' / F_SN(v_t (1 - phi)^n) (W' the buoyant weight, F_SN the
  unhindered law): a constant per scene and settle, exact at the hindered
  terminal velocity (for Stokes drag it is (1 - phi)^-n). phi: the bed's
  solid fraction from its height (`ftlab.sim.measure.eta_height`) at the
  start of each settle. RZ's velocity is the lab-frame (tube-frame) one,
  the frame of the drag law above.

Where: the settle after each thaw; the pour too with ``pour = true``; never
the void phase (the voids are the water there: their weight and
``freeze_thaw.drag_time``). ``docs/freeze_thaw.md`` ("Water") argues it and
measures the cost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ftlab.errors import InputError, NumericalError
from ftlab.sim.config import FromTable

DRAG_MODELS = ("none", "schiller_naumann")
RE_NEWTON = 1000.0        # Schiller–Naumann up to here, C_d = 0.44 beyond
DRAG_DT_MAX = 0.1         # dt x the largest drag rate allowed (explicit drag: stable below 2)

# columns of the engine's per-kind fluid table (`Params.fluid`, (K, 3))
F_LIN = 0   # 3 pi mu f_h (N s / m^2): F = -F_LIN d v (1 + 0.15 Re^0.687)
F_RE = 1    # rho_w / mu (s / m^2): Re = F_RE d |v|
F_ROT = 2   # 8 pi mu (Pa s): M = -F_ROT r^3 w


@dataclass(frozen=True)
class WaterCfg(FromTable):
    """``[water]`` (SI). Everything off by default: a scene without the
    table, or with it and every switch off, runs exactly as a dry scene."""

    density: float = 998.0           # kg/m^3, water at 20 C
    viscosity: float = 1.0e-3        # Pa s, water at 20 C
    buoyancy: bool = False           # grains weigh (1 - density / grains.density) of their dry weight
    drag: str = "none"               # "none" | "schiller_naumann"
    hindered: bool = False           # Richardson–Zaki factor on the drag (n: Garside & Al-Dibouni)
    pour: bool = False               # also while the pile is poured (else: only the settles after the thaws)

    TABLE = "water"

    def _validate(self, where):
        def bad(key, msg):
            raise InputError(f"{where}: key '{key}' {msg}")

        if not self.density > 0:
            bad("density", f"is {self.density:g}; expected > 0 (kg/m^3, water: 998)")
        if not self.viscosity > 0:
            bad("viscosity", f"is {self.viscosity:g}; expected > 0 (Pa s, water: 1.0e-3)")
        if self.drag not in DRAG_MODELS:
            bad("drag", f"is {self.drag!r}; expected one of " + ", ".join(repr(m) for m in DRAG_MODELS))
        if self.hindered and self.drag == "none":
            bad("hindered", "is true with drag = 'none': the hindered factor multiplies the drag; "
                "set drag = 'schiller_naumann' or hindered = false")

    @property
    def on(self) -> bool:
        return self.buoyancy or self.drag != "none"


def check_grains(cfg: WaterCfg, grain_density: float, where: str) -> None:
    """Refuse water as dense as the grains (they would float: no bed)."""
    if cfg.on and not cfg.density < grain_density:
        raise InputError(f"{where}: table [water]: key 'density' = {cfg.density:g} kg/m^3 is not below "
                         f"grains.density = {grain_density:g}: the grains would float")


# ----------------------------------------------------------------- the laws
def sn_correction(re):
    """Schiller–Naumann's factor on Stokes drag, 1 + 0.15 Re^0.687 (Re <
    1000), and Newton's C_d = 0.44, i.e. 0.44 Re / 24, beyond."""
    re = np.asarray(re, np.float64)
    return np.where(re < RE_NEWTON, 1.0 + 0.15 * re**0.687, 0.44 * re / 24.0)


def drag_force(v, d, rho_w, mu):
    """Magnitude of the Schiller–Naumann drag (N) on a sphere of diameter d
    (m) at speed v (m/s) through water at rest."""
    re = rho_w * abs(v) * d / mu
    return 3.0 * math.pi * mu * d * abs(v) * float(sn_correction(re))


def buoyant_weight(d, rho_g, rho_w, g):
    """m g (1 - rho_w / rho_g) (N) of a sphere of diameter d."""
    return rho_g * math.pi / 6.0 * d**3 * g * (1.0 - rho_w / rho_g)


def terminal_velocity(d, rho_g, rho_w, mu, g, factor=1.0):
    """The speed (m/s) at which ``factor`` x the Schiller–Naumann drag
    balances the buoyant weight (bisection on a monotonic function)."""
    w = buoyant_weight(d, rho_g, rho_w, g)
    lo, hi = 0.0, 1.0
    while factor * drag_force(hi, d, rho_w, mu) < w:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if factor * drag_force(mid, d, rho_w, mu) < w:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


def rz_exponent(re_t):
    """Richardson–Zaki exponent n at the terminal Reynolds number Re_t, from
    Garside & Al-Dibouni (1977): (5.1 - n) / (n - 2.7) = 0.1 Re_t^0.9, i.e.
    n = (5.1 + 0.27 Re_t^0.9) / (1 + 0.1 Re_t^0.9): 5.1 as Re_t -> 0, 2.7 as
    Re_t -> inf."""
    a = 0.1 * float(re_t) ** 0.9
    return (5.1 + 2.7 * a) / (1.0 + a)


def hindered_factor(phi, d, rho_g, rho_w, mu, g):
    """f_h (>= 1) on the drag so that a grain in a bed of solid fraction phi
    settles at v_t (1 - phi)^n (Richardson–Zaki; n: `rz_exponent`)."""
    if not 0.0 <= phi < 1.0:
        raise NumericalError(f"water: hindered settling needs a solid fraction in [0, 1), got {phi:.4g}")
    vt = terminal_velocity(d, rho_g, rho_w, mu, g)
    n = rz_exponent(rho_w * vt * d / mu)
    vh = vt * (1.0 - phi) ** n
    return buoyant_weight(d, rho_g, rho_w, g) / drag_force(vh, d, rho_w, mu)


# ----------------------------------------------------------------- the engine
def wet_params(params, scene, cfg: WaterCfg, *, phi: float | None = None, kinds=(0,)):
    """``params`` with the water on the grain ``kinds``: their gravity times
    (1 - rho_w / rho_g) (buoyancy), and the per-kind fluid table (drag).
    ``phi``: the solid fraction of the hindered factor (None: no hindered
    factor, as in the pour). Unchanged (the same object) when every switch
    is off."""
    if cfg is None or not cfg.on:
        return params
    g = scene.grains
    check_grains(cfg, g.density, scene.source or scene.name)
    kw = {}
    if cfg.buoyancy:
        grav = params.gravity.copy()
        for k in kinds:
            grav[k] *= 1.0 - cfg.density / g.density
        kw["gravity"] = grav
    if cfg.drag != "none":
        fh = 1.0
        if cfg.hindered and phi is not None:
            fh = hindered_factor(phi, g.diameter, g.density, cfg.density, cfg.viscosity,
                                 scene.gravity.g)
        tab = np.zeros((params.n_kinds, 3))
        for k in kinds:
            tab[k] = (3.0 * math.pi * cfg.viscosity * fh, cfg.density / cfg.viscosity,
                      8.0 * math.pi * cfg.viscosity)
        kw["fluid"] = tab
        # the fastest a grain settles in this water is about v_t; thrown
        # faster it slows down: check the rate at twice v_t (the engine
        # checks again at the actual speeds, `Engine._check`)
        r = g.diameter / 2.0
        m = g.density * math.pi / 6.0 * g.diameter**3
        vt = terminal_velocity(g.diameter, g.density, cfg.density, cfg.viscosity, scene.gravity.g)
        rate = drag_rate_max(tab[kinds[0]][None, :], np.zeros(1, np.int64), np.array([r]),
                             np.array([m]), np.array([0.4 * m * r * r]), np.array([2.0 * vt]))
        check_drag_dt(rate, params.dt, f"at twice the terminal velocity, {2 * vt:.3g} m/s")
    return params.with_(**kw)


def drag_rate_max(fluid, kind, radius, mass, inertia, speed):
    """The largest drag rate (1/s) over the particles: translational,
    F / (m v) at each particle's ``speed`` (m/s; the rate grows with Re), and
    rotational, 8 pi mu r^3 / I. The explicit kick is stable for dt x rate
    < 2; ftlab asks < DRAG_DT_MAX."""
    t = fluid[kind]
    d = 2.0 * radius
    lin = t[:, F_LIN] * d * sn_correction(t[:, F_RE] * d * speed) / mass
    rot = t[:, F_ROT] * radius**3 / inertia
    return float(max(lin.max(initial=0.0), rot.max(initial=0.0)))


def check_drag_dt(rate, dt, when):
    """NumericalError unless dt x rate < DRAG_DT_MAX (``when``: where the rate was taken)."""
    if dt * rate > DRAG_DT_MAX:
        raise NumericalError(
            f"water: the drag relaxes a grain's velocity at {rate:.4g} 1/s ({when}), too stiff for "
            f"time.dt = {dt:.4g} s (explicit drag: dt x rate must stay below {DRAG_DT_MAX:g}); "
            f"lower water.viscosity, turn water.hindered off, or use time.dt <= "
            f"{DRAG_DT_MAX / rate:.4g} s")
