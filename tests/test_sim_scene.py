"""Scenes, snapshots and the text export."""
import tomllib

import numpy as np
import pytest

from ftlab.errors import InputError, NumericalError
from ftlab.sim.io import load_snapshot, save_snapshot, write_xyz
from ftlab.sim.scene import Scene, load_scene, scene_from_dict
from ftlab.sim.state import State


def test_shipped_scenes_load_and_round_trip(repo_dir):
    # Reference: to_toml writes every resolved value; loading it again gives
    # the same Scene (source aside).
    for path in sorted((repo_dir / "scenes").glob("*.toml")):
        if not (path.name.startswith("bench_") or path.name.startswith("pour_")):
            continue
        sc = load_scene(path)
        again = scene_from_dict(tomllib.loads(sc.to_toml()), "again")
        assert again == Scene(**{**sc.__dict__, "source": "again"})


def test_unknown_key_names_file_table_and_key(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[contact]\nkn = 100.0\nfriciton = 0.3\n")
    with pytest.raises(InputError, match=r"s\.toml.*\[contact\].*'friciton'"):
        load_scene(p)
    p.write_text("[contakt]\nkn = 1.0\n")
    with pytest.raises(InputError, match="contakt"):
        load_scene(p)
    p.write_text("[time]\ndt = \"fast\"\n")
    with pytest.raises(InputError, match=r"\[time\].*'dt'"):
        load_scene(p)
    p.write_text("[grains]\ncount = 1.5\n")
    with pytest.raises(InputError, match="integer"):
        load_scene(p)


def test_freeze_thaw_table_validated_at_load_and_defaults_written(tmp_path):
    # One validator for every table: [freeze_thaw] typos fail at load, naming
    # the key; the table becomes a frozen FreezeThawConfig with every default.
    from ftlab.sim.freeze_thaw import FreezeThawConfig

    p = tmp_path / "s.toml"
    p.write_text("seed = 7\n[freeze_thaw]\ncycles = 3\nanything = {a = 1}\n")
    with pytest.raises(InputError, match=r"s\.toml: table \[freeze_thaw\]: unknown key 'anything'"):
        load_scene(p)
    p.write_text("seed = 7\n[freeze_thaw]\ncycles = 3\n")
    sc = load_scene(p)
    assert sc.freeze_thaw == FreezeThawConfig(cycles=3) and sc.seed == 7
    d = tomllib.loads(sc.to_toml())
    assert d["contact"]["kn"] == 5000.0 and d["time"]["dt"] == "auto" and d["freeze_thaw"]["cycles"] == 3
    assert d["freeze_thaw"]["dilation"] == FreezeThawConfig().dilation
    # auto dt = dt_fraction x t_c, t_c = pi / (w0 sqrt(1 - zeta^2)) of two mean grains
    assert sc.resolved_dt() == pytest.approx(0.02 * 3.681e-5, rel=1e-3)  # LAMMPS scene.in prints t_c = 3.681e-5 s


def test_inherit_is_spelled_by_leaving_the_key_out(tmp_path):
    # Reference: docs/scenes.md. A left-out wall key takes the grains' value;
    # an old scene's -1.0 means the same; a given value is kept; the written
    # scene leaves inheriting keys out, so it loads back to the same Scene.
    p = tmp_path / "s.toml"
    for text in ("[contact]\nkn = 8000.0\n", "[contact]\nkn = 8000.0\nwall_kn = -1.0\n"):
        p.write_text(text)
        sc = load_scene(p)
        assert sc.contact.wall_kn is None
        assert float(sc.engine_params().wall_kn[0]) == 8000.0
        assert "wall_kn" not in tomllib.loads(sc.to_toml())["contact"]
        assert scene_from_dict(tomllib.loads(sc.to_toml()), str(p)) == sc
    p.write_text("[contact]\nkn = 8000.0\nwall_kn = 3000.0\n[prep]\nfriction = 1.0\n")
    sc = load_scene(p)
    assert float(sc.engine_params().wall_kn[0]) == 3000.0
    assert sc.prep_friction() == (1.0, 1.0, 0.0)  # wall: prep.friction; rolling: contact's
    # the wall's tangential spring: kt_ratio unless given (0: the LAMMPS peer's wall/gran)
    p.write_text("[contact]\nkt_ratio = 0.3\n")
    assert float(load_scene(p).engine_params().wall_kt_ratio[0]) == 0.3
    p.write_text("[contact]\nkt_ratio = 0.3\nwall_kt_ratio = 0.0\n")
    sc = load_scene(p)
    assert float(sc.engine_params().wall_kt_ratio[0]) == 0.0 and float(sc.engine_params().kt_ratio[0, 0]) == 0.3
    assert scene_from_dict(tomllib.loads(sc.to_toml()), str(p)) == sc
    p.write_text("[contact]\nwall_kt_ratio = nan\n")
    with pytest.raises(InputError, match="wall_kt_ratio"):
        load_scene(p)


def test_snapshot_round_trip_and_refuses_nan(tmp_path):
    st = State.spheres(np.random.default_rng(0).random((5, 3)), 0.1, 1000.0)
    st.pair_ids = np.array([[0, 1]])
    st.pair_shear = np.array([[1e-6, 0, 0]])
    st.step, st.time = 12, 3.5
    save_snapshot(tmp_path / "a.npz", st, extra={"phase": "x", "arr": np.arange(3)})
    back, extra = load_snapshot(tmp_path / "a.npz")
    for k in ("pos", "vel", "radius", "mass", "kind", "id", "pair_ids", "pair_shear"):
        assert np.array_equal(getattr(back, k), getattr(st, k))
    assert back.step == 12 and back.time == 3.5 and extra["phase"] == "x"
    assert np.array_equal(extra["arr"], np.arange(3))
    assert back.rng().random() == st.rng().random()
    st.pos[0, 0] = np.nan
    with pytest.raises(NumericalError):
        save_snapshot(tmp_path / "b.npz", st)
    assert not (tmp_path / "b.npz").exists()
    (tmp_path / "c.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError):
        load_snapshot(tmp_path / "c.npz")


def test_dump_export_reads_back(tmp_path):
    # The LAMMPS-dump export holds id, type, x y z radius per particle.
    st = State.spheres(np.arange(6.0).reshape(2, 3), [0.5, 0.25], 1000.0, kind=[0, 1])
    write_xyz(tmp_path / "a.dump", st)
    lines = (tmp_path / "a.dump").read_text().splitlines()
    i = lines.index("ITEM: ATOMS id type x y z radius vx vy vz")
    rows = np.loadtxt(lines[i + 1:])
    assert np.allclose(rows[:, 2:5], st.pos) and np.allclose(rows[:, 5], st.radius)
    assert list(rows[:, 1]) == [1, 2]
    write_xyz(tmp_path / "a.xyz", st, fmt="xyz")
    assert (tmp_path / "a.xyz").read_text().splitlines()[0] == "2"


def test_state_select_and_concat_keep_histories():
    st = State.spheres(np.zeros((4, 3)) + np.arange(4)[:, None], 0.4, 1000.0)
    st.pair_ids = np.array([[0, 1], [2, 3]])
    st.pair_shear = np.array([[1.0, 0, 0], [2.0, 0, 0]])
    sub = st.select([0, 1, 3])
    assert sub.pair_ids.tolist() == [[0, 1]]
    both = sub.concat(st.select([2, 3]))
    assert len(set(both.id.tolist())) == 5
    assert len(both.pair_ids) == 2


def test_truncated_snapshot_is_one_line_error(tmp_path):
    # half of a valid .npz (a copy cut short): zipfile raised BadZipFile, a
    # traceback; it must be an InputError naming the file
    st = State.spheres(np.random.default_rng(0).random((50, 3)), 0.01, 1000.0)
    save_snapshot(tmp_path / "a.npz", st)
    b = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(b[: len(b) // 2])
    with pytest.raises(InputError, match="cut.npz: not an ftlab snapshot"):
        load_snapshot(tmp_path / "cut.npz")
