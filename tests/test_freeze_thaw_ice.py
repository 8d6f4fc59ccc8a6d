"""Ice that expands like water, the heave check, void rules as scene choices (issue 16).

References: a constructed lattice whose packing fraction and height are
known by hand (heave bound); the FCC lattice's octahedral and tetrahedral
holes, radii (sqrt 2 - 1) a and (sqrt(3/2) - 1) a (void accounting); the
linear spring-dashpot's analytic force and restitution (void-void contact);
the recorded columns of the run itself (bound, target count); bit-for-bit
equality of a run without the new keys and one with them explicitly off.
"""
import csv
import math

import numpy as np
import pytest

from ftlab.errors import InputError
from ftlab.sim import freeze_thaw as FT


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


N_SMALL = 250
STEPS_SHORT = dict(freeze_steps=2000, hold_steps=400, thaw_steps=1600, settle_chunk=2500,
                   settle_max_steps=10000, settle_ke=1e-4, ramp_chunk=100)
def _timing(col: str) -> bool:
    """The columns that hold seconds of this run (wall, CPU, per phase)."""
    return col in ("wall_s", "cpu_s") or (col.startswith("t_") and col.endswith("_s"))

SCENE = """
name = "ft_ice"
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
"""


def _toml_value(v):
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


@pytest.fixture(scope="module")
def pile_dir(tmp_path_factory):
    import tomllib

    from conftest import collapsed_lattice_pile

    from ftlab.sim.io import save_snapshot
    from ftlab.sim.scene import scene_from_dict

    d = tmp_path_factory.mktemp("icepile")
    sc = scene_from_dict(tomllib.loads(SCENE.format(n=N_SMALL)))
    save_snapshot(d / "pile.npz", collapsed_lattice_pile(sc, N_SMALL, 3e-3))
    return d


def _scene(pile_dir, name, **kw):
    t = dict(STEPS_SHORT, bulk_margin=1.0, threads=1, pile="pile.npz", write_cells=False)
    t.update(kw)
    p = pile_dir / f"{name}.toml"
    p.write_text(SCENE.format(n=N_SMALL) + "[freeze_thaw]\n"
                 + "\n".join(f"{k} = {_toml_value(v)}" for k, v in t.items()) + "\n")
    return p


def _rows(run):
    with open(run / "cycles.csv") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------ heave bound
def test_heave_bound_by_hand_on_a_lattice():
    # 3 x 3 columns of 1 mm grains on a square lattice of pitch d, 10 layers,
    # in a tube of R = 3 d: N = 90, H = 10 d (top of the top layer).  By hand:
    # V_g = 90 pi d^3 / 6, pi R^2 H = 90 pi d^3, eta = 1/6; the bound
    # (1 - eta) alpha H = 5/6 * 0.09 * 10 d = 0.75 d.
    d, alpha = 1e-3, 0.09
    g = np.arange(-1, 2) * d
    X, Y, Z = np.meshgrid(g, g, d / 2 + d * np.arange(10), indexing="ij")
    pos = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    vg = float(len(pos) * math.pi * d**3 / 6)
    H = float(pos[:, 2].max() + d / 2)
    assert len(pos) == 90 and H == pytest.approx(10 * d, rel=1e-15)
    assert FT.heave_bound(vg, 3 * d, H, alpha) == pytest.approx(0.75 * d, rel=1e-12)
    assert FT.pore_volume(vg, 3 * d, H) == pytest.approx(90 * math.pi * d**3 * 5 / 6, rel=1e-12)
    with pytest.raises(Exception, match="pore volume"):
        FT.pore_volume(vg, 3 * d, 1e-3 * d)  # a top below the grains' solid height


# ------------------------------------------------------------------ void accounting
def _fcc(a, cells):
    L = 2 * math.sqrt(2) * a  # cubic cell of touching spheres of radius a
    basis = np.array([[0, 0, 0], [0, .5, .5], [.5, 0, .5], [.5, .5, 0]])
    ijk = np.stack(np.meshgrid(*[np.arange(cells)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return ((ijk[:, None, :] + basis[None]) * L).reshape(-1, 3), L


def test_void_accounting_on_an_fcc_lattice():
    # FCC of touching spheres (radius a): per cubic cell (side L = 2 sqrt 2 a)
    # 4 grains, 4 octahedral holes of radius (sqrt 2 - 1) a and 8 tetrahedral
    # ones of radius (sqrt(3/2) - 1) a; pore volume per cell L^3 - 4 (4/3 pi a^3).
    # Voids are counted in the interior box [2.1, 5.1) L (three whole cells
    # per axis, faces through no hole and no grain centre): the fraction of the
    # pore water they stand for is the analytic ratio, and "pore" growth
    # adds exactly alpha x that pore water.
    from ftlab.sim.voids import find_voids

    a = 0.5e-3
    pos, L = _fcc(a, 8)
    pos = pos - pos.mean(axis=0) + [0, 0, 4 * L]  # the tube's axis through the block
    vd = find_voids(pos, np.full(len(pos), a), tube_radius=1.0, z_top=1.0, z_bottom=-1.0,
                    merge_distance=1e-3 * a)  # one void per octahedron (its 4 tetrahedra coincide)
    lo = pos.min(axis=0) + 2.1 * L
    inside = np.all((vd.centres >= lo) & (vd.centres < lo + 3 * L), axis=1)
    r = vd.radii[inside]
    ro, rt = (math.sqrt(2) - 1) * a, (math.sqrt(1.5) - 1) * a
    cells = 27
    assert int(np.isclose(r, ro, rtol=1e-9).sum()) == 4 * cells
    assert int(np.isclose(r, rt, rtol=1e-9).sum()) == 8 * cells
    assert len(r) == 12 * cells
    pore = cells * (L**3 - 4 * 4 / 3 * math.pi * a**3)
    phi_hand = (4 * ro**3 + 8 * rt**3) / (L**3 / (4 / 3 * math.pi) - 4 * a**3)  # 0.2676
    phi = FT.void_pore_fraction(r, pore)
    assert phi == pytest.approx(phi_hand, rel=1e-9)
    assert phi == pytest.approx(0.2676, abs=1e-4)
    cfg = FT.FreezeThawConfig(void_growth="pore", water_expansion=0.09)
    F = FT.ice_dilation(cfg, phi)
    added = float((4 / 3 * math.pi * r**3).sum()) * (F**3 - 1)
    assert added == pytest.approx(0.09 * pore, rel=1e-12)  # the voids carry all the water's expansion
    # "water": each void's own volume grows by alpha
    Fw = FT.ice_dilation(FT.FreezeThawConfig(void_growth="water"), phi)
    assert Fw**3 == pytest.approx(1.09, rel=1e-14)


# ------------------------------------------------------------------ void-void contact
def _two_voids(vv, gap, v_in, bonded):
    import tomllib

    from ftlab.sim.engine import Engine
    from ftlab.sim.scene import scene_from_dict
    from ftlab.sim.state import State

    sc = scene_from_dict(tomllib.loads(SCENE.format(n=10).replace("0.006", "0.02")))
    cfg = FT.FreezeThawConfig(void_void_contact=vv)
    r, m = 0.2e-3, 1e-6
    pos = np.array([[-(r + gap / 2), 0, 5e-3], [r + gap / 2, 0, 5e-3]])
    st = State(pos=pos, vel=np.array([[v_in, 0, 0], [-v_in, 0, 0]]), omega=np.zeros((2, 3)),
               radius=np.full(2, r), mass=np.full(2, m), inertia=np.full(2, 0.4 * m * r**2),
               kind=np.ones(2, np.int64), id=np.arange(2))
    eng = Engine(st, FT.void_params(sc, cfg, void_gravity=0.0), threads=1)
    if bonded:
        eng.set_bonds(np.array([0]), np.array([1]), np.array([sc.contact.kn]),
                      np.array([2 * r + gap]), exclude_contact=vv)
    return eng, sc, r


def test_unlinked_voids_collide_when_void_void_contact_is_on():
    # head-on, no gravity, no walls within reach: momentum is conserved
    # exactly and the relative velocity comes out reversed, reduced by the
    # scene's restitution e = 0.5 (linear spring-dashpot; tolerance 3 % for
    # the no-tension cut at separation)
    eng, sc, r = _two_voids(True, 0.2 * 0.2e-3, 0.01, bonded=False)
    eng.run(4000)
    v = eng.state.vel[:, 0]
    assert abs(v.sum()) < 1e-15
    assert v[0] < 0 < v[1]
    assert (v[1] - v[0]) / 0.02 == pytest.approx(sc.contact.restitution, rel=0.03)
    # with the switch off (today's rule) they pass through each other untouched
    eng, _, _ = _two_voids(False, 0.2 * 0.2e-3, 0.01, bonded=False)
    eng.run(4000)
    assert np.array_equal(eng.state.vel[:, 0], [0.01, -0.01])


def test_linked_voids_have_no_contact_only_their_bond():
    # two voids overlapping by 0.1 r, linked at rest length = their distance:
    # the bond exerts no force there, and with the bonded pair left out of
    # contact nothing else does (forces 0 to the round-off of |x_i - x_j|:
    # 1e-12 N against the contact's kn x overlap = 0.1 N); without the
    # exclusion the contact pushes them apart with kn x overlap (analytic)
    gap = -0.1 * 0.2e-3
    eng, sc, r = _two_voids(True, gap, 0.0, bonded=True)
    assert np.abs(eng.forces).max() < 1e-12
    eng.run(1000)
    assert np.abs(eng.state.vel).max() < 1e-9
    i, j, _ = eng.contacts()
    assert len(i) == 0
    from ftlab.sim.engine import Engine

    eng2 = Engine(eng.state.copy(), eng.params, threads=1)  # same bond, not excluded
    eng2.set_bonds(np.array([0]), np.array([1]), np.array([sc.contact.kn]), np.array([2 * r + gap]))
    f = eng2.forces
    assert f[1, 0] == pytest.approx(sc.contact.kn * -gap, rel=1e-9)
    assert f[0, 0] == pytest.approx(-f[1, 0], rel=1e-12)


# ------------------------------------------------------------------ voids per grain
def test_voids_per_grain_target_reached(pile_dir):
    # the bisected merge distance brings the count within 5 % of the target
    # (the paper: ~8000 voids for 1850 grains = 4.3 per grain)
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.measure import top_height
    from ftlab.sim.voids import find_voids

    st, _ = load_snapshot(pile_dir / "pile.npz")
    H = top_height(st, 3e-3)
    free = find_voids(st.pos, st.radius, 3e-3, H)
    for per_grain in (3.5, 2.5):  # this small pile has 4.0 unmerged (the paper scale: 4.95)
        target = round(per_grain * st.n)
        assert free.n > target  # the target needs merging
        vd = find_voids(st.pos, st.radius, 3e-3, H, target_count=target)
        assert abs(vd.n - target) <= 0.05 * target
        assert vd.merge_distance > 0
        # the same merge distance given by hand gives the same voids
        again = find_voids(st.pos, st.radius, 3e-3, H, merge_distance=vd.merge_distance)
        assert again.n == vd.n
    assert find_voids(st.pos, st.radius, 3e-3, H, target_count=10 * st.n).n == free.n


def test_config_validation_of_the_new_keys():
    for bad in ({"water_expansion": 0.0}, {"water_expansion": 0.25}, {"void_growth": "ice"},
                {"voids_per_grain": -1.0}, {"voids_per_grain": 4.3, "void_merge": 0.1}):
        with pytest.raises(InputError, match=next(iter(bad))):
            FT.FreezeThawConfig.from_table(bad, "s.toml")
    # a hand-set dilation that void_growth would ignore is refused, naming both keys;
    # the default value (what every resolved scene.toml writes) passes
    for growth in ("water", "pore"):
        with pytest.raises(InputError, match=r"'dilation' = 1.03 .*void_growth = '" + growth):
            FT.FreezeThawConfig.from_table({"void_growth": growth, "dilation": 1.03}, "s.toml")
        cfg = FT.FreezeThawConfig.from_table({"void_growth": growth, "dilation": 1.10}, "s.toml")
        assert cfg.dilation == 1.10
    assert FT.FreezeThawConfig.from_table({"dilation": 1.03}, "s.toml").dilation == 1.03


# ------------------------------------------------------------------ end to end
def test_switches_off_reproduce_today_bit_for_bit(pile_dir):
    # one seeded cycle with the new keys absent, one with them explicitly off:
    # identical cycles.csv except the timings
    a = FT.run_protocol(_scene(pile_dir, "absent", cycles=1), pile_dir / "run_absent", quiet=True)
    b = FT.run_protocol(_scene(pile_dir, "off", cycles=1, water_expansion=0.09,
                               void_growth="dilation", void_void_contact=False,
                               voids_per_grain=0.0, freeze_front="none", front_width=0.25),
                        pile_dir / "run_off", quiet=True)
    assert a == b
    ra, rb = _rows(pile_dir / "run_absent"), _rows(pile_dir / "run_off")
    assert ra[0].keys() == rb[0].keys()
    for x, y in zip(ra, rb):
        assert {k: v for k, v in x.items() if not _timing(k)} == \
               {k: v for k, v in y.items() if not _timing(k)}
    r1 = ra[1]
    # the recorded bound is (1 - eta_height) alpha H of the pile before the
    # freeze: cycle 0's own columns, an independent record of eta and H
    bound = (1 - float(ra[0]["eta_height"])) * 0.09 * float(ra[0]["H_top_mm"])
    assert float(r1["rise_bound_mm"]) == pytest.approx(bound, rel=1e-9)
    assert float(r1["dilation_used"]) == FT.FreezeThawConfig().dilation
    assert 0 < float(r1["void_pore_fraction"]) < 1.5
    assert float(r1["overlap_freeze_d"]) <= float(r1["overlap_hold_d"])  # grain-grain only vs walls too


def test_physical_ice_with_peer_void_rules_end_to_end(pile_dir):
    # one cycle with every switch on: the count reached is within 5 % of the
    # target, the growth is (1 + alpha)^(1/3), and the manifest counts the
    # cycles over the bound as the rows say
    import json

    run = pile_dir / "run_on"
    FT.run_protocol(_scene(pile_dir, "on", cycles=1, void_growth="water", void_void_contact=True,
                           voids_per_grain=3.5), run, quiet=True)
    r1 = _rows(run)[1]
    assert abs(float(r1["voids_per_grain"]) - 3.5) <= 0.05 * 3.5
    assert float(r1["dilation_used"]) == pytest.approx(1.09 ** (1 / 3), rel=1e-14)
    man = json.loads((run / "manifest.json").read_text())
    assert man["heave_over_bound"] == int(float(r1["rise_mm"]) > float(r1["rise_bound_mm"]))


def test_a_run_made_before_the_new_keys_still_resumes():
    # a run folder's scene.toml written before these keys existed lacks them;
    # it ran with their defaults, so it matches a resolved scene that has
    # them at their defaults, and only then
    import tomllib

    from ftlab.sim.scene import scene_from_dict

    sc = scene_from_dict(tomllib.loads(SCENE.format(n=10)))
    new = FT.resolved_toml(sc, FT.FreezeThawConfig())
    old = "\n".join(line for line in new.splitlines() if line.split(" = ")[0] not in FT._NEW_KEYS)
    assert old != new
    assert FT._same_but_cycles(old) == FT._same_but_cycles(new)
    changed = FT.resolved_toml(sc, FT.FreezeThawConfig(void_growth="water"))
    assert FT._same_but_cycles(old) != FT._same_but_cycles(changed)


# ------------------------------------------------------------------ a freezing front
def test_front_progress_by_hand():
    # p = clip((s - (1 - w) u) / w, 0, 1), worked by hand at w = 0.25
    u = np.array([0.0, 0.5, 1.0])
    assert FT.front_progress(u, 0.0, 0.25).tolist() == [0.0, 0.0, 0.0]
    assert FT.front_progress(u, 0.1, 0.25) == pytest.approx([0.4, 0.0, 0.0], abs=1e-15)
    assert FT.front_progress(u, 0.5, 0.25) == pytest.approx([1.0, 0.5, 0.0], abs=1e-15)   # (0.5 - 0.375) / 0.25
    assert FT.front_progress(u, 0.8, 0.25) == pytest.approx([1.0, 1.0, 0.2], abs=1e-15)   # (0.8 - 0.75) / 0.25
    assert FT.front_progress(u, 1.0, 0.25).tolist() == [1.0, 1.0, 1.0]                    # every void at full size
    s = np.linspace(0, 1, 11)
    assert all(FT.front_progress(u, x, 1.0).tolist() == [x, x, x] for x in s)             # width 1: no front
    # each void's progress never falls as the ramp goes on
    p = np.array([FT.front_progress(np.linspace(0, 1, 50), x, 0.3) for x in np.linspace(0, 1, 101)])
    assert (np.diff(p, axis=0) >= 0).all()


def test_front_coordinate_by_hand():
    R, H = 0.005, 0.02
    c = np.array([[R, 0.0, 0.0], [0.0, 0.0, H], [0.0, 0.5 * R, 0.25 * H], [0.6 * R, 0.8 * R, 0.5 * H]])
    assert FT.front_coordinate("wall", c, R, H) == pytest.approx([0.0, 1.0, 0.5, 0.0], abs=1e-15)
    assert FT.front_coordinate("bottom", c, R, H) == pytest.approx([0.0, 1.0, 0.25, 0.5], abs=1e-15)
    assert FT.front_coordinate("top", c, R, H) == pytest.approx([1.0, 0.0, 0.75, 0.5], abs=1e-15)
    with pytest.raises(InputError, match="freeze_front"):
        FT.FreezeThawConfig.from_table({"freeze_front": "side"}, "s.toml")
    for w in (0.0, 1.5):
        with pytest.raises(InputError, match="front_width"):
            FT.FreezeThawConfig.from_table({"freeze_front": "wall", "front_width": w}, "s.toml")
    # a width without a front would be ignored: refused by name (the default width is what a resolved scene writes)
    with pytest.raises(InputError, match=r"'front_width' = 0.5 is set, but freeze_front = .none."):
        FT.FreezeThawConfig.from_table({"front_width": 0.5}, "s.toml")
    assert FT.FreezeThawConfig.from_table({"front_width": 0.25}, "s.toml").freeze_front == "none"


def test_a_front_grows_the_same_ice_in_another_order(pile_dir):
    # one cycle from the same pile, the voids growing at once and behind a front from the wall: at the end
    # of the hold every void has the same radius (r0 F: the same ice), but the grains were pushed in another
    # order, so the cycle differs. With link_rest "grow" (per-link rest lengths from two voids' factors)
    # too. The front off ("none") is the default path: test_switches_off_reproduce_today_bit_for_bit.
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.state import VOID

    frozen = {}
    rows = {}
    for front, rest in (("none", "fixed"), ("wall", "fixed"), ("bottom", "grow")):
        name = f"front_{front}_{rest}"
        run = pile_dir / f"run_{name}"
        FT.run_protocol(_scene(pile_dir, name, cycles=1, void_growth="water", freeze_front=front,
                               link_rest=rest, write_frozen=True), run, quiet=True)
        st, _ = load_snapshot(run / "snapshots" / "frozen_001.npz")
        v = st.kind == VOID
        frozen[front] = dict(zip(st.id[v].tolist(), st.radius[v].tolist()))
        rows[front] = _rows(run)[1]
    assert frozen["wall"] == frozen["none"] == frozen["bottom"]          # the same voids, the same final radii
    assert rows["wall"]["n_voids"] == rows["none"]["n_voids"]
    assert float(rows["wall"]["dilation_used"]) == float(rows["none"]["dilation_used"])
    assert rows["wall"]["rise_mm"] != rows["none"]["rise_mm"]            # another push: another trajectory
    assert rows["wall"]["eta_bulk"] != rows["none"]["eta_bulk"]
