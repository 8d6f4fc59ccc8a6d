"""The inner contact-list force path (`ftlab.sim._contacts`, the engine's
default) against the neighbour-list pass of `ftlab.sim._kernels`
(``Engine(..., contact_list=False)``), which the analytic tests in
test_sim_engine.py validated first.

Reference in every test: the same run through the other path. Both evaluate
the same contact law in a different order, so trajectories agree to
round-off amplified by the collisions (tolerances stated per test).
"""
import math

import numpy as np
import pytest

from ftlab.errors import InputError
from ftlab.sim.engine import Container, Engine, Params, collision_time
from ftlab.sim.state import State

D = 1e-3
RHO = 2500.0
M = RHO * math.pi / 6 * D**3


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
    if name == "linear_friction_bond_drag":
        kw.update(mu=0.5, drag=np.where(np.arange(n) % 3 == 0, 20.0, 0.0),
                  bonds=([0], [n - 1], [50.0], [float(np.linalg.norm(pos[0] - pos[-1]))]))
    elif name == "hertz_rolling":
        kw.update(model="hertz", kn=1e9, mu=0.3, mu_roll=0.05, dt=_dt(div=100) / 4)
    elif name == "frictionless":
        kw.update(mu=0.0, wall_mu=0.0)
    elif name == "periodic_box":
        L = 5 * D
        pos = pos - pos.min(0) + 0.1 * D
        kw.update(container=Container(kind="box", size=(L, L, L), periodic=(True, True, True)),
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


def _run(name, contact_list, steps=1500, **kw):
    st, p = _case(name)
    eng = Engine(st, p, contact_list=contact_list, **kw)
    eng.run(steps)
    return eng


@pytest.mark.parametrize("name", ["linear_friction_bond_drag", "hertz_rolling", "frictionless",
                                  "periodic_box", "two_kinds"])
def test_contact_list_matches_the_neighbour_list_pass(name):
    # 1500 steps of collisions (grains, walls, lid): positions to 1e-9 d,
    # velocities and spins to 1e-6 of their largest value, the contact
    # histories carried over to 1e-6 of the largest.
    a = _run(name, False)
    b = _run(name, True)
    sa, sb = a.state, b.state
    assert b.stats["inner_builds"] >= 1 and b.stats["list_builds"] >= 1
    assert np.abs(sa.pos - sb.pos).max() < 1e-9 * D
    for f in ("vel", "omega", "force", "torque"):
        x, y = getattr(sa, f), getattr(sb, f)
        assert np.abs(x - y).max() <= 1e-6 * np.abs(x).max() + 1e-300, f
    key = lambda s: {tuple(sorted(ij)): h * (1 if ij[0] < ij[1] else -1)   # noqa: E731
                     for ij, h in zip(s.pair_ids.tolist(), s.pair_shear)}
    ka, kb = key(sa), key(sb)
    assert ka.keys() == kb.keys()
    if ka:
        scale = max(np.abs(h).max() for h in ka.values())
        assert max(np.abs(ka[k] - kb[k]).max() for k in ka) <= 1e-6 * scale
    assert np.abs(sa.wall_hist - sb.wall_hist).max() <= 1e-6 * (np.abs(sa.wall_hist).max() + 1e-300)
    assert a.elastic_energy() == pytest.approx(b.elastic_energy(), rel=1e-6, abs=1e-20)


def test_inner_skin_sets_only_the_speed():
    # A tiny inner skin (inner list redrawn almost every step, histories
    # carried through each redraw) and the whole Verlet skin: same run.
    small = _run("linear_friction_bond_drag", True, inner_skin=1e-4 * D)
    whole = _run("linear_friction_bond_drag", True, inner_skin=0.15 * D)
    assert small.stats["inner_builds"] > 20 * whole.stats["inner_builds"]
    assert np.abs(small.state.pos - whole.state.pos).max() < 1e-9 * D
    assert np.abs(small.state.omega - whole.state.omega).max() < 1e-6 * np.abs(whole.state.omega).max()


def test_inner_list_grows_when_full():
    # Start with room for one block of pairs and one of walls: the run grows
    # the blocks on demand and gives the run of a roomy start, bit for bit.
    ref = _run("linear_friction_bond_drag", True, inner_skin=0.15 * D)
    st, p = _case("linear_friction_bond_drag")
    eng = Engine(st, p, contact_list=True, inner_skin=0.15 * D)
    eng.run(1)
    eng._cl = None
    eng._cl_arrays(1, 1)
    eng.run(1499)
    assert eng._cl["pw"].shape[0] >= 2
    assert np.array_equal(eng.state.pos, ref.state.pos)


def test_inner_skin_validated():
    st, p = _case("frictionless")
    with pytest.raises(InputError, match="inner_skin"):
        Engine(st, p, inner_skin=0.0)
    with pytest.raises(InputError, match="inner_skin"):
        Engine(st, p, inner_skin=2 * p.skin)
    with pytest.raises(InputError, match="contact_list"):
        Engine(st, p, contact_list="yes")


def test_auto_picks_the_contact_list_for_a_pile_and_the_neighbour_pass_for_a_gas():
    # A dilute gas (64 grains 0.5 d apart): no inner-list entry touches.
    pos, vel, om = _grains(spacing=1.5, vscale=0.05)
    gas = Engine(State.spheres(pos, D / 2, RHO, vel=vel), Params.make(
        container=Container(kind="none"), dt=_dt(), skin=0.15 * D, gravity=(0, 0, 0)),
        contact_list="auto")
    gas.run(400)
    assert gas.stats.get("neighbour_pass_steps", 0) == 400
    # A pile: a touching column of grains resting on the floor under gravity
    # (every inner-list entry touches), the same run as with the neighbour pass.
    st = State.spheres([[0, 0, (0.5 - 1e-6 + 0.999999 * k) * D] for k in range(12)], D / 2, RHO)
    p = Params.make(container=CYL.__class__(kind="cylinder", radius=3 * D, bottom=0.0), dt=_dt(),
                    skin=0.15 * D, mu=0.5)
    runs = {}
    for cl in ("auto", False):
        s2 = State.spheres(st.pos.copy(), D / 2, RHO)
        eng = Engine(s2, p, contact_list=cl)
        eng.run(600)
        runs[cl] = eng
    assert runs["auto"].stats["contact_list_steps"] == 600
    assert np.abs(runs["auto"].state.pos - runs[False].state.pos).max() < 1e-9 * D


@pytest.mark.skipif(__import__("numba").config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_two_threads_on_sorted_rows_match_one_thread_of_the_neighbour_pass():
    # With the rows in cell order each thread's force buffer covers only
    # part of the rows, and the kick reads each buffer over that part only.
    # A column of 3 jittered, slightly compressed 4x4x4 lattices (192
    # grains, touching at the start, then flying apart) with friction,
    # drag on every third grain and a bond near the bottom. Reference: the
    # neighbour-list pass on one thread. The sorts (at the start and every
    # 400 steps) permute the rows, bonds and drag along, so particles are
    # compared by id: positions to 1e-9 d, the rest to 1e-6.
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
    for cl, threads in ((False, 1), (True, 2)):
        st = State.spheres(pos, D / 2, RHO, vel=vel, omega=om)
        eng[cl] = Engine(st, Params.make(**kw), contact_list=cl, threads=threads, sort_every=400)
        seen = []   # the rows each thread's buffer covered in the last pass
        eng[cl].run(1500, every=100, callback=lambda e: seen.append(e._rows.copy()))
    a, b = eng[False], eng[True]
    # the kick skipped a quarter of the buffer rows or more, at some point
    assert any((r[:, 1] - r[:, 0]).clip(0).sum() <= 1.75 * n for r in seen)
    sa, sb = a.state, b.state
    ia, ib = np.argsort(sa.id), np.argsort(sb.id)
    assert np.abs(sa.pos[ia] - sb.pos[ib]).max() < 1e-9 * D
    for f in ("vel", "omega", "force", "torque"):
        x, y = getattr(sa, f)[ia], getattr(sb, f)[ib]
        assert np.abs(x - y).max() <= 1e-6 * np.abs(x).max(), f
    assert a.elastic_energy() == pytest.approx(b.elastic_energy(), rel=1e-6)
