"""Pile preparation: a small pour, its outputs, resume, and the paper piles (slow)."""
import json

import numpy as np
import pytest

from ftlab.errors import InputError
from ftlab.sim.pile import make_pile
from ftlab.sim.scene import load_scene, scene_from_dict

TINY = {
    "name": "tiny", "seed": 3,
    "container": {"kind": "cylinder", "diameter": 0.004},
    "grains": {"count": 40, "diameter": 0.001},
    "contact": {"kn": 5000.0, "restitution": 0.2, "friction": 0.5},
    "prep": {"column_fraction": 0.45, "ke_threshold": 1e-5, "check_every": 2000, "max_time": 0.3},
    "output": {"snapshot_every": 4000},
}


def test_small_pile_is_static_contained_and_recorded(tmp_path, raise_on_fp):
    # References: static by the stated criterion (KE per grain < threshold
    # m g d); no grain outside the container; mean overlap of a pile under its
    # own weight ~ m g H / kn << 0.1 % d for kn = 5000 N/m; outputs as documented.
    sc = scene_from_dict(TINY, "tiny")
    st = make_pile(sc, out_dir=tmp_path / "run", quiet=True)
    man = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert man["static"] and man["ke_per_grain_mgd"] < 1e-5 and man["steps"] == st.step > 0
    assert man["wall_s"] > 0 and man["seed"] == 3
    R = 0.002
    r = st.radius
    assert (np.hypot(st.pos[:, 0], st.pos[:, 1]) + r <= R * (1 + 1e-3)).all()
    assert (st.pos[:, 2] - r >= -1e-3 * 0.001).all()
    assert man["pile"]["overlap_mean_over_d"] < 1e-3
    assert (tmp_path / "run" / "pile.npz").exists() and (tmp_path / "run" / "pile.dump").exists()
    assert load_scene(tmp_path / "run" / "scene.toml").grains.count == 40
    # a second run into the same folder is refused, not overwritten
    with pytest.raises(InputError, match="already holds a run"):
        make_pile(sc, out_dir=tmp_path / "run", quiet=True)


def test_resume_continues_from_checkpoint(tmp_path):
    # Reference: a run resumed from its checkpoint reaches a static pile of the
    # same grains (same count, same ids), without redoing the steps before it.
    from ftlab.sim.engine import Engine
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.pile import initial_state

    sc = scene_from_dict(TINY, "tiny")
    out = tmp_path / "run"
    out.mkdir()
    (out / "scene.toml").write_text(sc.to_toml())
    st = initial_state(sc)
    eng = Engine(st, sc.engine_params())
    eng.run(3000)
    save_snapshot(out / "snapshots" / "pile_checkpoint.npz", eng.state, extra={"phase": "deposit"})
    res = make_pile(sc, out_dir=out, resume=True, quiet=True)
    man = json.loads((out / "manifest.json").read_text())
    assert man["static"] and man["steps"] > 3000 and sorted(res.id) == list(range(40))


def test_cli_pile(tmp_path, repo_dir):
    from ftlab.cli import main

    p = tmp_path / "s.toml"
    import tomli_w

    p.write_text(tomli_w.dumps(TINY))
    assert main(["sim", "pile", str(p), "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert main(["sim", "pile", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "r2")]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("which,lo,hi", [("dense", 0.605, 0.625), ("mid", 0.59, 0.61), ("loose", 0.565, 0.585)])
def test_paper_piles_packing_fraction(tmp_path, repo_dir, which, lo, hi):
    # The three start piles for the paper scene: eta_core (slab 4d..H-4d,
    # r < R-2d, analyze.py's definition) within the band around the measured
    # value (0.616, 0.597, 0.576; bulk Voronoi eta 0.612, 0.595, 0.572), i.e.
    # the paper's targets 0.61-0.62, 0.60, 0.57 up to the seed scatter.
    st = make_pile(repo_dir / "scenes" / f"pour_paper_{which}.toml", out_dir=tmp_path / which, quiet=True)
    info = st.extra_pile
    assert info["static"]
    assert lo <= info["eta_core"] <= hi
    assert info["overlap_mean_over_d"] < 1e-3


def test_resume_after_the_deposit_keeps_its_outcome(tmp_path, monkeypatch):
    # A run killed after the deposit's checkpoint (phase "resettle") but before
    # pile.npz / manifest.json: the resumed manifest must report the deposit's
    # outcome as the uninterrupted run does (reference: that run, same process
    # and threads, so the same numbers); it wrote ke_per_grain_mgd = NaN
    # (invalid JSON) and "static": true whatever the deposit did.
    import ftlab.sim.measure as M

    sc = scene_from_dict(TINY, "tiny")
    make_pile(sc, out_dir=tmp_path / "full", quiet=True)
    real = M.pile_summary
    calls = []

    def killed(*a, **k):
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt("killed")
        return real(*a, **k)

    monkeypatch.setattr(M, "pile_summary", killed)
    with pytest.raises(KeyboardInterrupt):
        make_pile(sc, out_dir=tmp_path / "part", quiet=True)
    assert not (tmp_path / "part" / "manifest.json").exists()
    make_pile(sc, out_dir=tmp_path / "part", resume=True, quiet=True)

    def strict(p):  # NaN is not JSON
        return json.loads(p.read_text(), parse_constant=lambda c: pytest.fail(f"{p}: {c} in JSON"))

    a = strict(tmp_path / "full" / "manifest.json")
    b = strict(tmp_path / "part" / "manifest.json")
    for k in ("static", "deposit_static", "ke_per_grain_mgd", "deposit_time_s", "steps"):
        assert a[k] == b[k], k


def test_ke_hotspot_names_the_spinning_rattler():
    # Reference built here: 10 grains, one spinning at w about z and moving
    # at v; the others at rest but one, with a small velocity u. Its share
    # of the total and the rotational part follow from E = m v^2/2 + I w^2/2.
    from ftlab.sim.pile import ke_hotspot
    from ftlab.sim.state import State

    d, rho = 1e-3, 2500.0
    pos = np.column_stack([np.arange(10) * 2 * d, np.zeros(10), np.full(10, d / 2)])
    st = State.spheres(pos, d / 2, rho)
    st.omega[3] = [0.0, 0.0, 20.0]
    st.vel[3] = [1e-3, 0.0, 0.0]
    st.vel[7] = [0.0, 2e-4, 0.0]
    m, inertia = st.mass[0], st.inertia[0]
    assert inertia == pytest.approx(0.1 * m * d**2, rel=1e-12)
    e3 = 0.5 * m * 1e-6 + 0.5 * inertia * 400.0
    e7 = 0.5 * m * 4e-8
    hot = ke_hotspot(st)
    assert hot["id"] == st.id[3] and hot["z_over_d"] == pytest.approx(0.5)
    assert hot["share"] == pytest.approx(e3 / (e3 + e7), rel=1e-12)
    assert hot["rotational_share"] == pytest.approx(0.5 * inertia * 400.0 / e3, rel=1e-12)
    st.vel[:] = 0.0
    st.omega[:] = 0.0
    assert ke_hotspot(st) == {"share": 0.0}
