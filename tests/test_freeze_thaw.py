"""The freeze–thaw protocol end to end on a small pile (ftlab.sim.freeze_thaw).

One small pile (N_SMALL grains in a 6 mm tube) is poured once per session;
each run uses short ramps (STEPS_SHORT) so the default test run stays fast.
References: conservation (grain count and ids), constructed geometry (tube,
pores), an affine-expansion estimate for the rise, bit-for-bit equality of a
resumed and an uninterrupted run.
"""
import csv
import json

import numpy as np
import pytest

from ftlab.errors import InputError
from ftlab.sim import freeze_thaw as FT


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test

N_SMALL = 250
STEPS_SHORT = dict(freeze_steps=2500, hold_steps=500, thaw_steps=2000, settle_chunk=2500,
                   settle_max_steps=20000, settle_ke=1e-5, ramp_chunk=100)

SCENE = """
name = "ft_test"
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
[prep]
ke_threshold = 1e-4
check_every = 5000
max_time = 0.15
"""


def _ft_table(**kw):
    d = dict(STEPS_SHORT, bulk_margin=1.0, threads=1, pile="pile.npz")
    d.update(kw)
    return "[freeze_thaw]\n" + "\n".join(
        f"{k} = {json.dumps(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else v}"
        for k, v in d.items())


@pytest.fixture(scope="module")
def pile_dir(tmp_path_factory):
    """A small settled pile: grains on a jittered simple-cubic lattice (no
    overlaps by construction) collapse under gravity with friction 0.5 and
    settle (cheaper than a pour; the pile is random after the collapse)."""
    import tomllib

    from conftest import collapsed_lattice_pile

    from ftlab.sim.io import save_snapshot
    from ftlab.sim.scene import scene_from_dict

    d = tmp_path_factory.mktemp("ftpile")
    sc = scene_from_dict(tomllib.loads(SCENE.format(n=N_SMALL)))
    pile = collapsed_lattice_pile(sc, N_SMALL, 3e-3)
    save_snapshot(d / "pile.npz", pile)
    return d


def _scene(pile_dir, name, **kw):
    p = pile_dir / f"{name}.toml"
    p.write_text(SCENE.format(n=N_SMALL) + _ft_table(**kw) + "\n")
    return p


def _rows(run):
    with open(run / "cycles.csv") as f:
        return list(csv.DictReader(f))


def test_config_validation():
    cfg = FT.FreezeThawConfig.from_table(None)
    assert cfg.dilation == FT.FreezeThawConfig().dilation
    with pytest.raises(InputError, match="unknown key 'dilatation'"):
        FT.FreezeThawConfig.from_table({"dilatation": 1.1}, "s.toml")
    with pytest.raises(InputError, match="'cycles' must be an integer"):
        FT.FreezeThawConfig.from_table({"cycles": 2.5})
    with pytest.raises(InputError, match="link_rest"):
        FT.FreezeThawConfig.from_table({"link_rest": "elastic"})
    with pytest.raises(InputError, match="dilation"):
        FT.FreezeThawConfig.from_table({"dilation": 0.9})


def test_one_cycle_end_to_end(pile_dir):
    from ftlab.sim.io import load_snapshot

    sc = _scene(pile_dir, "e2e", cycles=1, dilation=1.05)
    run = pile_dir / "run_e2e"
    rc = FT.run_protocol(sc, run, quiet=True)
    rows = _rows(run)
    # the exit status says whether every settle was static (the rows' record)
    assert rc == (0 if all(r["static"] == "1" for r in rows[1:]) else 1)
    assert [int(r["cycle"]) for r in rows] == [0, 1]
    r0, r1 = rows
    # grains neither lost nor created: same count and the same ids
    s0, _ = load_snapshot(run / "snapshots" / "cycle_000.npz")
    s1, _ = load_snapshot(run / "snapshots" / "cycle_001.npz")
    assert s0.n == s1.n == N_SMALL == int(r1["n_grains"])
    assert sorted(s0.id) == sorted(s1.id)
    assert (s1.kind == 0).all()
    # all grains still in the tube (radius 3 mm, floor at 0) within the contact overlap
    rho = np.hypot(s1.pos[:, 0], s1.pos[:, 1])
    assert (rho + s1.radius < 3e-3 + 0.01e-3).all() and (s1.pos[:, 2] - s1.radius > -0.01e-3).all()
    # the freeze raises the pile.  Reference: an affine dilation by f of a pile
    # of height H raises it by (f - 1) H; the voids fill only part of the
    # pore space and the ramp is short, so ask for at least 20 % of that
    H0 = float(r0["H_top_mm"])
    assert float(r1["rise_mm"]) > 0.2 * 0.05 * H0
    # counts per grain: a random packing has about 6.3-6.8 Delaunay tetrahedra
    # per grain; the cuts (tube, top, floor) keep most: plausible 3-7 voids
    assert 3.0 < float(r1["voids_per_grain"]) < 7.0
    assert 1.0 < float(r1["links_per_grain"]) < 15.0
    # the voids overlapped no grain at insertion (tolerance 1e-9 d)
    assert float(r1["min_gap_d"]) > -1e-9
    # packing fractions in the physical range, Voronoi cells written per cycle; eta_height
    # (the experiment's bed-height definition: the side-view silhouette, wall layer
    # included) of this small, rough-topped pile lies well below eta_bulk: 0.40 at least
    for r in rows:
        assert 0.45 < float(r["eta_bulk"]) < 0.7 and 0.40 < float(r["eta_height"]) < float(r["eta_bulk"])
        assert float(r["sigma_v"]) > 0
    for n in (0, 1):
        with open(run / "voronoi" / f"cells_{n:03d}.csv") as f:
            head = f.readline().strip().split(",")
        assert {"id", "volume", "bulk"} <= set(head)
    man = json.loads((run / "manifest.json").read_text())
    assert man["steps"] == sum(int(r["steps"]) for r in rows) and man["seed"] == 3
    assert man["complete"] is True
    # CPU seconds: the manifest's total is the sum of the rows (cycle 0: loading the pile and
    # measuring it), up to the bookkeeping between them
    cpu = [float(r["cpu_s"]) for r in rows]
    assert all(c >= 0 for c in cpu) and cpu[1] > 0
    assert man["cpu_s"] == pytest.approx(sum(cpu), rel=0.05, abs=0.5)
    assert "[freeze_thaw]" in (run / "scene.toml").read_text()


PHYS = ("eta_bulk", "eta_height", "sigma_v", "rise_mm", "voids_per_grain", "links_per_grain",
        "settle_steps", "steps", "H_top_mm")


def test_resume_equals_uninterrupted(pile_dir, monkeypatch):
    from ftlab.sim.io import load_snapshot

    sc = _scene(pile_dir, "res", cycles=2, link_rest="grow")
    full = pile_dir / "run_full"
    FT.run_protocol(sc, full, quiet=True)
    # a run killed in the middle of cycle 2 (after its void phase started)
    part = pile_dir / "run_part"
    real = FT.run_cycle
    calls = []

    def killed(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")
        return real(*a, **k)

    monkeypatch.setattr(FT, "run_cycle", killed)
    with pytest.raises(KeyboardInterrupt):
        FT.run_protocol(sc, part, quiet=True)
    monkeypatch.setattr(FT, "run_cycle", real)
    assert [int(r["cycle"]) for r in _rows(part)] == [0, 1]
    with pytest.raises(InputError, match="already holds a run"):
        FT.run_protocol(sc, part, quiet=True)
    FT.run_protocol(sc, part, resume=True, quiet=True)
    a, b = _rows(full), _rows(part)
    assert len(a) == len(b) == 3
    for ra, rb in zip(a, b):
        for k in PHYS:
            assert ra[k] == rb[k], (ra["cycle"], k)       # same text: same float64
    sa, _ = load_snapshot(full / "snapshots" / "cycle_002.npz")
    sb, _ = load_snapshot(part / "snapshots" / "cycle_002.npz")
    assert np.array_equal(sa.pos, sb.pos) and np.array_equal(sa.vel, sb.vel)


def test_refuses_a_different_scene_in_the_same_folder(pile_dir):
    run = pile_dir / "run_e2e"          # made by test_one_cycle_end_to_end (dilation 1.05)
    if not run.exists():
        pytest.skip("needs test_one_cycle_end_to_end")
    other = _scene(pile_dir, "other", cycles=1, dilation=1.10)
    with pytest.raises(InputError, match="different scene"):
        FT.run_protocol(other, run, resume=True, quiet=True)


def test_eta_core_not_defined_is_an_empty_cell_not_nan(pile_dir, tmp_path):
    # The bottom of the pile only (grains below 5 d): H < 8 d leaves the slab
    # 4d .. H - 4d empty, so eta_core is not defined; cycles.csv must show an
    # empty cell there, never "nan" (DESIGN.md, Errors).
    import tomllib

    from ftlab.sim.io import load_snapshot
    from ftlab.sim.scene import scene_from_dict

    st, _ = load_snapshot(pile_dir / "pile.npz")
    st = st.select(st.pos[:, 2] + st.radius < 5e-3)
    sc = scene_from_dict(tomllib.loads(SCENE.format(n=st.n)))
    row, _ = FT.measure(st, sc, FT.FreezeThawConfig(bulk_margin=0.5))
    assert row["H_top_mm"] < 8.0
    row["cycle"] = 0
    FT._write_rows(tmp_path / "cycles.csv", [row])
    out = _rows(tmp_path)[0]
    assert out["eta_core"] == ""
    assert "nan" not in (tmp_path / "cycles.csv").read_text().lower()


def test_resume_keeps_a_non_static_cycle_in_the_exit_status(pile_dir, monkeypatch):
    # run_protocol returns 1 when some cycle hit settle_max_steps.  Cycle 1 is
    # made non-static (a stand-in run_cycle: no simulation), the run is killed
    # in cycle 2 and resumed: the exit status must still be 1, as for the
    # uninterrupted run (it was 0: only the cycles of the resumed session counted).
    sc = _scene(pile_dir, "res_static", cycles=2)
    calls = []

    def fake(st, scene, cfg, threads=None):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")
        info = {f"t_{k}_s": 0.0 for k in ("voids", "freeze", "thaw", "settle")}
        info.update(static=len(calls) != 1, steps=0, rise_mm=0.0)
        return st, info

    monkeypatch.setattr(FT, "run_cycle", fake)
    run = pile_dir / "run_res_static"
    with pytest.raises(KeyboardInterrupt):
        FT.run_protocol(sc, run, quiet=True)
    assert [r["static"] for r in _rows(run)] == ["", "0"]
    assert FT.run_protocol(sc, run, resume=True, quiet=True) == 1
    assert [r["static"] for r in _rows(run)] == ["", "0", "1"]

