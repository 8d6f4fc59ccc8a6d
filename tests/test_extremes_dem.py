"""Numerical stability at the extremes, the DEM engine, scenes and pile preparation: the rows of
docs/stability.md that no other test pins.

Each test drives ftlab to one extreme and asserts either a number against an
independent reference (analytic, conservation, the renderer's geometric
truth) or the specific error / quality flag ftlab must give there. Tests
marked ``xfail(strict=True)`` state how ftlab *should* behave where it does
not yet (reported to the lead). Small on purpose.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftlab.errors import InputError, NumericalError
from ftlab.sim.engine import Container, Engine, Params, collision_time
from ftlab.sim.state import State

D = 1e-3  # grain diameter, m
RHO = 2500.0  # glass, kg/m^3
M = RHO * math.pi / 6 * D**3
KN = 5000.0  # N/m, the reference scene's contact
FREE = Container(kind="none")


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test





@pytest.mark.parametrize("kw,message", [
    (dict(dt=0.0), r"engine params: dt = 0\.0, expected a positive time step in s"),
    (dict(kn=0.0), r"engine params: kn must be > 0"),
    (dict(mu=-0.1), r"engine params: mu must be >= 0"),
    (dict(restitution=-0.1), r"engine params: restitution must be in \[0, 1\]"),
], ids=["dt_zero", "kn_zero", "mu_negative", "restitution_negative"])


def test_impossible_engine_settings_are_refused_by_name(kw, message):
    # Zero time step, zero stiffness, negative friction or restitution are
    # user errors: a one-line InputError naming the setting, before any step.
    base = dict(container=FREE, dt=1e-6, skin=1e-4)
    base.update(kw)
    with pytest.raises(InputError, match=message):
        Params.make(**base)


def _head_on(e, dt, v=0.1, nsteps=None, **kw):
    """Two grains approaching at +-v from just apart; returns the measured
    restitution (separation speed / approach speed) and the state."""
    st = State.spheres([[0, 0, 0], [D * 1.00001, 0, 0]], D / 2, RHO, vel=[[v, 0, 0], [-v, 0, 0]])
    p = Params.make(container=FREE, dt=dt, skin=0.15 * D, restitution=e, gravity=(0, 0, 0), mu=0.0, **kw)
    eng = Engine(st, p)
    eng.run(nsteps)
    return (st.vel[1, 0] - st.vel[0, 0]) / (2 * v), st


def test_tiny_time_step_still_gives_the_analytic_restitution():
    # dt = t_c / 5000 (100 x smaller than the default t_c/50): no round-off
    # trouble; the linear spring-dashpot's continuous-time restitution
    # e = exp(-pi zeta / sqrt(1 - zeta^2)) = 0.5 comes back to 2e-4
    # (error ~ dt; measured 7e-5).
    tc = float(collision_time(KN, M / 2, 0.5))
    e, st = _head_on(0.5, tc / 5000, nsteps=4 * 5000)
    assert e == pytest.approx(0.5, abs=2e-4)
    assert np.isfinite(st.pos).all()


def test_restitution_near_zero_and_exactly_one():
    # e = 1e-6 (nearly perfectly plastic): the pair ends nearly at rest
    # relative to each other (reference: e = 1e-6 -> separation speed 1e-7 m/s);
    # e = 1 (no damping): energy conserved, the pair separates at the
    # approach speed (reference: elastic collision) within the O(dt^2)
    # integration error at t_c/50.
    tc = float(collision_time(KN, M / 2, 1e-6))
    e0, st0 = _head_on(1e-6, tc / 50, nsteps=200)
    assert abs(e0) < 1e-3 and np.isfinite(st0.vel).all()
    tc = float(collision_time(KN, M / 2, 1.0))
    e1, _ = _head_on(1.0, tc / 50, nsteps=200)
    assert e1 == pytest.approx(1.0, abs=1e-4)


def test_restitution_exactly_zero_has_a_sane_time_step_limit():
    # Reference: velocity Verlet on the undamped spring is stable only for
    # omega0 dt < 2, i.e. dt < 2 sqrt(m*/kn) = 1.44e-5 s here; damping only
    # lowers that bound. dt = 1e-3 s must be refused at construction, naming time.dt.
    st = State.spheres([[0, 0, 0], [D * 1.00001, 0, 0]], D / 2, RHO)
    with pytest.raises(NumericalError, match=r"time\.dt"):
        Engine(st, Params.make(container=FREE, dt=1e-3, skin=0.15 * D, restitution=0.0,
                               gravity=(0, 0, 0)))


def test_unstable_bond_error_gives_a_time_step_that_works():
    # Reference: velocity Verlet on a spring k between masses m is stable
    # only for omega dt < 2, omega = sqrt(k / m*). The error raised for the
    # unstable bond (pinned in test_sim_engine.py::
    # test_unstable_bond_detected_by_energy_growth) names a safe time.dt; a
    # run at that dt must then go through.
    import re

    k = (4 / 1e-6) ** 2 * M / 2  # omega = 4e6 1/s: stable only for dt < 5e-7 s

    def run(dt):
        st = State.spheres([[0, 0, 0], [3 * D, 0, 0]], D / 2, RHO)
        st.pos[1, 0] += 1e-6
        p = Params.make(container=FREE, dt=dt, skin=0.15 * D, mu=0.0, gravity=(0, 0, 0),
                        bonds=([0], [1], [k], [3 * D]), check_every=20)
        Engine(st, p).run(2000)
        return st

    # refused at construction now (the bond counts in the stability limit);
    # the energy-growth check stays as the backstop (test_sim_engine.py)
    with pytest.raises(NumericalError, match=r"time\.dt") as exc:
        run(1e-6)
    safe = float(re.search(r"safe value:? time\.dt = ([0-9.e+-]+) s", str(exc.value)).group(1))
    st = run(safe)
    # the bond oscillates about its rest length with the initial 1e-6 m stretch as amplitude
    assert abs(st.pos[1, 0] - st.pos[0, 0] - 3 * D) <= 1.01e-6


def test_grain_created_into_the_wall_is_refused_with_its_overlap():
    # A grain centred 0.3 d inside a tube of radius 5 d reaches 0.2 d into
    # the wall (reference: r - (R - x) = 0.5 d - 0.3 d), twice the allowed
    # 0.1 d; one centred outside the tube (x = R + 2 d) overlaps it by 2.5 d.
    # Both are refused before the first step (1 % overlap is pushed back in:
    # test_sim_engine.py::test_one_grain_and_grains_at_the_wall).
    R = 5 * D
    cyl = Container(kind="cylinder", radius=R, bottom=0.0)
    for x, msg in ((R - 0.3 * D, r"overlapping by 0\.2 of the smaller diameter \(2 x"),
                   (R + 2 * D, r"overlapping by 2\.5 of the smaller diameter \(25 x")):
        st = State.spheres([[x, 0, 2 * D]], D / 2, RHO)
        with pytest.raises(NumericalError, match=msg):
            Engine(st, Params.make(container=cyl, dt=5e-7, skin=0.15 * D)).run(1)
        assert st.step == 0


def test_zero_grains_run_and_stay_empty():
    # An empty state is legal for the engine: it steps (time advances by
    # nsteps * dt exactly) and its energy is exactly zero.
    st = State.spheres(np.zeros((0, 3)), D / 2, RHO)
    eng = Engine(st, Params.make(container=FREE, dt=1e-6, skin=0.15 * D))
    eng.run(10)
    assert st.n == 0 and st.step == 10
    assert st.time == pytest.approx(10 * 1e-6, rel=1e-12)
    assert eng.kinetic_energy() == 0.0 and eng.max_overlap() == 0.0


def test_zero_grain_scene_is_refused_by_name(tmp_path):
    # A user error: must be a one-line InputError naming grains.count.
    from ftlab.sim.pile import make_pile
    from ftlab.sim.scene import scene_from_dict

    d = {"name": "zero", "seed": 3, "container": {"kind": "cylinder", "diameter": 0.004},
         "grains": {"count": 0, "diameter": 0.001}}
    with pytest.raises(InputError, match="count"):
        make_pile(scene_from_dict(d, "zero"), out_dir=tmp_path / "run", quiet=True)
    assert not (tmp_path / "run").exists()  # refused before anything is written


def test_large_grain_count_lattice_is_exactly_at_rest():
    # 32 768 grains on a simple-cubic lattice 1.02 d apart, no gravity, no
    # velocity: no contact exists, so every force is zero and velocity
    # Verlet must leave the positions bit-for-bit unchanged (reference:
    # Newton's first law) -- the neighbour list must cope with the size.
    g = np.arange(32) * 1.02 * D
    P = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T.copy()
    st = State.spheres(P, D / 2, RHO)
    tc = float(collision_time(KN, M / 2, 0.5))
    eng = Engine(st, Params.make(container=FREE, dt=tc / 50, skin=0.15 * D, gravity=(0, 0, 0)))
    eng.run(20)
    assert st.n == 32 * 32 * 32
    np.testing.assert_array_equal(st.pos, P)
    assert eng.max_overlap() == 0.0 and eng.kinetic_energy() == 0.0


def test_tube_too_narrow_for_the_height_measure_is_refused_before_pouring(tmp_path):
    # Reference: the pile height is read in d x d cells whose centres lie
    # within R - d of the axis; the nearest centre is sqrt(2)/2 d out, so
    # R >= (1 + sqrt(2)/2) d = 1.707 d (a 3.414 mm tube for 1 mm grains).
    # A 3 mm tube must be refused before the pour, not after it.
    from ftlab.sim.pile import make_pile
    from ftlab.sim.scene import scene_from_dict

    d = {"name": "narrow", "seed": 1, "container": {"kind": "cylinder", "diameter": 0.003},
         "grains": {"count": 5, "diameter": 0.001}}
    with pytest.raises(InputError, match=r"diameter >= 0\.003414 m"):
        make_pile(scene_from_dict(d, "narrow"), out_dir=tmp_path / "run", quiet=True)
    assert not (tmp_path / "run").exists()
