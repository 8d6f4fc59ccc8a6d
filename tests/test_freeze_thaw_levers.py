"""The cost levers of a freeze–thaw cycle (docs/speed_accuracy.md, "Levers").

``void_dt_factor``, ``settle_dt_factor`` and ``settle_eta_tol`` are opt-in
``[freeze_thaw]`` keys.  Checked here, on one small pile (N_SMALL grains in a
6 mm tube, short ramps):

* off (their defaults), a cycle takes the old path: no new code runs, and
  the void/link split of the insertion gives the same voids and links;
* on, the cycle ends in the same state as the current path within the
  scatter that the current path itself shows between realisations (the
  same pile with its positions moved by 1e-9 m: a round-off change gives
  another trajectory, DESIGN.md "Ensembles").  That scatter was measured
  on this pile: 6 realisations of the current path (``SCATTER`` below);
  each tolerance is 4 of its standard deviations, or a stated floor.
"""
from dataclasses import replace

import numpy as np
import pytest

from ftlab.errors import InputError, NumericalError
from ftlab.sim import freeze_thaw as FT

pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test

N_SMALL = 250
CFG = dict(freeze_steps=2500, hold_steps=500, thaw_steps=2000, settle_chunk=2500,
           settle_max_steps=20000, settle_ke=1e-5, ramp_chunk=100, bulk_margin=1.0, threads=1,
           dilation=1.05)
# standard deviations over 5 realisations of the current path on this pile
# (the pile as made, and four with positions moved by N(0, 1e-9 m)), measured
# 2026-12-17: eta_bulk 0.5038 0.5031 0.5036 0.4995 0.5030, eta_height 0.4668
# 0.4670 0.4659 0.4734 0.4669, rise 0.479 0.479 0.476 0.364 0.475 mm (one
# realisation in five takes another path and rises less); docs/speed_accuracy.md
# Re-measured 2026-12-23 on the code after the ice, water and container merges
# (benchmarks/speed_accuracy/void_mass_small.py): eta_bulk 0.5168 +/- 0.0014, rise
# 0.4407 +/- 0.0014 mm over 5 realisations, no other path seen; the tolerances keep
# the larger scatter above, the one a realisation that takes another path gives.
SCATTER = {"eta_bulk": 0.0018, "eta_height": 0.0031, "rise_mm": 0.05}

SCENE = """
name = "ft_levers"
seed = 3
[container]
kind = "cylinder"
diameter = 0.006
[grains]
count = 250
diameter = 0.001
density = 2500.0
[contact]
kn = 5000.0
restitution = 0.5
friction = 0.5
"""


@pytest.fixture(scope="module")
def small():
    import tomllib

    from conftest import collapsed_lattice_pile

    from ftlab.sim.scene import scene_from_dict

    sc = scene_from_dict(tomllib.loads(SCENE))
    return sc, collapsed_lattice_pile(sc, N_SMALL, 3e-3)


def _cycle(small, **kw):
    sc, pile = small
    cfg = replace(FT.FreezeThawConfig(**CFG), **kw)
    st, info = FT.run_cycle(pile, sc, cfg, threads=1)
    row, _ = FT.measure(st, sc, cfg)
    return st, info, row


@pytest.fixture(scope="module")
def reference(small):
    return _cycle(small)


def test_keys_validated():
    for key in ("void_dt_factor", "settle_dt_factor"):
        with pytest.raises(InputError, match=key):
            FT.FreezeThawConfig.from_table({key: 0.0})
        with pytest.raises(InputError, match=key):
            FT.FreezeThawConfig.from_table({key: 50.0})
    with pytest.raises(InputError, match="settle_eta_tol"):
        FT.FreezeThawConfig.from_table({"settle_eta_tol": -1e-4})
    cfg = FT.FreezeThawConfig.from_table(None)
    assert (cfg.void_dt_factor, cfg.settle_dt_factor, cfg.settle_eta_tol) == (1.0, 1.0, 0.0)


def test_step_counts_keep_the_physical_time():
    # a factor f on dt divides the step count by f: n dt = (n / f)(f dt)
    assert FT._steps(10000, 1.0) == 10000
    assert FT._steps(10000, 2.0) == 5000
    assert FT._steps(50, 3.0, least=1) == 17        # round(16.67)
    assert FT._steps(0, 2.0) == 0 and FT._steps(1, 4.0, least=1) == 1


def test_links_split_from_insertion_is_the_same(small):
    # run_cycle now finds the links in a separate, timed call: the voids and
    # links must be those of the one-call path, element for element
    from ftlab.sim.measure import top_height
    from ftlab.sim.voids import find_links, find_voids

    sc, pile = small
    H = top_height(pile, sc.tube_radius)
    a = find_voids(pile.pos, pile.radius, sc.tube_radius, H)
    b = find_voids(pile.pos, pile.radius, sc.tube_radius, H, link=False)
    links, rest = find_links(b.centres, b.radii)
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.radii, b.radii)
    assert np.array_equal(a.links, links) and np.array_equal(a.rest, rest)


def test_off_takes_the_old_path(small, reference, monkeypatch):
    # with every lever off no new code runs: the settle never probes eta,
    # no engine gets a changed time step, and the result is the reference's
    # bit for bit (the same process, the same thread count)
    from ftlab.sim.engine import Params

    def no_probe(*a, **k):
        raise AssertionError("settle_eta_tol = 0 must not probe the packing")

    real_with = Params.with_

    def no_dt(self, **kw):
        assert "dt" not in kw, "a factor of 1 must not change the time step"
        return real_with(self, **kw)

    monkeypatch.setattr(FT, "_settle_probe", no_probe)
    monkeypatch.setattr(Params, "with_", no_dt)
    st, info, row = _cycle(small, void_dt_factor=1.0, settle_dt_factor=1.0, settle_eta_tol=0.0)
    st0, info0, row0 = reference
    assert np.array_equal(st.pos, st0.pos) and np.array_equal(st.vel, st0.vel)
    assert info["settle_steps"] == info0["settle_steps"] and info["steps_void"] == 5000


def _close(row, info, ref_row, ref_info):
    # the same end state within 4 standard deviations of the current path's
    # own scatter between realisations (SCATTER, module docstring)
    assert abs(row["eta_bulk"] - ref_row["eta_bulk"]) < 4 * SCATTER["eta_bulk"]
    assert abs(row["eta_height"] - ref_row["eta_height"]) < 4 * SCATTER["eta_height"]


def test_void_dt_factor_same_end_state(small, reference):
    st, info, row = _cycle(small, void_dt_factor=2.0)
    st0, info0, row0 = reference
    # the same physical protocol in half the steps
    assert info["steps_void"] == info0["steps_void"] // 2 == 2500
    _close(row, info, row0, info0)
    # the same rise of the pile at full freeze (4 sd of the scatter)
    tol = 4 * SCATTER["rise_mm"]
    assert abs(info["rise_mm"] - info0["rise_mm"]) < tol
    # and no deeper grain overlap while the voids push (within 20 %: the
    # overlap at full freeze is set by the ice's force, not by dt)
    assert info["overlap_hold_d"] < 1.2 * info0["overlap_hold_d"]
    assert st.n == N_SMALL and sorted(st.id) == sorted(small[1].id)


def test_settle_levers_same_end_state(small, reference):
    st, info, row = _cycle(small, settle_dt_factor=2.0, settle_eta_tol=1e-4)
    st0, info0, row0 = reference
    _close(row, info, row0, info0)
    # the same physical settle time at most, in steps twice as long (this
    # small pile's eta_core, a 2 mm core, jitters by ~0.01 between checks,
    # so here the settle runs to its cap: the eta stop itself is tested below)
    assert info["settle_steps"] <= info0["settle_steps"] // 2


def _lattice(v_z):
    """Constructed ground truth for the eta stop: 72 grains 1.5 d apart in
    the 6 mm tube, no gravity, no contacts; each spins (KE > 0) and moves
    up at v_z (m/s)."""
    import tomllib

    from ftlab.sim.engine import Engine
    from ftlab.sim.scene import scene_from_dict
    from ftlab.sim.state import State

    sc = scene_from_dict(tomllib.loads(SCENE + "[gravity]\ng = 0.0\n"))
    g = np.array([-1.5e-3, 0.0, 1.5e-3])
    X, Y, Z = np.meshgrid(g, g, 0.75e-3 + 1.5e-3 * np.arange(8), indexing="ij")
    st = State.spheres(np.c_[X.ravel(), Y.ravel(), Z.ravel()], 0.5e-3, 2500.0, seed=1)
    st.omega[:] = 10.0
    st.vel[:, 2] = v_z
    return sc, Engine(st, sc.engine_params(), threads=1), st.n


def test_settle_eta_tol_stops_only_when_eta_is_flat():
    cfg = replace(FT.FreezeThawConfig(**CFG), settle_ke=1e-300, settle_eta_tol=1e-4,
                  settle_chunk=500, settle_max_steps=2000)
    # spinning in place: eta_core and eta_height exactly constant while KE
    # stays above settle_ke, so the eta criterion alone stops the settle at
    # its second check
    sc, eng, n = _lattice(0.0)
    steps, static, ke = FT.settle(eng, sc, cfg, n)
    assert static and steps == 1000 and ke > cfg.settle_ke
    # rising at 0.1 m/s: the top moves 0.037 d per check (dt 0.74 us x 500),
    # eta_height changes by ~4e-3 of itself, far above the tolerance: no stop
    sc, eng, n = _lattice(0.1)
    steps, static, ke = FT.settle(eng, sc, cfg, n)
    assert not static and steps == 2000


def test_too_large_factor_names_the_key(small):
    # void_dt_factor 20 puts dt at t_c/2.5 of the scene: past the engine's
    # t_c/5 limit; the error names the key to lower
    with pytest.raises(NumericalError, match="void_dt_factor"):
        _cycle(small, void_dt_factor=20.0)


def test_drag_law_rates():
    # "mass": every particle at 1/drag_time on both; "uniform": gamma =
    # m_grain / drag_time on every particle (LAMMPS fix viscous): a void of
    # 0.2 m_grain at 5 / drag_time, a grain at 1 / drag_time, no torque
    with pytest.raises(InputError, match="drag_law"):
        FT.FreezeThawConfig.from_table({"drag_law": "stokes"})
    mg = 1e-6
    m = np.array([mg, 0.2 * mg, 0.5 * mg])
    cfg = FT.FreezeThawConfig(drag_time=1e-3)
    assert np.array_equal(FT.void_phase_drag(cfg, m, mg), np.full(3, 1e3))
    u = FT.void_phase_drag(replace(cfg, drag_law="uniform"), m, mg)
    assert u.shape == (3, 2) and np.allclose(u[:, 0], [1e3, 5e3, 2e3], rtol=1e-14) and not u[:, 1].any()


def test_drag_law_uniform_takes_effect(small, reference):
    # the peer's drag damps the voids (mass floor 0.2) five times harder: a
    # different trajectory, the same grains, and a valid end state
    st, info, row = _cycle(small, drag_law="uniform")
    st0, info0, row0 = reference
    assert not np.array_equal(st.pos, st0.pos)
    assert st.n == N_SMALL and sorted(st.id) == sorted(small[1].id)
    assert 0.4 < row["eta_bulk"] < 0.7 and info["rise_mm"] > 0


def test_void_weight_own_takes_effect(small, reference):
    # each void its own m_w g instead of an equal share: another trajectory
    # (the total weight is the same, its spread differs), same grains
    st, info, row = _cycle(small, void_weight_own=True)
    st0, info0, row0 = reference
    assert not np.array_equal(st.pos, st0.pos)
    assert st.n == N_SMALL and 0.4 < row["eta_bulk"] < 0.7
