"""Validation of the DEM engine against analytic results and conservation laws.

Units SI. Grains of d = 1 mm, glass (2500 kg/m^3), kn = 5000 N/m unless stated
(the LAMMPS reference scene's contact).
"""
import math

import numpy as np
import pytest

from ftlab.errors import InputError, NumericalError
from ftlab.sim.engine import Container, Engine, Params, collision_time, zeta_from_restitution
from ftlab.sim.state import State

from dem_reference import ReferenceEngine

D = 1e-3
RHO = 2500.0
M = RHO * math.pi / 6 * D**3
KN = 5000.0
FREE = Container(kind="none")


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def params(dt_div=50, e=0.5, container=FREE, meff=M / 2, g=(0, 0, 0), **kw):
    tc = float(collision_time(kw.get("kn", KN), meff, e))
    return Params.make(container=container, dt=tc / dt_div, skin=0.15 * D, restitution=e,
                       gravity=g, **kw)


def _gas(n_side=3, spacing=1.3, vscale=0.2, seed=0):
    rng = np.random.default_rng(seed)
    g = np.arange(n_side) * spacing * D
    pos = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T + 0.5 * spacing * D
    vel = vscale * rng.standard_normal(pos.shape)
    vel -= vel.mean(0)
    om = 200 * rng.standard_normal(pos.shape)
    return pos, vel, om


FLOOR = Container.box((0, 0, 0), (0.05, 0.05, 0.05), periodic=(True, True, False))
# the engines the analytic tests run against: the numba engine and its plain
# NumPy twin (tests/dem_reference.py); long runs of the slow twin are marked slow
ENGINES = {"numba": Engine, "reference": ReferenceEngine}
BOTH = pytest.mark.parametrize("engine", ["numba", "reference"])
BOTH_SLOW_TWIN = pytest.mark.parametrize(
    "engine", ["numba", pytest.param("reference", marks=pytest.mark.slow)])


def _on_floor(vx=0.0, mu=0.3, g=9.81, **kw):
    """One grain resting on the floor (its static overlap) sliding at vx."""
    return TestAnalytic().on_floor("numba", vx, mu, g, **kw)


class TestAnalytic:
    """Analytic results and conservation laws, on both engines (trackpy style)."""

    def head_on(self, engine, e, dt_div, v=0.1, **kw):
        """Two grains approaching at +-v, starting just apart; returns the
        measured restitution (separation speed / approach speed)."""
        st = State.spheres([[0, 0, 0], [D * 1.00001, 0, 0]], D / 2, RHO, vel=[[v, 0, 0], [-v, 0, 0]])
        eng = ENGINES[engine](st, params(dt_div, e, **kw))
        eng.run(4 * dt_div)
        return (st.vel[1, 0] - st.vel[0, 0]) / (2 * v)

    @BOTH
    @pytest.mark.parametrize("e", [0.05, 0.5, 0.99])
    def test_pair_restitution_converges_to_linear_model(self, engine, e):
        # Reference: a linear spring-dashpot with damping ratio zeta gives
        # e = exp(-pi zeta / sqrt(1 - zeta^2)) exactly in continuous time; the
        # integration error must shrink as dt does (the measured curve is in docs/sim.md).
        errs = [abs(self.head_on(engine, e, div) - e) for div in (10, 50, 200)]
        assert errs[2] < errs[0]
        assert errs[1] < 0.015   # dt = t_c/50: measured 0.0035 (e=0.05), 0.0072 (0.5), 3e-4 (0.99)
        assert errs[2] < 0.004   # dt = t_c/200

    @BOTH
    def test_wall_restitution_converges(self, engine):
        # Same law against a wall (m* = m): e from zeta, error shrinking with dt.
        errs = []
        for div in (10, 50, 200):
            st = State.spheres([[0, 0, 0.50001 * D]], D / 2, RHO, vel=[[0, 0, -0.1]])
            cont = Container(kind="cylinder", radius=5 * D, bottom=0.0)
            eng = ENGINES[engine](st, params(div, 0.5, container=cont, meff=M))
            eng.run(4 * div)
            errs.append(abs(st.vel[0, 2] / 0.1 - 0.5))
        assert errs[2] < errs[1] < errs[0]
        assert errs[2] < 3e-3

    @BOTH_SLOW_TWIN
    def test_energy_error_shrinks_as_dt_squared_without_damping(self, engine):
        # Reference: velocity Verlet is second order: with e = 1, mu = 0 the
        # largest energy error over a run of colliding grains (no drift, bounded)
        # shrinks ~4x per halving of dt at coarse steps (measured 5.0x from
        # t_c/10 to t_c/20; below t_c/40 single contact onsets dominate and the
        # fall is slower, ~2.5x per halving: docs/sim.md).
        box = Container.box((0, 0, 0), (3.9 * D,) * 3, periodic=(True, True, True))
        errs = []
        for div in (10, 20, 40):
            pos, vel, _ = _gas()
            st = State.spheres(pos, D / 2, RHO, vel=vel)
            eng = ENGINES[engine](st, params(div, 1.0, container=box, mu=0.0))
            E0 = eng.mechanical_energy()
            dev = []
            eng.run(40 * div * 20, callback=lambda en: dev.append(abs(en.mechanical_energy() - E0)),
                    every=40)
            errs.append(max(dev) / E0)
        assert errs[0] < 0.01
        assert 3.5 < errs[0] / errs[1] < 6.5
        assert errs[2] < 0.6 * errs[1]

    @BOTH
    def test_momentum_and_angular_momentum_conserved_in_free_collisions(self, engine):
        # Reference: pair forces are equal and opposite and the torques use lever
        # arms adding up to the centre distance, so P and L (orbital + spin) are
        # conserved to round-off with friction, damping and rolling friction on.
        pos, vel, om = _gas(spacing=1.05, vscale=0.3, seed=3)
        vel -= 0.2 * (pos - pos.mean(0)) / D  # converge on the centre: many collisions
        st = State.spheres(pos, D / 2, RHO, vel=vel, omega=om)

        def PL(s):
            P = (s.mass[:, None] * s.vel).sum(0)
            L = (np.cross(s.pos, s.mass[:, None] * s.vel) + s.inertia[:, None] * s.omega).sum(0)
            return P, L

        P0, L0 = PL(st)
        eng = ENGINES[engine](st, params(50, 0.5, mu=0.5, mu_roll=0.05))
        eng.run(3000)
        P1, L1 = PL(st)
        pscale = (st.mass[:, None] * np.abs(st.vel)).sum()
        lscale = np.abs(np.cross(st.pos, st.mass[:, None] * st.vel)).sum() + \
            np.abs(st.inertia[:, None] * st.omega).sum()
        assert np.abs(P1 - P0).max() < 1e-12 * pscale
        assert np.abs(L1 - L0).max() < 1e-11 * lscale
        assert eng.kinetic_energy() < 0.95 * 0.5 * (M * (vel**2).sum() + 0.4 * M * (D / 2) ** 2 * (om**2).sum())

    def on_floor(self, engine, vx=0.0, mu=0.3, g=9.81, **kw):
        r = D / 2
        dz = M * g / KN
        st = State.spheres([[0.025, 0.025, r - dz]], r, RHO, vel=[[vx, 0, 0]])
        p = params(50, 0.5, container=FLOOR, meff=M, g=(0, 0, -g), mu=mu, **kw)
        return st, ENGINES[engine](st, p)

    @BOTH
    def test_sliding_sphere_ends_rolling_at_five_sevenths(self, engine):
        # Reference: a sphere launched sliding (v0, no spin) on a plane with
        # Coulomb friction mu rolls without slip from t = 2 v0 / (7 mu g) on, at
        # v = 5/7 v0 (angular momentum about the contact point is conserved).
        v0, mu, g = 0.1, 0.3, 9.81
        st, eng = self.on_floor(engine, v0, mu, g)
        t_roll = 2 * v0 / (7 * mu * g)
        times, slip = [], []

        def rec(en):
            s = en.state
            h = s.pos[0, 2]
            times.append(s.time)
            slip.append(s.vel[0, 0] - s.omega[0, 1] * h)  # contact-point speed (w_y > 0 rolls +x)
            return False

        eng.run(int(2 * t_roll / eng.params.dt), callback=rec, every=20)
        slip = np.array(slip)
        k = np.argmax(np.abs(slip) < 0.01 * v0)
        assert abs(times[k] - t_roll) < 0.02 * t_roll
        assert st.vel[0, 0] == pytest.approx(5 / 7 * v0, rel=0.005)

    @BOTH
    def test_tangential_force_never_exceeds_coulomb_limit(self, engine):
        # Reference: Coulomb's law |F_t| <= mu |F_n| for the wall force on a
        # sliding sphere (F_wall = F_total - m g), checked at every step.
        mu = 0.3
        st, eng = self.on_floor(engine, 0.2, mu)
        worst = []

        def rec(en):
            f = en.forces[0] - M * np.array([0, 0, -9.81])
            worst.append(math.hypot(f[0], f[1]) - mu * abs(f[2]) * (1 + 1e-9))
            return False

        eng.run(3000, callback=rec, every=1)
        assert max(worst) <= 0.0

    @BOTH_SLOW_TWIN
    def test_rolling_friction_decelerates_at_five_sevenths_mu_r_g(self, engine):
        # Reference: a sphere rolling without slip against a constant rolling
        # torque mu_r r m g decelerates at a = mu_r g r^2 / (r^2 + I/m) = 5/7 mu_r g.
        mur, g, v0 = 0.02, 9.81, 0.05
        st, eng = self.on_floor(engine, v0, 0.5, g, mu_roll=mur)
        st.omega[0, 1] = v0 / st.pos[0, 2]
        t = 0.1
        eng.run(int(t / eng.params.dt))
        a = (v0 - st.vel[0, 0]) / st.time
        assert a == pytest.approx(5 / 7 * mur * g, rel=0.02)


def test_zeta_formula_inverse():
    # e = exp(-pi z / sqrt(1 - z^2)) inverted in closed form.
    for e in (0.1, 0.5, 0.9):
        z = float(zeta_from_restitution(e))
        assert math.exp(-math.pi * z / math.sqrt(1 - z * z)) == pytest.approx(e, rel=1e-12)


def test_drag_and_bond_and_kind_gravity():
    # Reference: F = -c m v gives v(t) = v0 exp(-c t); a harmonic bond of
    # stiffness k between equal masses oscillates at omega = sqrt(2 k / m);
    # a kind with zero gravity does not fall.
    st = State.spheres([[0, 0, 0], [5 * D, 0, 0], [0, 5 * D, 0]], D / 2, RHO,
                       vel=[[0.1, 0, 0], [0, 0, 0], [0, 0, 0]], kind=[0, 1, 1])
    c = 50.0
    p = Params.make(container=FREE, dt=1e-6, skin=0.15 * D, n_kinds=2, mu=0.0,
                    gravity=[[0, 0, 0], [0, 0, 0]], drag=np.array([c, 0.0, 0.0]))
    eng = Engine(st, p)
    eng.run(2000)
    assert st.vel[0, 0] == pytest.approx(0.1 * math.exp(-c * st.time), rel=1e-5)
    # bond between rows 1 and 2, stretched by 10 %, kind 1 weightless, kind 0 falls
    k = 1.0
    r0 = 5 * D * math.sqrt(2)
    st2 = State.spheres([[0, 0, 0], [5 * D, 0, 0], [0, 5 * D, 0]], D / 2, RHO, kind=[0, 1, 1])
    st2.pos[2, 1] += 0.1 * r0 / math.sqrt(2)
    st2.pos[2, 0] -= 0.1 * r0 / math.sqrt(2)
    p2 = p.with_(drag=None, gravity=[[0, 0, -9.81], [0, 0, 0]], bonds=([1], [2], [k], [r0]))
    eng2 = Engine(st2, p2)
    period = 2 * math.pi / math.sqrt(2 * k / M)
    ext = []
    eng2.run(int(period / p2.dt), callback=lambda en: ext.append(
        np.linalg.norm(en.state.pos[1] - en.state.pos[2]) - r0), every=10)
    ext = np.array(ext)
    crossings = np.nonzero(np.diff(np.sign(ext)) != 0)[0]
    assert len(crossings) == 2  # two zero crossings per period
    assert ext[-1] == pytest.approx(0.1 * r0, rel=0.01)
    assert st2.pos[1, 2] == 0.0 and st2.pos[0, 2] == pytest.approx(-0.5 * 9.81 * st2.time**2, rel=1e-6)


def test_drag_split_translation_rotation():
    # Reference: with (N, 2) drag, F = -c m v and M = -c_r I w separately:
    # v(t) = v0 exp(-c t) and w(t) = w0 exp(-c_r t); c_r = 0 leaves the spin
    # untouched (LAMMPS fix viscous). An (N, 2) array with equal columns is
    # the (N,) array bit for bit.
    def run(drag):
        st = State.spheres([[0, 0, 0], [5 * D, 0, 0]], D / 2, RHO, vel=[[0.1, 0, 0], [0, 0.1, 0]])
        st.omega[:] = [[0, 0, 30.0], [0, 0, 30.0]]
        p = Params.make(container=FREE, dt=1e-6, skin=0.15 * D, mu=0.0, gravity=[[0, 0, 0]], drag=drag)
        Engine(st, p).run(2000)
        return st

    c = 50.0
    st = run(np.array([[c, 0.0], [c, 2 * c]]))
    t = st.time
    assert st.vel[0, 0] == pytest.approx(0.1 * math.exp(-c * t), rel=1e-5)
    assert st.omega[0, 2] == 30.0                      # no rotational drag: exactly kept
    assert st.vel[1, 1] == pytest.approx(0.1 * math.exp(-c * t), rel=1e-5)
    assert st.omega[1, 2] == pytest.approx(30.0 * math.exp(-2 * c * t), rel=1e-5)
    a, b = run(np.array([c, 2 * c])), run(np.array([[c, c], [2 * c, 2 * c]]))
    assert np.array_equal(a.vel, b.vel) and np.array_equal(a.omega, b.omega) and np.array_equal(a.pos, b.pos)
    with pytest.raises(InputError, match="drag has shape"):
        run(np.zeros((2, 3)))


def test_gravity_scale_per_particle():
    # Reference: free fall z = -s g t^2 / 2 for a particle whose weight is
    # scaled by s (the LAMMPS peer's per-void weight m_w g); s = 1 for all
    # is the unscaled engine bit for bit
    def run(gs):
        st = State.spheres([[0, 0, 0], [5 * D, 0, 0]], D / 2, RHO)
        p = Params.make(container=FREE, dt=1e-6, skin=0.15 * D, mu=0.0, gravity=[[0, 0, -9.81]],
                        gravity_scale=gs)
        Engine(st, p).run(1000)
        return st

    st = run(np.array([1.0, 0.25]))
    t = st.time
    assert st.pos[0, 2] == pytest.approx(-0.5 * 9.81 * t * t, rel=1e-9)
    assert st.pos[1, 2] == pytest.approx(-0.5 * 0.25 * 9.81 * t * t, rel=1e-9)
    a, b = run(None), run(np.ones(2))
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)
    with pytest.raises(InputError, match="gravity_scale"):
        run(np.ones(3))


def test_history_survives_list_rebuilds():
    # Reference: the same motion with a list rebuilt almost every step (tiny
    # skin) and rarely (large skin): the shear histories carried across
    # rebuilds must give the same trajectory (to round-off).
    out = []
    for skin in (1e-4 * D, 0.4 * D):
        st, eng = _on_floor(0.1, 0.3)
        extra = State.spheres([[0.025 + D, 0.025, 0.5 * D]], D / 2, RHO, vel=[[-0.05, 0, 0]])
        st = st.concat(extra)
        eng = Engine(st, eng.params.with_(skin=skin))
        eng.run(4000)
        out.append((st.pos.copy(), st.omega.copy(), eng.stats["list_builds"]))
    assert out[0][2] > 20 * out[1][2]
    assert np.allclose(out[0][0], out[1][0], rtol=0, atol=1e-12)
    assert np.allclose(out[0][1], out[1][1], rtol=1e-9, atol=1e-9)


def test_split_runs_are_bit_identical_and_deterministic():
    # Reference: run(a) + run(b) is the same computation as run(a + b); the
    # same input and thread count give the same bits.
    def go(split):
        pos, vel, om = _gas(spacing=1.05, vscale=0.3, seed=5)
        st = State.spheres(pos, D / 2, RHO, vel=vel, omega=om)
        eng = Engine(st, params(50, 0.5, mu=0.5), threads=2)
        for n in split:
            eng.run(n)
        return st.pos.copy(), st.vel.copy()

    a, b, c = go([900]), go([300, 600]), go([900])
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert np.array_equal(a[0], c[0])


def test_set_radii_growth_beyond_skin_keeps_list_valid():
    # Reference: two grains 1.5 skin apart; growing both radii by a skin
    # makes them overlap by 0.5 skin; the force must be kn * overlap.
    skin = 0.15 * D
    st = State.spheres([[0, 0, 0], [D + 1.5 * skin, 0, 0]], D / 2, RHO)
    eng = Engine(st, params(50, 0.5, mu=0.0))
    eng.run(1)
    assert np.abs(eng.forces).max() == 0.0
    eng.set_radii(st.radius + skin)
    f = eng.forces
    assert f[0, 0] == pytest.approx(-KN * 0.5 * skin, rel=1e-9)


def test_periodic_collision_across_the_boundary():
    # Reference: restitution and momentum conservation hold for a pair that
    # touches through a periodic face (minimum image).
    L = 6 * D
    box = Container.box((0, 0, 0), (L, L, L), periodic=(True, True, True))
    st = State.spheres([[0.2 * D, L / 2, L / 2], [L - 0.80001 * D, L / 2, L / 2]], D / 2, RHO,
                       vel=[[-0.1, 0, 0], [0.1, 0, 0]])
    eng = Engine(st, params(200, 0.5, container=box))
    eng.run(800)
    assert (st.vel[0, 0] - st.vel[1, 0]) / 0.2 == pytest.approx(0.5, abs=5e-3)
    assert abs(st.vel[:, 0].sum()) < 1e-15


def test_hertz_restitution_nearly_speed_independent():
    # Reference: with the Hertz-Mindlin (Tsuji-type) damping c ~ delta^1/4
    # the restitution does not depend on the impact speed (Tsuji et al. 1992).
    es = []
    for v in (0.02, 0.5):
        st = State.spheres([[0, 0, 0], [D * 1.00001, 0, 0]], D / 2, RHO, vel=[[v, 0, 0], [-v, 0, 0]])
        p = Params.make(container=FREE, dt=2e-8, skin=0.15 * D, model="hertz", kn=1e8,
                        restitution=0.5, mu=0.0, gravity=(0, 0, 0))
        eng = Engine(st, p)
        eng.run(6000)
        es.append((st.vel[1, 0] - st.vel[0, 0]) / (2 * v))
    assert es[0] == pytest.approx(es[1], rel=0.01)
    assert es[0] == pytest.approx(0.5, abs=0.06)


# ------------------------------------------------------------ stability


def test_time_step_above_limit_is_refused_with_safe_value():
    st = State.spheres([[0, 0, 0]], D / 2, RHO)
    tc = float(collision_time(KN, M / 2, 0.5))
    with pytest.raises(NumericalError, match=r"time\.dt.*safe value"):
        Engine(st, Params.make(container=FREE, dt=tc / 3, skin=0.15 * D))


def test_unstable_bond_detected_by_energy_growth(monkeypatch):
    # A bond far stiffer than the time step allows (omega dt = 4 > 2, while
    # velocity Verlet needs omega dt < 2): refused at construction, naming
    # time.dt; and should the static check miss an instability (here it is
    # switched off), the energy check must stop it within a few check
    # intervals, before NaN.
    import ftlab.sim.engine as engine_mod

    def make():
        st = State.spheres([[0, 0, 0], [3 * D, 0, 0]], D / 2, RHO)
        st.pos[1, 0] += 1e-6
        p = Params.make(container=FREE, dt=dt, skin=0.15 * D, mu=0.0, gravity=(0, 0, 0),
                        bonds=([0], [1], [k], [3 * D]), check_every=20)
        return st, p

    dt = 1e-6
    k = (4 / dt) ** 2 * M / 2
    st, p = make()
    with pytest.raises(NumericalError, match=r"time\.dt = 1e-06 s is above the stability limit"):
        Engine(st, p)
    real = engine_mod.stable_dt
    monkeypatch.setattr(engine_mod, "stable_dt", lambda params, state: (real(params, state)[0], np.inf))
    st, p = make()
    eng = Engine(st, p)
    with pytest.raises(NumericalError, match="energy grew"):
        eng.run(2000)
    assert st.step <= 200 and np.isfinite(st.pos).all()


def test_soft_springs_overlap_limit_named():
    # Very soft contact (kn = 0.05 N/m): a grain dropped on the floor sinks
    # beyond max_overlap: the error names the setting.
    st = State.spheres([[0.025, 0.025, 0.6 * D]], D / 2, RHO, vel=[[0, 0, -0.3]])
    p = Params.make(container=FLOOR, dt=1e-4, skin=0.15 * D, kn=0.05, gravity=(0, 0, -9.81))
    eng = Engine(st, p)
    with pytest.raises(NumericalError, match="max_overlap"):
        eng.run(200000)
    assert np.isfinite(st.pos).all()


def test_very_stiff_springs_and_extreme_friction_stay_finite():
    # kn = 5e7 N/m (1e4 x the reference) with dt = t_c/50, mu = 0 and mu = 1e6:
    # e still matches, and a huge mu makes a sliding sphere stick (no NaN).
    assert TestAnalytic().head_on("numba", 0.5, 200, kn=5e7) == pytest.approx(0.5, abs=3e-3)
    st, eng = _on_floor(0.1, 1e6)
    eng.run(3000)
    assert np.isfinite(st.pos).all()
    assert abs(st.vel[0, 0] - st.omega[0, 1] * st.pos[0, 2]) < 1e-3
    st0, eng0 = _on_floor(0.1, 0.0)
    eng0.run(3000)
    assert st0.vel[0, 0] == pytest.approx(0.1, rel=1e-9) and np.abs(st0.omega).max() == 0.0


def test_overlapping_creation_refused_and_moderate_overlap_relaxes():
    st = State.spheres([[0, 0, 0], [0.5 * D, 0, 0]], D / 2, RHO)
    with pytest.raises(NumericalError, match="created overlapping"):
        Engine(st, params(50, 0.5)).run(1)
    # 5 % overlap (below the 10 % limit): the grains pop apart, energy from the spring
    st = State.spheres([[0, 0, 0], [0.95 * D, 0, 0]], D / 2, RHO)
    eng = Engine(st, params(50, 1.0, mu=0.0))
    E0 = eng.mechanical_energy()
    eng.run(500)
    assert st.vel[1, 0] > 0 and eng.max_overlap() == 0.0
    assert eng.kinetic_energy() == pytest.approx(E0, rel=5e-3)


def test_one_grain_and_grains_at_the_wall():
    # One grain falling freely in a tube: z(t) = z0 - g t^2 / 2 exactly
    # (velocity Verlet is exact for constant force).
    cyl = Container(kind="cylinder", radius=5 * D, bottom=0.0)
    st = State.spheres([[0, 0, 20 * D]], D / 2, RHO)
    eng = Engine(st, params(50, 0.5, container=cyl, g=(0, 0, -9.81)))
    eng.run(1000)
    assert st.pos[0, 2] == pytest.approx(20 * D - 0.5 * 9.81 * st.time**2, rel=1e-12)
    # grains created touching the cylinder wall (overlap 1 % d) are pushed in
    R = 5 * D
    st = State.spheres([[R - 0.49 * D, 0, 2 * D], [0, -(R - 0.49 * D), 4 * D]], D / 2, RHO)
    eng = Engine(st, params(50, 0.5, container=cyl, meff=M))
    eng.run(400)
    rho = np.hypot(st.pos[:, 0], st.pos[:, 1])
    assert (rho + D / 2 <= R).all() and (np.abs(st.vel[:, :2]).max() > 0)


def test_params_validation_messages():
    with pytest.raises(InputError, match="restitution"):
        Params.make(container=FREE, dt=1e-6, skin=1e-4, restitution=1.5)
    with pytest.raises(InputError, match="shape"):
        Params.make(container=FREE, dt=1e-6, skin=1e-4, n_kinds=2, kn=np.ones((3, 3)))


def test_from_state_with_added_particles_keeps_contact_histories():
    # Reference: exporting the state (histories keyed by particle ids), adding
    # a far-away particle of another kind and rebuilding the engine must
    # continue the sliding/rolling grain pair exactly as the uninterrupted run
    # (to round-off: the new list orders pairs differently).
    def setup():
        st, eng = _on_floor(0.0, 0.3)
        # a second grain resting on top of the first, slightly off-centre:
        # a lasting frictional contact while it rolls off
        dx = 0.3 * D
        other = State.spheres([[0.025 + dx, 0.025, st.pos[0, 2] + 0.99999 * math.sqrt(D * D - dx * dx)]],
                              D / 2, RHO)
        return st.concat(other), eng.params

    st, p = setup()
    ref = Engine(st, p)
    ref.run(3000)
    ref_pos = st.pos.copy()
    st2, p2 = setup()
    e2 = Engine(st2, p2)
    e2.run(1500)
    exported = e2.state
    assert len(exported.pair_ids) >= 1  # the two grains touch, with friction
    far = State.spheres([[0.01, 0.01, 0.03]], D / 4, 1000.0, kind=0)
    bigger = exported.concat(far)
    e3 = Engine.from_state(bigger, p2)
    e3.run(1500)
    assert np.abs(bigger.pos[:2] - ref_pos).max() < 1e-12


def test_kinds_that_do_not_collide_pass_through_each_other():
    # Ground truth constructed here: kinds 0 and 1 touch, 1 and 1 do not.
    # Two kind-1 grains overlapping by 10 % of d feel no force at all (not
    # even listed as neighbours); the same pair as kinds 0-1 is pushed apart
    # with F = kn delta (linear law at rest, no damping force).
    delta = 0.1 * D
    x = [[0, 0, 0], [D - delta, 0, 0]]
    coll = np.array([[True, True], [True, False]])
    for kinds, f_expected in (([1, 1], 0.0), ([0, 1], KN * delta)):
        st = State.spheres(x, D / 2, RHO, kind=np.array(kinds))
        p = params(n_kinds=2, collide=coll, overlap_limit=0.5)
        eng = Engine(st, p)
        f = eng.forces
        assert f[0, 0] == pytest.approx(-f_expected, rel=1e-12, abs=1e-15)
        assert f[1, 0] == pytest.approx(f_expected, rel=1e-12, abs=1e-15)
        assert (len(eng.contacts()[0]) == 0) == (f_expected == 0.0)  # not even listed
    with pytest.raises(InputError, match="collide must be a symmetric"):
        params(n_kinds=2, collide=np.array([[True, False], [True, True]]))


def _shuffled_box_of_grains(n_side=4, seed=5):
    """Grains on a jittered lattice in a cylinder, rows in random order,
    random velocities and spins: collisions with friction and walls."""
    rng = np.random.default_rng(seed)
    pos, vel, om = _gas(n_side=n_side, spacing=1.05, vscale=0.3, seed=seed)
    pos[:, :2] -= pos[:, :2].mean(0)
    pos[:, 2] += 0.6 * D
    perm = rng.permutation(len(pos))
    return State.spheres(pos[perm], D / 2, RHO, vel=vel[perm], omega=om[perm])


def test_spatial_sort_changes_rows_not_physics():
    # Reference: the same run without sorting. Sorting permutes rows (ids
    # travel along) and must leave every particle's trajectory unchanged up
    # to round-off in the summation order (tolerance 1e-9 d after 1500 steps
    # of collisions with friction, walls, a bond and per-particle drag).
    cont = Container(kind="cylinder", radius=3 * D, bottom=0.0)
    runs = {}
    for every in (0, 100):
        st = _shuffled_box_of_grains()
        n = st.n
        lo, hi = int(np.argmin(st.id)), int(np.argmax(st.id))  # bond ids 0 and n-1
        drag = np.where(st.id % 3 == 0, 20.0, 0.0)
        p = params(container=cont, g=(0, 0, -9.81), mu=0.5, drag=drag,
                   bonds=([lo], [hi], [50.0], [float(np.linalg.norm(st.pos[lo] - st.pos[hi]))]))
        eng = Engine(st, p, sort_every=every)
        eng.run(1500)
        byid = np.argsort(st.id)
        runs[every] = (st.pos[byid].copy(), st.vel[byid].copy(), eng)
        assert st.n == n
    (p0, v0, _), (p1, v1, e1) = runs[0], runs[100]
    assert np.abs(p1 - p0).max() < 1e-9 * D
    assert np.abs(v1 - v0).max() < 1e-6 * np.abs(v0).max()
    # and the rows really are in cell order now, the bond still on ids 0 and n-1
    s = e1.state
    cell = 2 * s.radius.max() + e1.params.skin
    from ftlab.sim.state import spatial_order
    assert (spatial_order(s.pos, cell) == np.arange(s.n)).sum() > 0.9 * s.n
    i, j = e1.params.bonds[0][0], e1.params.bonds[1][0]
    assert {int(s.id[i]), int(s.id[j])} == {0, s.n - 1}
    assert e1.params.drag[np.argsort(s.id)][::3].min() == 20.0


def test_sort_every_must_be_non_negative():
    st = _shuffled_box_of_grains(n_side=2)
    with pytest.raises(InputError, match="sort_every"):
        Engine(st, params(), sort_every=-1)


def test_max_overlap_of_one_kind():
    # Constructed: two grains (kind 0, d) 0.98 d apart (overlap 0.02 d); a
    # small kind-1 sphere (d/5) at 0.57 d from grain 0 (overlap 0.03 d = 0.15
    # of its own diameter); grain 1 sits 0.05 d into the floor.
    # All kinds: 0.15; kind 0 only: 0.05 (the floor beats the pair).
    cont = Container(kind="cylinder", radius=10 * D, bottom=0.0)
    dx1 = float(np.sqrt((0.98 * D) ** 2 - (0.1 * D) ** 2))
    x = [[0, 0, 0.55 * D], [dx1, 0, 0.45 * D], [-0.57 * D, 0, 0.55 * D]]
    st = State.spheres(x, [D / 2, D / 2, D / 10], RHO, kind=np.array([0, 0, 1]))
    eng = Engine(st, params(container=cont, n_kinds=2, overlap_limit=0.5, meff=M / 126, g=(0, 0, 0)))
    assert eng.max_overlap(kind=0) == pytest.approx(0.05, rel=1e-9)
    assert eng.max_overlap() == pytest.approx(0.03 / 0.2, rel=1e-9)


def test_kinetic_energy_per_kind_and_underflow_is_harmless():
    # Analytic: KE = 1/2 m v^2 + 1/2 I w^2 per particle; kind 1's particle
    # moves at 1e-170 m/s (a grain that has decayed to rest): its square
    # underflows to 0, which must not raise (this module raises on every
    # floating-point warning) and must not matter.
    st = State.spheres([[0, 0, 0], [3 * D, 0, 0]], D / 2, RHO, kind=np.array([0, 1]),
                       vel=[[0.2, 0, 0], [1e-170, 0, 0]], omega=[[0, 0, 10.0], [0, 0, 0]])
    eng = Engine(st, params(n_kinds=2))
    ke0 = 0.5 * M * 0.2**2 + 0.5 * (0.4 * M * (D / 2) ** 2) * 10.0**2
    assert eng.kinetic_energy(kind=0) == pytest.approx(ke0, rel=1e-12)
    assert eng.kinetic_energy(kind=1) == 0.0
    assert eng.kinetic_energy() == pytest.approx(ke0, rel=1e-12)


@pytest.mark.parametrize("wall_kt", [None, 0.0])
def test_wall_tangential_spring_first_step_and_switched_off(wall_kt):
    # A grain pressed into the cylinder wall (overlap 1e-5 m) sliding along the
    # axis at v0, no gravity, no spin, no tangential damping. Setup forces carry
    # no tangential part (no history, no damping), so v(1/2) = v0 along z; step 1
    # stretches the wall's tangential spring by v0 dt: F_t = -k_t v0 dt, and
    # v_z(1) = v0 (1 - k_t dt^2 / (2 m)) (velocity Verlet, exact). With
    # wall_kt_ratio = 0 (the LAMMPS peer's wall, docs/reproduction.md) there is
    # no tangential force at all: v_z(1) = v0 exactly, and no spin.
    R, v0, ov = 5 * D, 0.01, 1e-5
    cyl = Container(kind="cylinder", radius=R, bottom=0.0)
    st = State.spheres([[R - D / 2 + ov, 0, 10 * D]], D / 2, RHO)
    st.vel[0] = (0.0, 0.0, v0)
    kw = {} if wall_kt is None else {"wall_kt_ratio": wall_kt}
    p = params(50, 0.5, container=cyl, meff=M, wall_damping_t_ratio=0.0, **kw)
    kt = (2.0 / 7.0 if wall_kt is None else wall_kt) * KN
    eng = Engine(st, p)
    eng.run(1)
    assert st.vel[0, 2] == pytest.approx(v0 * (1 - kt * p.dt**2 / (2 * M)), rel=1e-12, abs=0)
    if wall_kt == 0.0:
        assert st.vel[0, 2] == v0 and not st.omega.any()
    else:
        assert st.omega[0, 1] != 0.0            # the spring's torque spins it


def test_force_setup_draw_handed_to_the_first_step_same_bits():
    # Reference: the same run with the inner list drawn a second time at the
    # first step (hand_off_draw False, the path before the hand-off). A
    # jostling box of frictional grains in a cylinder whose radii change
    # before every short run (as the voids of a freeze ramp do): every run
    # starts with a force set-up, so every run saves one draw, and at one
    # thread the trajectories agree to the bit (the inner list holds every
    # pair within the inner skin: the contacts and their order are the same).
    def go(hand_off):
        st = _shuffled_box_of_grains(n_side=4, seed=7)
        eng = Engine(st, params(50, 0.5, mu=0.5, g=(0, 0, -9.81),
                                container=Container(kind="cylinder", radius=3.0 * D)), threads=1)
        eng.hand_off_draw = hand_off
        r0 = st.radius.copy()
        for c in range(40):
            eng.set_radii(r0 * (1.0 + 0.002 * (c + 1)))
            eng.run(7)
        return st, eng.stats["inner_builds"]

    (a, na), (b, nb) = go(True), go(False)
    for f in ("pos", "vel", "omega"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    # at most one draw fewer per run: a step that must rebuild the outer list draws anyway, and
    # a handed-off list counts its displacements from one drift earlier (it may expire a step sooner)
    assert 20 <= nb - na <= 40, (na, nb)
