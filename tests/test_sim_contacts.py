"""The numba engine's trajectories against its plain NumPy twin
(`tests/dem_reference.py`: per-pair, no numba, no fastmath), and the inner
contact list's own settings.

Reference in every comparison: the same run through the twin. Both evaluate
the same contact law in a different order and rounding (FMA contraction,
reciprocals in the numba pass), so trajectories agree to round-off amplified
by the collisions (tolerances stated per test).
"""
import math

import numpy as np
import pytest

from dem_reference import ReferenceEngine
from ftlab.errors import InputError
from ftlab.sim.engine import Container, Engine, Params, collision_time
from ftlab.sim.state import State

D = 1e-3
RHO = 2500.0
M = RHO * math.pi / 6 * D**3
STEPS = 2000     # steps of each trajectory comparison (64 grains)


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def _grains(n_side=4, seed=3, spacing=1.04, vscale=0.3, lift=0.6 * D):
    """A jittered lattice of grains with random velocities and spins, rows shuffled."""
    rng = np.random.default_rng(seed)
    g = np.arange(n_side) * spacing * D
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pos += rng.uniform(-0.01, 0.01, pos.shape) * D
    pos[:, :2] -= pos[:, :2].mean(0)
    pos[:, 2] += lift
    perm = rng.permutation(len(pos))
    vel = rng.normal(0, vscale, pos.shape)
    om = rng.normal(0, vscale / D, pos.shape)
    return pos[perm], vel[perm], om[perm]


def _dt(kn=5000.0, e=0.5, div=50):
    return float(collision_time(kn, M / 2, e)) / div


CYL = Container(kind="cylinder", radius=3 * D, bottom=0.0, lid=6 * D)


def _case(name):
    pos, vel, om = _grains()
    n = len(pos)
    kind = 0
    kw = dict(container=CYL, dt=_dt(), skin=0.15 * D, restitution=0.5, gravity=(0, 0, -9.81))
    if name == "linear_friction":
        kw.update(mu=0.5)
    elif name == "linear_friction_bond_drag":
        kw.update(mu=0.5, drag=np.where(np.arange(n) % 3 == 0, 20.0, 0.0),
                  bonds=([0], [n - 1], [50.0], [float(np.linalg.norm(pos[0] - pos[-1]))]))
    elif name == "hertz_rolling":
        kw.update(model="hertz", kn=1e9, mu=0.3, mu_roll=0.05, dt=_dt(div=100) / 4)
    elif name == "frictionless":
        kw.update(mu=0.0, wall_mu=0.0)
    elif name == "periodic_box":
        L = 5 * D
        pos = pos - pos.min(0) + 0.1 * D
        kw.update(container=Container.box((0, 0, 0), (L, L, L), periodic=(True, True, True)),
                  mu=0.5, gravity=(0, 0, 0))
    elif name == "two_kinds":
        kind = np.arange(n) % 2
        kw.update(n_kinds=2, mu=[[0.5, 0.2], [0.2, 0.0]], restitution=[[0.5, 0.8], [0.8, 0.3]],
                  gravity=[[0, 0, -9.81], [0, 0, -2.0]])
    else:
        raise ValueError(name)
    st = State.spheres(pos, D / 2, RHO, vel=vel, omega=om, kind=kind)
    if name == "two_kinds":
        st.mass[1::2] *= 0.5
        st.inertia[1::2] *= 0.5
    return st, Params.make(**kw)


def _run(name, engine=Engine, steps=STEPS, **kw):
    st, p = _case(name)
    eng = engine(st, p, **kw)
    eng.run(steps)
    return eng


def _pair_histories(s):
    """{(low id, high id): shear seen from the low id} of a State."""
    return {tuple(sorted(ij)): h * (1 if ij[0] < ij[1] else -1)
            for ij, h in zip(s.pair_ids.tolist(), s.pair_shear)}


@pytest.mark.parametrize("name", [
    "linear_friction",
    pytest.param("hertz_rolling", marks=pytest.mark.slow),
    pytest.param("frictionless", marks=pytest.mark.slow),
    pytest.param("periodic_box", marks=pytest.mark.slow),
    pytest.param("two_kinds", marks=pytest.mark.slow)])
def test_trajectory_matches_the_plain_reference_engine(name):
    # 64 grains, 2000 steps of collisions (grains, walls, lid) through both
    # engines: positions to 1e-9 d, velocities, spins, forces and torques to
    # 1e-6 of their largest value, the contact histories to 1e-6 of the largest.
    ref = _run(name, ReferenceEngine)
    eng = _run(name)
    sa, sb = ref.state, eng.state
    assert eng.stats["inner_builds"] >= 1 and eng.stats["list_builds"] >= 1
    assert np.abs(sa.pos - sb.pos).max() < 1e-9 * D
    for f, x in (("vel", sa.vel), ("omega", sa.omega), ("force", ref.forces), ("torque", ref.t)):
        y = getattr(sb, f)
        assert np.abs(x - y).max() <= 1e-6 * np.abs(x).max() + 1e-300, f
    kb = _pair_histories(sb)   # the engine exports the non-zero histories
    ka = {(int(sa.id[key[0]]), int(sa.id[key[1]])): h for key, h in ref.hist.items()
          if len(key) == 2 and np.abs(h).max() > 0}   # pairs; walls are (i, "wall", p)
    assert ka.keys() == kb.keys()
    if ka:
        scale = max(np.abs(h).max() for h in ka.values())
        assert max(np.abs(ka[k] - kb[k]).max() for k in ka) <= 1e-6 * scale
    assert ref.elastic_energy() == pytest.approx(eng.elastic_energy(), rel=1e-6, abs=1e-20)


def test_inner_skin_sets_only_the_speed():
    # A tiny inner skin (inner list redrawn almost every step, histories
    # carried through each redraw) and the whole Verlet skin: same run.
    small = _run("linear_friction_bond_drag", inner_skin=1e-4 * D)
    whole = _run("linear_friction_bond_drag", inner_skin=0.15 * D)
    assert small.stats["inner_builds"] > 20 * whole.stats["inner_builds"]
    assert np.abs(small.state.pos - whole.state.pos).max() < 1e-9 * D
    assert np.abs(small.state.omega - whole.state.omega).max() < 1e-6 * np.abs(whole.state.omega).max()


def test_inner_list_grows_when_full():
    # 64 grains 0.3 d apart (no list entries: the inner list starts with
    # one block of 64 pair slots) converge on their centre in free space and
    # touch, ~2 contacts a grain: the blocks grow on demand during the run.
    # Reference: momentum is conserved to round-off through the growth
    # (a slot lost or doubled would break it), and the same run split at
    # other places (other growth points) is bit-identical.
    pos, _, om = _grains(spacing=1.3, vscale=0.0)
    vel = -0.25 * (pos - pos.mean(0)) / D
    p = Params.make(container=Container(kind="none"), dt=_dt(), skin=0.15 * D, mu=0.5,
                    gravity=(0, 0, 0))
    runs = []
    for split in ((3000,), (1, 1700, 1299)):
        st = State.spheres(pos, D / 2, RHO, vel=vel, omega=om)
        eng = Engine(st, p)
        for k in split:
            eng.run(k)
        runs.append(eng)
    a, b = runs
    assert a.inner_capacity[0] > 64   # grown from one block
    P0 = (M * vel).sum(0)
    P1 = (a.state.mass[:, None] * a.state.vel).sum(0)
    assert np.abs(P1 - P0).max() < 1e-12 * (M * np.abs(vel)).sum()
    assert np.array_equal(a.state.pos, b.state.pos)


def test_inner_skin_and_removed_force_path_validated():
    st, p = _case("frictionless")
    with pytest.raises(InputError, match="inner_skin"):
        Engine(st, p, inner_skin=0.0)
    with pytest.raises(InputError, match="inner_skin"):
        Engine(st, p, inner_skin=2 * p.skin)
    # the neighbour-list force pass was removed: its switch is refused by name
    for value in (False, "auto", "yes"):
        with pytest.raises(InputError, match="contact_list .* only force path; drop the argument"):
            Engine(st, p, contact_list=value)


@pytest.mark.skipif(__import__("numba").config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_two_threads_on_sorted_rows_match_one_thread():
    # With the rows in cell order each thread's force buffer covers only
    # part of the rows, and the kick reads each buffer over that part only.
    # A column of 3 jittered, slightly compressed 4x4x4 lattices (192
    # grains, touching at the start, then flying apart) with friction,
    # drag on every third grain and a bond near the bottom. Reference: the
    # same run on one thread (only the order of the force sums differs).
    # The sorts (at the start and every 400 steps) permute the rows, bonds
    # and drag along, so particles are compared by id: positions to 1e-9 d,
    # the rest to 1e-6.
    pos, vel, om = _grains(spacing=0.995, vscale=0.05, lift=0.5 * D)
    pos = np.concatenate([pos + [0, 0, k * 3.98 * D] for k in range(3)])
    vel, om = np.concatenate([vel] * 3), np.concatenate([om] * 3)
    n = len(pos)
    low = np.argsort(pos[:, 2])[:2]
    kw = dict(container=Container(kind="cylinder", radius=3 * D, bottom=0.0, lid=16 * D),
              dt=_dt(), skin=0.15 * D, restitution=0.5, gravity=(0, 0, -9.81), mu=0.5,
              drag=np.where(np.arange(n) % 3 == 0, 20.0, 0.0),
              bonds=([low[0]], [low[1]], [50.0], [float(np.linalg.norm(pos[low[0]] - pos[low[1]]))]))
    eng = {}
    for threads in (1, 2):
        st = State.spheres(pos, D / 2, RHO, vel=vel, omega=om)
        eng[threads] = Engine(st, Params.make(**kw), threads=threads, sort_every=400)
        eng[threads].run(1500)
    a, b = eng[1], eng[2]
    assert b.threads == 2
    sa, sb = a.state, b.state
    ia, ib = np.argsort(sa.id), np.argsort(sb.id)
    assert np.abs(sa.pos[ia] - sb.pos[ib]).max() < 1e-9 * D
    for f in ("vel", "omega", "force", "torque"):
        x, y = getattr(sa, f)[ia], getattr(sb, f)[ib]
        assert np.abs(x - y).max() <= 1e-6 * np.abs(x).max(), f
    assert a.elastic_energy() == pytest.approx(b.elastic_energy(), rel=1e-6)
