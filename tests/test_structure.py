"""Voronoi structure: analytic lattices, volume conservation, Poisson cells,
route against route, bulk statistics, readers, CLI, bad input."""
import json

import numpy as np
import pandas as pd
import pytest

from ftlab.errors import InputError
from ftlab.structure import (Cylinder, PeriodicBox, analyze, aste_guide, bulk_summary, gamma_pdf_std,
                             prism_radius, read_packing, voronoi_cells)
from ftlab.structure.stats import DODECAHEDRON_D3


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def lattice(kind, n, a=1.0):
    g = np.arange(n)
    P = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T.astype(float)
    basis = {"fcc": [[0, 0, 0], [.5, .5, 0], [.5, 0, .5], [0, .5, .5]], "bcc": [[0, 0, 0], [.5, .5, .5]]}[kind]
    return a * np.concatenate([P + b for b in basis])


def rsa_cylinder(n_try, R, H, d, seed):
    """Random sequential addition of non-overlapping spheres (diameter d) with
    centres in the tube (r <= R - d/2, d/2 <= z <= H - d/2): a random pile."""
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n_try):
        r = np.sqrt(rng.random()) * (R - d / 2)
        a = rng.random() * 2 * np.pi
        p = np.array([r * np.cos(a), r * np.sin(a), d / 2 + rng.random() * (H - d)])
        if not pts or np.min(np.sum((np.asarray(pts) - p) ** 2, axis=1)) >= d * d:
            pts.append(p)
    return np.asarray(pts)


@pytest.fixture(scope="module")
def pile():
    R, H, d = 5.0, 10.0, 1.0
    P = rsa_cylinder(5000, R, H, d, seed=7)
    return P, 0.5, Cylinder(R, 0.0, H)


@pytest.fixture(scope="module")
def tall_pile():
    return rsa_cylinder(6000, 3.0, 40.0, 1.0, seed=11)


# ---- analytic lattices -------------------------------------------------------------

@pytest.mark.parametrize("kind,cell,faces", [("fcc", 0.25, 12), ("bcc", 0.5, 14)])
@pytest.mark.parametrize("engine", ["qhull", "clip"])
def test_periodic_lattice_cells(kind, cell, faces, engine):
    # FCC: 4 points per cube of side a -> every cell a^3/4 (rhombic dodecahedron, 12 faces);
    # BCC: 2 points per cube -> a^3/2 (truncated octahedron, 14 faces). Co-spherical input,
    # so this also checks the degenerate-Delaunay handling.
    n, a = 4, 1.3
    P = lattice(kind, n, a)
    df = voronoi_cells(P, 0.1, PeriodicBox((0, 0, 0), (n * a,) * 3), engine=engine)
    np.testing.assert_allclose(df.volume, cell * a**3, rtol=1e-11)
    assert (df.faces == faces).all()
    assert df.bulk.all()


def test_fcc_eta_and_lattice_summary():
    # touching spheres on FCC: radius a/(2 sqrt 2) -> eta = pi / (3 sqrt 2) (Kepler)
    a = 1.0
    P = lattice("fcc", 3, a)
    df = voronoi_cells(P, a / (2 * np.sqrt(2)), PeriodicBox((0, 0, 0), (3 * a,) * 3))
    s = bulk_summary(df)
    assert s["eta"] == pytest.approx(np.pi / (3 * np.sqrt(2)), rel=1e-11)
    assert s["sigma_v"] < 1e-12 * s["mu_v"]
    assert s["k"] is None or s["k"] > 1e12  # a lattice: k infinite, never NaN


@pytest.mark.parametrize("engine", ["qhull", "clip"])
def test_fcc_in_cylinder_interior_cells(engine):
    # an FCC block inside a tube: cells that touch neither wall, bottom nor top are a^3/4
    a = 1.0
    P = lattice("fcc", 6, a) + 0.25 * a
    P[:, :2] -= 3.0 * a
    cyl = Cylinder(4.6 * a, 0.0, 6.0 * a)
    keep = np.hypot(P[:, 0], P[:, 1]) < 4.3 * a
    df = voronoi_cells(P[keep], 0.3, cyl, engine=engine)
    inner = (df.at_wall + df.at_bottom + df.at_top) == 0
    assert inner.sum() > 100
    np.testing.assert_allclose(df.volume[inner], a**3 / 4, rtol=1e-11)
    # the cells fill the tube: sum = pi R^2 H (area-matched prism, see below)
    assert df.volume.sum() == pytest.approx(cyl.volume(), rel=1e-12)


# ---- conservation: clipped cells fill the container ---------------------------------

@pytest.mark.parametrize("engine", ["qhull", "clip"])
def test_cells_fill_the_tube(pile, engine):
    # the M-gon prism has the cylinder's cross-section area, so the cells (which
    # partition the prism exactly) add up to pi R^2 H to round-off
    P, r, cyl = pile
    df = voronoi_cells(P, r, cyl, engine=engine)
    assert df.volume.sum() == pytest.approx(cyl.volume(), rel=1e-12)
    assert (df.volume > 0).all() and df.volume_ok.all()
    assert df.at_wall.sum() > 50 and df.at_bottom.sum() > 10 and df.at_top.sum() > 10


def test_prism_converges_to_cylinder(pile):
    # the prism's surface lies within (pi^2 / 3M^2) R of the cylinder, so a cell's
    # volume moves by at most (its wall area) x that; wall area < 2*pi*R*H, and per
    # cell < (4 d)^2 here: check M = 512 against M = 2048 with that bound
    P, r, cyl = pile
    v1 = voronoi_cells(P, r, cyl, wall_facets=512).volume.to_numpy()
    v2 = voronoi_cells(P, r, cyl, wall_facets=2048).volume.to_numpy()
    gap = np.pi**2 / (3 * 512**2) * cyl.radius
    assert np.max(np.abs(v1 - v2)) <= 16.0 * gap
    assert np.max(np.abs(v1 - v2)) > 0  # the wall cells do move
    assert prism_radius(1.0, 4096) == pytest.approx(1.0 + np.pi**2 / (3 * 4096**2), rel=1e-9)


def test_tangent_wall_overhangs(pile):
    # voro++'s tangent-plane wall keeps, for each cell, a superset of its part inside the
    # cylinder, so no cell is smaller and the sum exceeds pi R^2 H; cells away from the
    # wall are identical
    P, r, cyl = pile
    exact = voronoi_cells(P, r, cyl, wall_facets=2048)
    tang = voronoi_cells(P, r, cyl, wall="tangent")
    gap = np.pi**2 / (3 * 2048**2) * cyl.radius
    assert (tang.volume >= exact.volume - 16 * gap).all()
    assert tang.volume.sum() > cyl.volume() * (1 + 1e-4)
    away = (exact.at_wall == 0) & (tang.at_wall == 0)
    np.testing.assert_allclose(tang.volume[away], exact.volume[away], rtol=1e-12)


def test_open_top(pile):
    # open top: the cells are closed by the plane at max(z + r); those reaching it are
    # flagged volume_ok = 0 and never bulk; all cells still fill pi R^2 (z_max - z_bottom)
    P, r, _ = pile
    cyl = Cylinder(5.0, 0.0, None)
    df = voronoi_cells(P, r, cyl)
    z1 = float(np.max(P[:, 2]) + r)
    assert df.volume.sum() == pytest.approx(np.pi * 25.0 * z1, rel=1e-12)
    assert ((df.volume_ok == 0) == (df.at_top == 1)).all()
    assert not (df.bulk & (df.volume_ok == 0)).any()
    assert df.attrs["z_surface"] < z1


def test_bulk_margin_geometry(pile):
    # bulk = at least M diameters from wall, bottom and (closed) top
    P, r, cyl = pile
    df = voronoi_cells(P, r, cyl, bulk_margin=1.5)
    rho = np.hypot(df.x, df.y)
    expect = (rho <= 5.0 - 1.5) & (df.z >= 1.5) & (df.z <= 10.0 - 1.5)
    assert (df.bulk.astype(bool) == expect).all()


# ---- Poisson points -----------------------------------------------------------------

def test_poisson_voronoi_statistics():
    # Poisson-Voronoi cells in 3-D: var/mean^2 = 0.1790 (Gilbert 1962), i.e. the
    # two-moment Gamma shape 1/0.1790 = 5.586 (Kiang 1966). With N = 12000 cells the
    # standard error of var/mean^2 is 0.179 sqrt((2 + 6/k)/N) = 0.0029; allow 4 SE.
    N = 12000
    rng = np.random.default_rng(12345)
    L = N ** (1 / 3)
    df = voronoi_cells(rng.random((N, 3)) * L, 0.01, PeriodicBox((0, 0, 0), (L, L, L)))
    assert df.volume.sum() == pytest.approx(L**3, rel=1e-12)
    v = df.volume.to_numpy()
    ratio = v.var(ddof=1) / v.mean() ** 2
    assert ratio == pytest.approx(0.1790, abs=4 * 0.0029)
    s = bulk_summary(df, v_min=0.0)
    assert s["k"] == pytest.approx(5.586, rel=4 * 0.0029 / 0.179)
    # the Gamma law is close but not exact for Poisson cells; KS distance small
    assert s["ks"] < 0.02


# ---- route against route ------------------------------------------------------------

def test_qhull_and_clip_routes_agree(pile):
    # two independent constructions of the same cells: circumcentre sums (qhull) and
    # plane-by-plane clipping (numba); every cell to round-off
    P, r, cyl = pile
    a = voronoi_cells(P, r, cyl, engine="qhull")
    b = voronoi_cells(P, r, cyl, engine="clip")
    np.testing.assert_allclose(a.volume, b.volume, rtol=1e-11)
    assert (a.faces == b.faces).all()


def test_voropp_route_agrees(pile):
    # voro++ (pyvoro2 binding, optional) in the bounding box: interior cells to round-off
    pytest.importorskip("pyvoro2")
    P, r, cyl = pile
    a = voronoi_cells(P, r, cyl)
    b = voronoi_cells(P, r, cyl, engine="voro++")
    inner = (a.at_wall + a.at_bottom + a.at_top) == 0
    assert inner.sum() > 100
    np.testing.assert_allclose(a.volume[inner], b.volume[inner], rtol=1e-11)
    n = 4
    P = lattice("fcc", n)
    c = voronoi_cells(P, 0.1, PeriodicBox((0, 0, 0), (n,) * 3), engine="voro++")
    np.testing.assert_allclose(c.volume, 0.25, rtol=1e-11)


# ---- statistics ---------------------------------------------------------------------

def test_gamma_curve_is_standardised():
    # the drawn k-Gamma in standard form has unit area, zero mean and unit variance
    x = np.linspace(-np.sqrt(12.0), 30, 200001)
    f = gamma_pdf_std(x, 12.0)
    dx = x[1] - x[0]
    assert np.sum(f) * dx == pytest.approx(1.0, abs=1e-6)
    assert np.sum(x * f) * dx == pytest.approx(0.0, abs=1e-6)
    assert np.sum(x * x * f) * dx == pytest.approx(1.0, abs=1e-5)


def test_summary_k_and_ks_on_gamma_sample():
    # volumes drawn from a k-Gamma with V_min: the estimator returns k to its sampling
    # error (SE of k ~ k sqrt((2 + 6/k)/N) = 0.2 here) and a KS distance ~ 1/sqrt(N)
    rng = np.random.default_rng(3)
    k, vmin, N = 12.0, 0.6938, 40000
    V = vmin + rng.gamma(k, 0.17 / k, N)
    s = bulk_summary(V, v_min=vmin)
    assert s["k"] == pytest.approx(k, abs=4 * 0.2)
    assert s["ks"] < 2.0 / np.sqrt(N)
    assert s["n_bulk"] == N


def test_dodecahedron_constant():
    # regular dodecahedron of inradius 1/2: edge a = 1/sqrt((25 + 11 sqrt 5)/10),
    # V = 7.6631189606 a^3 = 0.69378 (known value)
    assert DODECAHEDRON_D3 == pytest.approx(0.693786, abs=2e-6)


def test_aste_guide_has_constant_k():
    eta = np.array([0.56, 0.6, 0.64])
    s = aste_guide(eta, k=12.0, grain_diameter=2.0)
    vg = np.pi / 6 * 8.0
    assert ((vg / eta - DODECAHEDRON_D3 * 8.0) ** 2 / s**2) == pytest.approx(12.0, rel=1e-12)


def test_plots_return_axes(pile):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ftlab.structure import plot_pdf, plot_sigma_eta
    P, r, cyl = pile
    df = voronoi_cells(P, r, cyl)
    ax = plot_pdf([df, df.volume.to_numpy()], labels=["bulk", "all"])
    assert len(ax.lines) == 3
    ax2 = plot_sigma_eta([(np.array([0.57, 0.58]), np.array([0.03, 0.028]), "loose")])
    assert ax2.get_xlabel().startswith("$\\eta")
    plt.close("all")


# ---- readers ------------------------------------------------------------------------

def write_dump(path, ids, P, rad, cols=("id", "type", "x", "y", "z", "radius"), diameter=False):
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", str(len(ids)), "ITEM: BOX BOUNDS ff ff ff",
             "-5 5", "-5 5", "0 10", "ITEM: ATOMS " + " ".join(cols)]
    for i, p, r in zip(ids, P, rad):
        val = {"id": i, "type": 1, "x": p[0], "y": p[1], "z": p[2], "radius": r, "diameter": 2 * r, "vx": 0.0}
        lines.append(" ".join(repr(float(val[c])) if c not in ("id", "type") else str(int(val[c])) for c in cols))
    path.write_text("\n".join(lines) + "\n")


def test_dump_any_column_order(tmp_path, pile):
    P, r, cyl = pile
    ids = np.arange(len(P))[::-1] + 10
    rad = np.full(len(P), r)
    write_dump(tmp_path / "a.dump", ids, P, rad)
    write_dump(tmp_path / "b.dump", ids, P, rad, cols=("vx", "diameter", "z", "id", "y", "x"))
    a = read_packing(tmp_path / "a.dump", cylinder_radius=5.0)
    b = read_packing(tmp_path / "b.dump", cylinder_radius=5.0)
    assert (a.ids == np.sort(ids)).all() and (a.ids == b.ids).all()
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.radii, b.radii)
    np.testing.assert_array_equal(a.positions, P[::-1])


def test_shared_lammps_dump(data_dir):
    # the LAMMPS peer's settled pile: 1850 grains of d = 1 mm in a 10 mm tube
    pk = read_packing(data_dir / "lammps/settled_mu0_N1850.dump",
                      cylinder_radius=0.005, z_bottom=0.0)
    assert pk.positions.shape == (1850, 3) and (pk.radii == 0.0005).all()
    assert (pk.ids == np.arange(1, 1851)).all()
    cells, s = analyze(pk.positions, pk.radii, pk.container, ids=pk.ids)
    # every cell is inside the tube: the cells up to the open-top plane fill it
    z1 = float(np.max(pk.positions[:, 2]) + 0.0005)
    assert cells.volume.sum() == pytest.approx(np.pi * 0.005**2 * z1, rel=1e-12)
    # frictionless pour: a dense random packing, eta between RLP and RCP
    assert 0.58 < s["eta"] < 0.66 and s["n_bulk"] > 300


def test_npz_snapshot_keeps_grains(tmp_path, pile):
    # ftlab snapshot layout: pos, radius, kind (0 = grain, 1 = void sphere), id, cylinder_radius
    P, r, cyl = pile
    kind = np.zeros(len(P), int)
    kind[::5] = 1
    np.savez(tmp_path / "s.npz", pos=P, radius=np.full(len(P), r), kind=kind, id=np.arange(len(P)) + 100,
             cylinder_radius=np.float64(5.0))
    pk = read_packing(tmp_path / "s.npz")
    assert len(pk.ids) == (kind == 0).sum() and (pk.ids == np.arange(len(P))[kind == 0] + 100).all()
    assert pk.container.radius == 5.0


def test_sim_snapshot_roundtrip(tmp_path, pile):
    sio = pytest.importorskip("ftlab.sim.io")
    from ftlab.sim.state import State
    P, r, cyl = pile
    n = len(P)
    z = np.zeros((n, 3))
    kind = np.zeros(n, np.int64)
    kind[:3] = 1
    st = State(pos=P, vel=z, omega=z, radius=np.full(n, r), mass=np.ones(n), inertia=np.ones(n),
               kind=kind, id=np.arange(n))
    sio.save_snapshot(tmp_path / "snap.npz", st, extra={"container": {"kind": "cylinder", "radius": 5.0,
                                                                     "bottom": 0.0, "lid": None}})
    pk = read_packing(tmp_path / "snap.npz")
    assert len(pk.ids) == n - 3 and pk.container.radius == 5.0 and pk.container.bottom == 0.0


def test_csv_reader(tmp_path, pile):
    P, r, cyl = pile
    pd.DataFrame({"id": np.arange(len(P)), "x": P[:, 0], "y": P[:, 1], "z": P[:, 2],
                  "diameter": 2 * r}).to_csv(tmp_path / "p.csv", index=False)
    pk = read_packing(tmp_path / "p.csv", cylinder_radius=5.0, z_range=(1.0, 7.0))
    assert (pk.positions[:, 2] >= 1.0).all() and (pk.positions[:, 2] <= 7.0).all()
    assert pk.container.bottom == 1.0 and pk.container.lid == 7.0 and (pk.radii == r).all()


# ---- bad input: one clear line -------------------------------------------------------

def test_dump_types(tmp_path, pile):
    # an ftlab LAMMPS export writes type = kind + 1: keep type 1 (grains), drop 2 (voids)
    P, r, cyl = pile
    write_dump(tmp_path / "t.dump", np.arange(len(P)), P, np.full(len(P), r))
    txt = (tmp_path / "t.dump").read_text().splitlines()
    head, body = txt[:9], txt[9:]
    body = [" ".join([f.split()[0], "2" if k % 4 == 0 else "1"] + f.split()[2:]) for k, f in enumerate(body)]
    (tmp_path / "t.dump").write_text("\n".join(head + body) + "\n")
    pk = read_packing(tmp_path / "t.dump", cylinder_radius=5.0, types=[1])
    assert len(pk.ids) == len(P) - len(P[::4]) and (pk.ids % 4 != 0).all()
    with pytest.raises(InputError, match="no atom of type"):
        read_packing(tmp_path / "t.dump", cylinder_radius=5.0, types=[3])


def test_dump_periodic_flags(tmp_path):
    # 'ITEM: BOX BOUNDS pp pp ff': periodic in x and y, walls in z, without asking
    rng = np.random.default_rng(9)
    Q = rng.random((400, 3)) * [5.0, 5.0, 8.0] + [-5.0, -5.0, 0.0]
    write_dump(tmp_path / "p.dump", np.arange(400), Q, np.full(400, 0.1))
    txt = (tmp_path / "p.dump").read_text().replace("ITEM: BOX BOUNDS ff ff ff\n-5 5\n-5 5\n0 10",
                                                    "ITEM: BOX BOUNDS pp pp ff\n-5 0\n-5 0\n0 8")
    (tmp_path / "p.dump").write_text(txt)
    pk = read_packing(tmp_path / "p.dump")
    assert pk.container == PeriodicBox((-5, -5, 0), (0, 0, 8), periodic=(True, True, False))
    df = voronoi_cells(pk.positions, pk.radii, pk.container)
    assert df.volume.sum() == pytest.approx(200.0, rel=1e-12)


def test_dump_without_radius(tmp_path, pile):
    P, r, cyl = pile
    write_dump(tmp_path / "n.dump", np.arange(len(P)), P, np.full(len(P), r), cols=("id", "type", "x", "y", "z"))
    with pytest.raises(InputError, match="no 'radius' or 'diameter' column; columns found: id type x y z"):
        read_packing(tmp_path / "n.dump", cylinder_radius=5.0)


def test_points_outside_container(pile):
    P, r, cyl = pile
    with pytest.raises(InputError, match="outside the cylinder"):
        voronoi_cells(P, r, Cylinder(3.0, 0.0, 10.0))
    with pytest.raises(InputError, match="below the bottom"):
        voronoi_cells(P, r, Cylinder(5.0, 2.0, 10.0))
    with pytest.raises(InputError, match="above the top plane"):
        voronoi_cells(P, r, Cylinder(5.0, 0.0, 5.0))


def test_too_few_bulk(pile):
    P, r, cyl = pile
    df = voronoi_cells(P, r, cyl, bulk_margin=4.4)
    with pytest.raises(InputError, match="bulk cell"):
        bulk_summary(df)


def test_duplicates_and_shapes(tmp_path, pile):
    P, r, cyl = pile
    with pytest.raises(InputError, match="coincide"):
        voronoi_cells(np.vstack([P, P[:1]]), r, cyl)
    with pytest.raises(InputError, match=r"expected shape \(N, 3\)"):
        voronoi_cells(P[:, :2], r, cyl)
    np.savez(tmp_path / "p.npz", pos=P, radius=np.full(len(P), r))
    with pytest.raises(InputError, match="does not give the tube radius; pass --cylinder-radius"):
        read_packing(tmp_path / "p.npz")


def test_cli(tmp_path, pile, capsys):
    from ftlab.cli import main
    P, r, cyl = pile
    write_dump(tmp_path / "p.dump", np.arange(len(P)) + 1, P, np.full(len(P), r))
    out = tmp_path / "cells.csv"
    rc = main(["voronoi", str(tmp_path / "p.dump"), "--out", str(out), "--cylinder-radius", "5",
               "--z-bottom", "0", "--bulk-margin", "1.5", "--json", "--plot", str(tmp_path / "f.png")])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "cells.summary.json").read_text())
    assert printed == saved["summary"]
    cells = pd.read_csv(out)
    assert {"id", "volume", "bulk", "faces"} <= set(cells.columns)
    assert printed["n_bulk"] == int(cells.bulk.sum())
    assert (tmp_path / "f.png").stat().st_size > 1000
    assert (tmp_path / "f_sigma_eta.png").stat().st_size > 1000
    # several snapshots: one table with a 'snapshot' column, one summary per snapshot
    rc = main(["voronoi", str(tmp_path / "p.dump"), str(tmp_path / "p.dump"), "--out", str(tmp_path / "two.csv"),
               "--cylinder-radius", "5", "--z-bottom", "0", "--bulk-margin", "1.5", "--bulk-only", "--json"])
    both = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(both) == 2 and both[0]["n_bulk"] == printed["n_bulk"]
    assert both[0]["mu_v"] == pytest.approx(printed["mu_v"], rel=1e-12)
    assert set(pd.read_csv(tmp_path / "two.csv").snapshot) == {0, 1}
    # the tube is not given: exit 2 with one line naming the option
    rc = main(["voronoi", str(tmp_path / "p.dump"), "--out", str(tmp_path / "c2.csv")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--cylinder-radius" in err and len(err.splitlines()) == 1
    # a different run into the same place is refused
    rc = main(["voronoi", str(tmp_path / "p.dump"), "--out", str(out), "--cylinder-radius", "5",
               "--bulk-margin", "1.0"])
    assert rc == 2 and "different run" in capsys.readouterr().err


@pytest.mark.parametrize("lid", [10.0, None])
def test_bulk_only_path_matches(pile, lid):
    # cells="bulk" (the per-cycle fast path) skips wall cells but must give the same
    # bulk set, the same bulk volumes and so the same summary as building every cell
    P, r, _ = pile
    cyl = Cylinder(5.0, 0.0, lid)
    full = voronoi_cells(P, r, cyl, bulk_margin=1.0)
    fast = voronoi_cells(P, r, cyl, bulk_margin=1.0, cells="bulk")
    assert (full.bulk == fast.bulk).all() and full.bulk.sum() > 50
    b = full.bulk == 1
    np.testing.assert_array_equal(full.volume[b], fast.volume[b])
    assert bulk_summary(full) == bulk_summary(fast)
    skipped = fast.at_wall == -1
    assert skipped.sum() > 50 and (fast.volume_ok[skipped] == 0).all() and (fast.volume[skipped] == 0).all()


def test_snapshot_container_from_scene(tmp_path, pile):
    # ftlab sim run lays out RUN/scene.toml and RUN/snapshots/cycle_NNN.npz: the tube comes
    # from the scene's [container] table (diameter, bottom, lid_height)
    P, r, cyl = pile
    (tmp_path / "snapshots").mkdir()
    (tmp_path / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 10.0\n'
                                         'bottom = true\nlid_height = 0.0\n')
    np.savez(tmp_path / "snapshots" / "cycle_000.npz", pos=P, radius=np.full(len(P), r),
             kind=np.zeros(len(P), int), id=np.arange(len(P)))
    pk = read_packing(tmp_path / "snapshots" / "cycle_000.npz")
    assert pk.container.radius == 5.0 and pk.container.bottom == 0.0 and pk.container.lid is None


@pytest.mark.parametrize("engine", ["qhull", "clip", "voro++"])
def test_slabs_match_one_tessellation(monkeypatch, tall_pile, engine):
    # long tubes are tessellated in overlapping slabs (linear cost); the cells kept from
    # each slab are certified, so they equal the cells of one tessellation of the
    # whole tube to round-off
    import ftlab.structure.tessellation as T
    if engine == "voro++":
        pytest.importorskip("pyvoro2")
    P = tall_pile
    cyl = Cylinder(3.0, 0.0, None)
    monkeypatch.setattr(T, "SLAB_POINTS", 10**9)
    one = voronoi_cells(P, 0.5, cyl, engine=engine, bulk_margin=1.0)
    monkeypatch.setattr(T, "SLAB_POINTS", 100)
    slabs = voronoi_cells(P, 0.5, cyl, engine=engine, bulk_margin=1.0)
    assert len(P) > 400
    np.testing.assert_allclose(slabs.volume, one.volume, rtol=1e-12)
    for c in ("faces", "bulk", "at_wall", "at_bottom", "at_top", "volume_ok"):
        assert (slabs[c] == one[c]).all(), c


def test_scipy_voronoi_convexhull_route(pile):
    # a third construction, the one the LAMMPS peer's measure.py uses: scipy.spatial.Voronoi
    # regions of the grain centres, each interior cell's volume = ConvexHull(vertices)
    from scipy.spatial import ConvexHull, Voronoi
    P, r, cyl = pile
    df = voronoi_cells(P, r, cyl)
    vor = Voronoi(P)
    inner = np.nonzero(((df.at_wall + df.at_bottom + df.at_top) == 0).to_numpy())[0]
    assert inner.size > 100
    ref = np.array([ConvexHull(vor.vertices[vor.regions[vor.point_region[i]]]).volume for i in inner])
    np.testing.assert_allclose(df.volume.to_numpy()[inner], ref, rtol=1e-11)


@pytest.mark.slow
def test_poisson_voronoi_statistics_large():
    # the same moments with 150 000 Poisson points in a tube (cells="all", prism wall):
    # the 30 000-odd interior cells are unaffected by the walls; SE of var/mean^2 with
    # n cells is 0.179 sqrt((2 + 6/5.59)/n); allow 4 SE. Every cell together fills the tube.
    rng = np.random.default_rng(2024)
    R, H, N = 10.0, 477.0, 150000
    r = R * np.sqrt(rng.random(N))
    a = 2 * np.pi * rng.random(N)
    P = np.column_stack([r * np.cos(a), r * np.sin(a), H * rng.random(N)])
    df = voronoi_cells(P, 0.01, Cylinder(R, 0.0, H))
    assert df.volume.sum() == pytest.approx(np.pi * R * R * H, rel=1e-12)
    inner = ((df.at_wall + df.at_bottom + df.at_top) == 0) & (np.hypot(df.x, df.y) < R - 3.0) \
        & (df.z > 3.0) & (df.z < H - 3.0)
    v = df.volume.to_numpy()[inner.to_numpy()]
    se = 0.179 * np.sqrt((2 + 6 / 5.586) / v.size)
    assert v.size > 30000
    assert v.var(ddof=1) / v.mean() ** 2 == pytest.approx(0.1790, abs=4 * se)


@pytest.mark.parametrize("engine", ["qhull", "clip", "voro++"])
def test_box_periodic_xy_walls_z(engine):
    # periodic in x and y, flat floor and lid in z (a common DEM set-up): the cells fill
    # the box, FCC cells away from the walls are a^3/4, and the three engines agree on
    # every cell (flat walls are exact in all of them)
    if engine == "voro++":
        pytest.importorskip("pyvoro2")
    n, a = 4, 1.0
    P = lattice("fcc", n, a) + np.array([0.0, 0.0, 0.3])
    box = PeriodicBox((0, 0, 0), (n * a, n * a, n * a + 0.6), periodic=(True, True, False))
    df = voronoi_cells(P, 0.3, box, engine=engine, bulk_margin=1.0)
    assert df.volume.sum() == pytest.approx(box.volume(), rel=1e-12)
    away = (df.at_bottom == 0) & (df.at_top == 0)
    assert away.sum() > 50 and (df.at_wall == 0).all()
    np.testing.assert_allclose(df.volume[away], a**3 / 4, rtol=1e-11)
    expect_bulk = (df.z >= 1.0 * 2 * 0.3) & (df.z <= n * a + 0.6 - 2 * 0.3)
    assert (df.bulk.astype(bool) == expect_bulk).all()
    rng = np.random.default_rng(5)
    Q = rng.random((3000, 3)) * [8.0, 8.0, 6.0]
    box2 = PeriodicBox((0, 0, 0), (8.0, 8.0, 6.0), periodic=(True, True, False))
    ref = voronoi_cells(Q, 0.05, box2, engine="qhull")
    got = voronoi_cells(Q, 0.05, box2, engine=engine)
    assert got.volume.sum() == pytest.approx(box2.volume(), rel=1e-12)
    np.testing.assert_allclose(got.volume, ref.volume, rtol=1e-10)
    assert (got.at_bottom == ref.at_bottom).all() and (got.at_top == ref.at_top).all()


def test_standardized_lattice_is_one_line_error():
    # equal volumes (a lattice): sigma_v = 0, so (V - mu)/sigma is 0/0; it was
    # NaN (and a histogram traceback in `ftlab voronoi --plot`), now a named InputError
    from ftlab.structure.stats import standardized

    with pytest.raises(InputError, match="same volume"):
        standardized(np.full(8, 0.25))
    np.testing.assert_allclose(standardized(np.array([1.0, 2.0, 3.0])), [-1.0, 0.0, 1.0], rtol=1e-15)


def test_bad_npz_inputs_are_one_line_errors(tmp_path):
    # a truncated .npz (zipfile.BadZipFile) and a radius array of the wrong
    # length (numpy broadcast ValueError) were tracebacks; now InputErrors
    from ftlab.structure.io import read_packing

    P = np.random.default_rng(1).uniform(-1, 1, (20, 3))
    np.savez(tmp_path / "good.npz", pos=P, radius=np.full(20, 0.1))
    b = (tmp_path / "good.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(b[: len(b) // 2])
    with pytest.raises(InputError, match="cut.npz: not a readable .npz"):
        read_packing(tmp_path / "cut.npz", cylinder_radius=5.0)
    np.savez(tmp_path / "short.npz", pos=P, radius=np.full(7, 0.1))
    with pytest.raises(InputError, match="7 grain sizes for 20 positions"):
        read_packing(tmp_path / "short.npz", cylinder_radius=5.0)
