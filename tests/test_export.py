"""Exchange with other tools: LAMMPS/LIGGGHTS dumps (multi-frame, gzipped),
extended XYZ, VTK; ``ftlab export``; a dump as ``freeze_thaw.pile``.

References: the arrays each test writes itself (constructed ground truth),
printed with 10 significant digits (%.10g), so read-back positions agree to
a relative 1e-9; a viewer library (meshio, OVITO) reading our files back.
"""
from __future__ import annotations

import gzip
import warnings

import numpy as np
import pytest

from ftlab.cli import main
from ftlab.dump import dump_text, read_dump, read_xyz
from ftlab.errors import InputError
from ftlab.sim.io import load_snapshot, read_state, save_snapshot, write_xyz
from ftlab.sim.state import State

REL = 1e-9  # %.10g round trip


def _state(n=30, nv=10, seed=0):
    rng = np.random.default_rng(seed)
    kind = np.r_[np.zeros(n, int), np.ones(nv, int)]
    rad = np.r_[np.full(n, 5e-4), rng.uniform(1e-4, 2e-4, nv)]
    st = State.spheres(rng.uniform(-4e-3, 4e-3, (n + nv, 3)) + [0, 0, 5e-3], rad, 2500.0, kind=kind,
                       vel=rng.normal(0, 1e-2, (n + nv, 3)))
    st.id[:] = 3 * np.arange(n + nv) + 11  # ids that are not row numbers
    return st


def _frames(tmp_path, k=3, n=12):
    rng = np.random.default_rng(4)
    P = [rng.uniform(0, 1, (n, 3)) for _ in range(k)]
    text = "".join(dump_text(np.arange(1, n + 1), np.ones(n), p, np.full(n, 0.05), timestep=100 * i)
                   for i, p in enumerate(P))
    path = tmp_path / "multi.dump"
    path.write_text(text)
    return path, P


def test_multi_frame_dump_by_index(tmp_path):
    path, P = _frames(tmp_path)
    for k in (0, 1, 2, -1, -3):
        fr = read_dump(path, frame=k)
        np.testing.assert_allclose(fr.positions(), P[k], rtol=REL)
        assert fr.index == k % 3 and fr.n_frames == 3 and fr.timestep == 100 * (k % 3)
    with pytest.warns(UserWarning, match="3 frames; reading the last one"):
        fr = read_dump(path)
    np.testing.assert_allclose(fr.positions(), P[2], rtol=REL)
    with pytest.raises(InputError, match=r"--frame 3: the dump has 3 frame\(s\)"):
        read_dump(path, frame=3)


def test_gzipped_dump_reads_as_plain(tmp_path):
    path, P = _frames(tmp_path)
    gz = tmp_path / "multi.dump.gz"
    gz.write_bytes(gzip.compress(path.read_bytes()))
    a, b = read_dump(path, frame=1), read_dump(gz, frame=1)
    assert a.columns == b.columns and np.array_equal(a.data, b.data)
    # read_packing and the voronoi CLI take the same frame
    from ftlab.structure.io import read_packing

    pk = read_packing(gz, cylinder_radius=5.0, frame=0)
    np.testing.assert_allclose(pk.positions, P[0], rtol=REL)


def test_truncated_gzip_is_one_line(tmp_path):
    path, _ = _frames(tmp_path)
    gz = tmp_path / "cut.dump.gz"
    gz.write_bytes(gzip.compress(path.read_bytes())[:200])
    with pytest.raises(InputError, match="unreadable gzip file"):
        read_dump(gz)


def test_duplicate_ids_refused(tmp_path):
    n = 5
    text = dump_text([1, 2, 3, 3, 5], np.ones(n), np.random.default_rng(1).uniform(0, 1, (n, 3)), np.full(n, 0.1))
    (tmp_path / "dup.dump").write_text(text)
    with pytest.raises(InputError, match="atom id 3 appears 2 times"):
        read_dump(tmp_path / "dup.dump")
    code = main(["voronoi", str(tmp_path / "dup.dump"), "--cylinder-radius", "5", "--out",
                 str(tmp_path / "c.csv")])
    assert code == 2


def test_extended_xyz_round_trip(tmp_path):
    # ftlab's own extended XYZ reads back: ids, kinds, radii, velocities
    st = _state()
    write_xyz(tmp_path / "s.xyz", st, fmt="xyz")
    back = read_state(tmp_path / "s.xyz")
    order = np.argsort(st.id)
    assert np.array_equal(back.id, st.id[order]) and np.array_equal(back.kind, st.kind[order])
    np.testing.assert_allclose(back.pos, st.pos[order], rtol=REL)
    np.testing.assert_allclose(back.radius, st.radius[order], rtol=REL)
    np.testing.assert_allclose(back.vel, st.vel[order], rtol=REL, atol=1e-15)
    # masses from the density (2500 kg/m^3, 4/3 pi r^3)
    np.testing.assert_allclose(back.mass, 2500.0 * 4 / 3 * np.pi * back.radius**3, rtol=1e-8)
    fr = read_xyz(tmp_path / "s.xyz")
    assert fr.box is not None and list(fr.species[:2]) == ["G", "G"]


def _run(tmp_path, cycles=3, frozen=(1, 2)):
    run = tmp_path / "RUN"
    (run / "snapshots").mkdir(parents=True)
    for c in range(cycles):
        st = _state(seed=c)
        save_snapshot(run / "snapshots" / f"cycle_{c:03d}.npz", st.select(st.kind == 0), extra={"cycle": c})
        if c in frozen:
            save_snapshot(run / "snapshots" / f"frozen_{c:03d}.npz", st, extra={"cycle": c})
    return run


def test_export_run_every_format(tmp_path):
    run = _run(tmp_path)
    for fmt, ext in (("lammps", "dump"), ("xyz", "xyz"), ("vtk", "vtk")):
        out = tmp_path / fmt
        assert main(["export", str(run), "--format", fmt, "--out", str(out)]) == 0
        assert sorted(p.name for p in out.iterdir()) == [f"cycle_00{c}.{ext}" for c in range(3)]
    # cycle 2 read back from the dump equals the snapshot, grains only
    st, _ = load_snapshot(run / "snapshots" / "cycle_002.npz")
    back = read_state(tmp_path / "lammps" / "cycle_002.dump")
    order = np.argsort(st.id)
    np.testing.assert_allclose(back.pos, st.pos[order], rtol=REL)
    assert back.n == 30 and (back.kind == 0).all()


def test_export_cycles_and_voids(tmp_path, capsys):
    run = _run(tmp_path)
    out = tmp_path / "v"
    assert main(["export", str(run), "--with-voids", "--cycles", "2", "--out", str(out)]) == 0
    assert [p.name for p in out.iterdir()] == ["frozen_002.dump"]
    back = read_state(out / "frozen_002.dump")
    assert back.n == 40 and (back.kind == 1).sum() == 10  # the voids' kind column
    # a cycle the run does not have, a malformed spec: one line, exit 2
    for spec, msg in (("7", "cycle 7 is not in the run; it has 1-2"), ("2-1", "runs backwards"),
                      ("x", "expected 'all', 'last'")):
        assert main(["export", str(run), "--with-voids", "--cycles", spec, "--out", str(out)]) == 2
        assert msg in capsys.readouterr().err
    # no frozen states: the message names the scene key
    run2 = _run(tmp_path / "b", frozen=())
    assert main(["export", str(run2), "--with-voids", "--out", str(tmp_path / "w")]) == 2
    assert "freeze_thaw.write_frozen = true" in capsys.readouterr().err


def test_export_refuses_to_overwrite_other_content(tmp_path, capsys):
    run = _run(tmp_path)
    out = tmp_path / "o"
    assert main(["export", str(run), "--cycles", "last", "--out", str(out)]) == 0
    assert main(["export", str(run), "--cycles", "last", "--out", str(out)]) == 0  # same content: fine
    (out / "cycle_002.dump").write_text("mine")
    assert main(["export", str(run), "--cycles", "last", "--out", str(out)]) == 2
    assert "exists and holds something else" in capsys.readouterr().err
    assert (out / "cycle_002.dump").read_text() == "mine"


def test_vtk_opens_in_meshio(tmp_path):
    # a viewer path: meshio (ParaView's formats) reads the legacy VTK back
    meshio = pytest.importorskip("meshio", reason="meshio is in the [test] extra")
    st = _state()
    save_snapshot(tmp_path / "s.npz", st)
    assert main(["export", str(tmp_path / "s.npz"), "--format", "vtk", "--with-voids", "--out", str(tmp_path)]) == 0
    m = meshio.read(tmp_path / "s.vtk")
    np.testing.assert_allclose(m.points, st.pos, rtol=REL)
    # scalars come back as (N, 1) columns
    np.testing.assert_allclose(m.point_data["radius"].ravel(), st.radius, rtol=REL)
    assert np.array_equal(m.point_data["id"].ravel(), st.id) and np.array_equal(m.point_data["kind"].ravel(), st.kind)
    np.testing.assert_allclose(m.point_data["velocity"], st.vel, rtol=REL, atol=1e-15)
    assert m.cells[0].type == "vertex" and len(m.cells[0].data) == st.n


def test_dump_and_xyz_open_in_ovito(tmp_path):
    # OVITO's own readers (the viewer labs use) take the exports
    io = pytest.importorskip("ovito.io", reason="the ovito Python module is optional (pip install ovito)")
    st = _state()
    save_snapshot(tmp_path / "s.npz", st)
    for fmt, ext in (("lammps", "dump"), ("xyz", "xyz")):
        assert main(["export", str(tmp_path / "s.npz"), "--format", fmt, "--with-voids", "--out",
                     str(tmp_path)]) == 0
        data = io.import_file(str(tmp_path / f"s.{ext}")).compute()
        p = data.particles
        assert p.count == st.n
        order = np.argsort(np.asarray(p.identifiers))
        np.testing.assert_allclose(np.asarray(p.positions)[order], st.pos[np.argsort(st.id)], rtol=REL)
        # OVITO keeps radii in float32: relative 2^-23 = 1.2e-7
        np.testing.assert_allclose(np.asarray(p["Radius"])[order], st.radius[np.argsort(st.id)], rtol=2e-7)


def test_lammps_dump_as_pile(data_dir, tmp_path):
    # the LAMMPS peer's settled pile (tests/data/README.md): 1850 grains of
    # d = 1 mm, ids 1..1850, read as a freeze-thaw starting pile
    from ftlab.sim.io import read_pile
    from ftlab.sim.scene import load_scene

    scene_text = 'name = "p"\nseed = 1\n[container]\nkind = "cylinder"\ndiameter = 0.010\n' \
                 '[grains]\ncount = 1850\ndiameter = 0.001\n'
    (tmp_path / "s.toml").write_text(scene_text)
    scene = load_scene(tmp_path / "s.toml")
    st = read_pile(data_dir / "lammps/settled_mu0_N1850.dump", scene)
    assert st.n == 1850 and np.array_equal(st.id, np.arange(1, 1851))
    # mass of a 1 mm glass sphere at the scene's density: 2500 * pi/6 * 1e-9 kg
    np.testing.assert_allclose(st.mass, 2500.0 * np.pi / 6 * 1e-9, rtol=1e-12)
    assert np.abs(st.vel).max() > 0  # the dump's vx vy vz are kept
    (tmp_path / "mm.toml").write_text(scene_text.replace("diameter = 0.001", "diameter = 0.002"))
    with pytest.raises(InputError, match="median grain radius is 0.0005 m, the scene.s is 0.001 m"):
        read_pile(data_dir / "lammps/settled_mu0_N1850.dump", load_scene(tmp_path / "mm.toml"))


def test_run_from_a_dump_writes_frozen_states(tmp_path):
    # end to end: a dump pile -> one freeze-thaw cycle with write_frozen ->
    # the frozen state holds the grains and the voids, at full dilation
    from ftlab.report.demo import TINY_SCENE, tiny_pile
    from ftlab.sim.freeze_thaw import run_protocol

    n = tiny_pile(tmp_path / "p.npz", seed=3)
    st, _ = load_snapshot(tmp_path / "p.npz")
    write_xyz(tmp_path / "pile.dump", st)  # as a LAMMPS dump
    text = TINY_SCENE.format(name="t", seed=3, tube=5e-3, n=n, d=1e-3, pile="pile.dump")
    text = text.replace("cycles = 3", "cycles = 1").replace("bulk_margin = 0.5", "bulk_margin = 0.5\nwrite_frozen = true")
    (tmp_path / "s.toml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # a one-frame dump: no frame warning
        run_protocol(tmp_path / "s.toml", tmp_path / "RUN", quiet=True)  # 1 = a capped settle: legal here
    c0, _ = load_snapshot(tmp_path / "RUN/snapshots/cycle_000.npz")
    np.testing.assert_allclose(np.sort(c0.pos[:, 2]), np.sort(st.pos[:, 2]), rtol=REL)  # the dump's pile
    fz, extra = load_snapshot(tmp_path / "RUN/snapshots/frozen_001.npz")
    voids = fz.kind == 1
    assert (fz.kind == 0).sum() == n and voids.sum() > 0 and extra["cycle"] == 1
    assert not (tmp_path / "RUN/snapshots/frozen_000.npz").exists()
    assert main(["export", str(tmp_path / "RUN"), "--with-voids", "--format", "xyz", "--out",
                 str(tmp_path / "x")]) == 0
    back = read_state(tmp_path / "x" / "frozen_001.xyz")
    assert (back.kind == 1).sum() == voids.sum()
    import pandas as pd

    assert "frozen_state" not in pd.read_csv(tmp_path / "RUN/cycles.csv").columns


def test_voronoi_of_an_export_keeps_grains_only(tmp_path):
    # an export with voids read as a packing: the voids (kind 1) are dropped,
    # as from a snapshot; the grains are the snapshot's, in id order
    from ftlab.structure.io import read_packing

    st = _state()
    save_snapshot(tmp_path / "s.npz", st)
    for fmt, ext in (("lammps", "dump"), ("xyz", "xyz")):
        assert main(["export", str(tmp_path / "s.npz"), "--format", fmt, "--with-voids", "--out",
                     str(tmp_path)]) == 0
        pk = read_packing(tmp_path / f"s.{ext}", cylinder_radius=0.01)
        g = st.select(st.kind == 0)
        order = np.argsort(g.id)
        assert np.array_equal(pk.ids, g.id[order])
        np.testing.assert_allclose(pk.positions, g.pos[order], rtol=REL)


def test_voronoi_frame_and_out_folder(tmp_path):
    # --frame picks the frame (the cells of frame 0 and of the last differ,
    # and frame -1 equals the default), --out creates its folder
    import pandas as pd

    path, P = _frames(tmp_path, k=2, n=40)
    outs = {}
    for tag, extra in (("f0", ["--frame", "0"]), ("last", ["--frame", "-1"]), ("default", [])):
        out = tmp_path / "new" / tag / "cells.csv"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # the default's frame-count warning
            assert main(["voronoi", str(path), "--cylinder-radius", "2.0", "--out", str(out), *extra]) == 0
        outs[tag] = pd.read_csv(out)
    assert np.array_equal(outs["last"].volume, outs["default"].volume)
    assert not np.allclose(outs["f0"].volume, outs["last"].volume)
    # the cells fill the tube up to the open top plane z = max(z) + r: a
    # conservation check that the frame's own positions were used
    for tag, k in (("f0", 0), ("last", 1)):
        z1 = P[k][:, 2].max() + 0.05
        z0 = P[k][:, 2].min() - 0.05
        assert outs[tag].volume.sum() == pytest.approx(np.pi * 2.0**2 * (z1 - z0), rel=1e-9)
