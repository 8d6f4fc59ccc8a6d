"""The water around the grains (ftlab.sim.water, the ``[water]`` table): buoyancy and drag.

References, each derived here independently of ftlab's own helpers:
the terminal velocity of one sphere from the Schiller–Naumann correlation
(force balance solved with scipy's brentq), the Stokes torque's exponential
spin-down, Archimedes' factor on a linear spring's static overlap
(overlap = weight / kn), the Richardson–Zaki velocity with the
Garside–Al-Dibouni exponent, and bit-for-bit equality of a dry run with a
run whose ``[water]`` table has every switch off.
"""
import csv
import math
import tomllib

import numpy as np
import pytest
from scipy.optimize import brentq

from ftlab.errors import InputError, NumericalError
from ftlab.sim.engine import Container, Engine, Params
from ftlab.sim.scene import scene_from_dict
from ftlab.sim.state import State
from ftlab.sim import water as W


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


D = 1e-3
RHO_G, RHO_W, MU, G = 2500.0, 998.0, 1.0e-3, 9.81
MASS = RHO_G * math.pi / 6 * D**3
FREE = Container(kind="none")


def sn_force(v, d=D, mu=MU, rho_w=RHO_W):
    """Schiller & Naumann (1933): F = 3 pi mu d v (1 + 0.15 Re^0.687), Re < 1000."""
    re = rho_w * v * d / mu
    assert re < 1000.0
    return 3 * math.pi * mu * d * v * (1 + 0.15 * re**0.687)


def terminal(weight, factor=1.0, **kw):
    """The v where factor x F_SN(v) = weight, searched over Re < 1000."""
    hi = 999.0 * kw.get("mu", MU) / (kw.get("rho_w", RHO_W) * kw.get("d", D))
    return brentq(lambda v: factor * sn_force(v, **kw) - weight, 1e-12, hi, xtol=1e-15, rtol=1e-14)


def falling_grain(fluid, g_eff, *, vz0=0.0, omega0=(0.0, 0.0, 0.0), dt=1e-4, steps=4000, d=D):
    """One grain in free space under g_eff, with the water table ``fluid``
    on kind 0; returns the engine after ``steps``. kn is small (no contact
    here) so that dt is allowed large."""
    p = Params.make(container=FREE, dt=dt, skin=0.15 * d, kn=1e-3, gravity=(0, 0, -g_eff),
                    fluid=fluid)
    st = State.spheres(np.zeros((1, 3)), d / 2, RHO_G, vel=np.array([[0.0, 0.0, vz0]]),
                       omega=np.array([omega0]))
    eng = Engine(st, p, threads=1)
    eng.run(steps)
    return eng


def fluid_row(mu=MU, rho_w=RHO_W, fh=1.0):
    return np.array([[3 * math.pi * mu * fh, rho_w / mu, 8 * math.pi * mu]])


G_WET = G * (1 - RHO_W / RHO_G)   # Archimedes


def test_terminal_velocity_of_one_bead_matches_schiller_naumann():
    # 1 mm glass in water: v_t from m g (1 - rho_w/rho_g) = F_SN(v_t), solved
    # here by brentq; the engine's grain starts at rest and relaxes with rate
    # ~ g'/v_t = 40 1/s: after 0.4 s (16 relaxation times) it is within 1e-6
    vt = terminal(MASS * G_WET)
    eng = falling_grain(fluid_row(), G_WET)
    vz = -eng.state.vel[0, 2]
    assert vz == pytest.approx(vt, rel=1e-5)
    re = RHO_W * vt * D / MU
    assert 100 < re < 200   # the brief: a 1 mm glass bead settling alone has Re ~ 100
    assert W.terminal_velocity(D, RHO_G, RHO_W, MU, G) == pytest.approx(vt, rel=1e-9)


def test_terminal_velocity_from_above_and_in_the_stokes_regime():
    # thrown down at 3 v_t it slows to v_t (Re up to ~450 on the way)
    vt = terminal(MASS * G_WET)
    eng = falling_grain(fluid_row(), G_WET, vz0=-3 * vt)
    assert -eng.state.vel[0, 2] == pytest.approx(vt, rel=1e-5)
    # viscous oil (mu = 0.5 Pa s): Re_t ~ 1e-3, nearly Stokes v = W / (3 pi mu d);
    # relaxation time m / (3 pi mu d) = 0.28 ms, dt well below it
    vt_oil = terminal(MASS * G_WET, mu=0.5)
    assert vt_oil == pytest.approx(MASS * G_WET / (3 * math.pi * 0.5 * D), rel=2e-2)
    eng = falling_grain(fluid_row(mu=0.5), G_WET, dt=2e-6, steps=3000)
    assert -eng.state.vel[0, 2] == pytest.approx(vt_oil, rel=1e-6)


def test_stokes_torque_spins_a_grain_down_exponentially():
    # I dw/dt = -8 pi mu r^3 w  ->  w(t) = w0 exp(-t / tau), tau = I / (8 pi mu r^3)
    # = 0.4 m r^2 / (8 pi mu r^3) = 41.7 ms; the explicit kick's relative
    # error per step is O((dt/tau)^2) = 6e-10 at dt = 1e-6 s: ~6e-6 over 1e4 steps
    r = D / 2
    tau = 0.4 * MASS * r**2 / (8 * math.pi * MU * r**3)
    dt, steps = 1e-6, 10000
    eng = falling_grain(fluid_row(), 0.0, omega0=(0.0, 0.0, 100.0), dt=dt, steps=steps)
    assert eng.state.omega[0, 2] == pytest.approx(100.0 * math.exp(-dt * steps / tau), rel=2e-5)


def _rz_exponent_reference(re_t):
    """Garside & Al-Dibouni (1977): (5.1 - n) / (n - 2.7) = 0.1 Re_t^0.9, solved for n."""
    return brentq(lambda n: (5.1 - n) - 0.1 * re_t**0.9 * (n - 2.7), 2.7, 5.1)


def test_hindered_settling_velocity_is_richardson_zaki():
    vt = terminal(MASS * G_WET)
    n = _rz_exponent_reference(RHO_W * vt * D / MU)
    assert W.rz_exponent(RHO_W * vt * D / MU) == pytest.approx(n, rel=1e-12)
    assert 2.7 < n < 3.2  # Re_t ~ 150: between the inertial 2.7 and the viscous 5.1 (Re_t -> 0)
    for phi in (0.3, 0.6):
        fh = W.hindered_factor(phi, D, RHO_G, RHO_W, MU, G)
        # the factor makes the grain settle at v_t (1 - phi)^n in the engine
        eng = falling_grain(fluid_row(fh=fh), G_WET, dt=2e-5, steps=5000)
        assert -eng.state.vel[0, 2] == pytest.approx(vt * (1 - phi) ** n, rel=1e-5)
        # and it is not the Stokes-regime factor (1 - phi)^-n: the drag is nonlinear
        assert fh > 1.5 * (1 - phi) ** -n


SCENE = """
name = "wet"
[container]
kind = "cylinder"
diameter = 0.004
[grains]
count = 3
diameter = 0.001
density = 2500.0
[contact]
kn = 5000.0
restitution = 0.5
friction = 0.0
"""


def _scene(water=""):
    return scene_from_dict(tomllib.loads(SCENE + water))


@pytest.mark.parametrize("n_stack", [1, 3])
def test_buoyancy_scales_the_static_overlaps_by_archimedes(n_stack):
    # a column of n grains on the tube's axis, on the floor: the linear
    # spring under grain k (from the top, 1-based) holds k buoyant weights,
    # overlap_k = k m g (1 - rho_w/rho_g) / kn; dry: the same without the factor
    def overlaps(water):
        sc = _scene(water)
        p = W.wet_params(sc.engine_params(), sc, sc.water)
        z = 0.5 * D + D * np.arange(n_stack)
        st = State.spheres(np.c_[np.zeros(n_stack), np.zeros(n_stack), z], D / 2, RHO_G)
        eng = Engine(st, p, threads=1)
        eng.run(40000)   # damped (e = 0.5): the oscillation decays in ~0.1 ms
        zz = np.sort(eng.state.pos[:, 2])
        return np.r_[D / 2 - zz[0], D - np.diff(zz)]   # floor, then pairs bottom-up

    dry = overlaps("")
    wet = overlaps("[water]\nbuoyancy = true\n")
    k = np.arange(n_stack, 0, -1)
    assert dry == pytest.approx(k * MASS * G / 5000.0, rel=1e-6)
    assert wet == pytest.approx(k * MASS * G * (1 - RHO_W / RHO_G) / 5000.0, rel=1e-6)
    assert wet / dry == pytest.approx(1 - 998.0 / 2500.0, rel=1e-6)


def test_every_switch_off_leaves_the_params_as_they_are():
    sc = _scene("[water]\ndensity = 1000.0\n")
    p = sc.engine_params()
    assert W.wet_params(p, sc, sc.water) is p
    assert "[water]" in sc.to_toml() and "[water]" not in _scene().to_toml()


@pytest.mark.parametrize("table, match", [
    ("density = -5.0", "key 'density' is -5; expected > 0"),
    ("viscosity = 0.0", "key 'viscosity' is 0; expected > 0"),
    ('drag = "stokes"', "key 'drag' is 'stokes'; expected one of 'none', 'schiller_naumann'"),
    ("hindered = true", "key 'hindered' is true with drag = 'none'"),
    ("buoyancy = true\ndensity = 2600.0", "'density' = 2600 kg/m.3 is not below grains.density"),
    ("level = 0.02", "unknown key 'level'"),
    ('buoyancy = "yes"', "key 'buoyancy' must be true or false"),
])
def test_bad_water_input_is_one_clear_line(table, match):
    with pytest.raises(InputError, match=match) as exc:
        scene_from_dict(tomllib.loads(SCENE + "[water]\n" + table + "\n"), "s.toml")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("s.toml: table [water]")


def test_drag_too_stiff_for_the_time_step_is_named():
    # mu = 50 Pa s on a 1 mm grain: the Stokes torque relaxes w at
    # 8 pi mu r^3 / I = 1.2e6 1/s; dt = t_c/50 ~ 8e-7 s gives dt x rate ~ 1 > 0.1
    sc = _scene('[water]\nviscosity = 50.0\ndrag = "schiller_naumann"\n')
    stiff = r"water: the drag .* too stiff for time.dt .* lower water.viscosity"
    with pytest.raises(NumericalError, match=stiff):
        W.wet_params(sc.engine_params(), sc, sc.water)
    # the engine checks the table it is given, at the particles' speeds
    p = sc.engine_params().with_(fluid=fluid_row(mu=50.0))
    st = State.spheres(np.array([[0.0, 0.0, 0.6e-3]]), D / 2, RHO_G)
    with pytest.raises(NumericalError, match=stiff):
        Engine(st, p, threads=1)


# ------------------------------------------------------- freeze–thaw, end to end
N_TINY = 120
FT_SCENE = """
name = "ft_water"
seed = 3
[container]
kind = "cylinder"
diameter = 0.006
[grains]
count = {n}
diameter = 0.001
density = 2500.0
[contact]
kn = 5000.0
restitution = 0.5
friction = 0.5
[freeze_thaw]
cycles = 1
pile = "pile.npz"
freeze_steps = 1000
hold_steps = 200
thaw_steps = 800
ramp_chunk = 100
settle_chunk = 1000
settle_max_steps = 6000
settle_ke = 1e-4
bulk_margin = 1.0
threads = 1
"""


@pytest.fixture(scope="module")
def tiny_pile(tmp_path_factory):
    from conftest import collapsed_lattice_pile

    from ftlab.sim.io import save_snapshot

    d = tmp_path_factory.mktemp("wetpile")
    sc = scene_from_dict(tomllib.loads(FT_SCENE.format(n=N_TINY)))
    save_snapshot(d / "pile.npz", collapsed_lattice_pile(sc, N_TINY, 3e-3))
    return d


def _run(pile_dir, name, water):
    from ftlab.sim import freeze_thaw as FT

    p = pile_dir / f"{name}.toml"
    p.write_text(FT_SCENE.format(n=N_TINY) + water)
    FT.run_protocol(p, pile_dir / name, quiet=True)
    with open(pile_dir / name / "cycles.csv") as f:
        rows = list(csv.DictReader(f))
    timing = {"wall_s", "cpu_s"} | {k for k in rows[0] if k.startswith("t_")}
    return [{k: v for k, v in r.items() if k not in timing} for r in rows]


def test_water_off_is_bit_identical_and_on_changes_the_settle(tiny_pile):
    dry = _run(tiny_pile, "dry", "")
    off = _run(tiny_pile, "off", "[water]\ndensity = 998.0\nviscosity = 1.0e-3\n")
    # the same cycles.csv, every digit (timings aside)
    assert off == dry
    wet = _run(tiny_pile, "wet", '[water]\nbuoyancy = true\ndrag = "schiller_naumann"\n'
                                 "hindered = true\n")
    # the void phase is dry in both: the pile at the thaw's end is the same
    # (the rise too); the settle differs (buoyancy and drag act there only)
    assert wet[1]["rise_mm"] == dry[1]["rise_mm"]
    assert wet[1]["eta_bulk"] != dry[1]["eta_bulk"]
    assert int(wet[1]["n_grains"]) == N_TINY
