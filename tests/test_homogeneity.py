"""`ftlab homogeneity`: displacement profiles, the roll measure and the radial profile on constructed runs
whose answers are known by construction."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ftlab.cli import main
from ftlab.errors import InputError
from ftlab.sim.io import save_snapshot
from ftlab.sim.state import State
from ftlab.structure import homogeneity as H

D = 1e-3  # grain diameter, m
R = 5e-3  # tube radius, m


def _lattice(spacing=1.23 * D, layers=20):
    """Grain centres on a square lattice inside the tube (every sphere inside it), floor at 0; no centre at a
    whole number of d below the top (1.23 d: a bin edge would then rest on round-off)."""
    g = np.arange(-R, R + 1e-12, spacing)
    x, y = np.meshgrid(g, g)
    xy = np.c_[x.ravel(), y.ravel()]
    xy = xy[np.hypot(*xy.T) < R - 0.6 * D]
    z = 0.5 * D + spacing * np.arange(layers)
    return np.array([[px, py, pz] for pz in z for px, py in xy])


def _run(tmp_path, name, frames):
    run = tmp_path / name
    (run / "snapshots").mkdir(parents=True)
    (run / "scene.toml").write_text(f'name = "{name}"\n[container]\nkind = "cylinder"\ndiameter = {2 * R}\n')
    for c, pos in enumerate(frames):
        save_snapshot(run / "snapshots" / f"cycle_{c:03d}.npz", State.spheres(pos, 0.5 * D, 2500.0))
    return run


def test_uniform_compaction_has_no_roll_and_the_analytic_profile(tmp_path):
    # every grain moves down by eps * z each cycle (uniform vertical strain): core and ring move alike at every
    # depth, so the roll measure is 0 (to round-off); a bin's mean dz is -eps * (its grains' mean z) / d
    p0 = _lattice()
    eps = 0.01
    frames = [p0 * [1, 1, (1 - eps) ** k] for k in range(4)]
    run = _run(tmp_path, "uniform", frames)
    rows = H.displacement_profile(run)
    ro = H.roll(rows)
    assert ro["cycles"] == 3
    assert abs(ro["core_minus_ring_d"]) < 1e-12
    top = float(p0[:, 2].max() + 0.5 * D)
    for r in rows:
        if r["cycle"] == 1:
            z = p0[:, 2]
            depth = (top - z) / D
            ring = np.hypot(p0[:, 0], p0[:, 1]) > R / 2
            sel = (np.floor(depth) == math.floor(r["depth_d"])) & (ring if r["region"] == "ring" else ~ring)
            assert r["dz_mean_d"] == pytest.approx(-eps * z[sel].mean() / D, rel=1e-12)
            assert r["dxy_mean_d"] == 0.0


def test_a_constructed_roll_is_measured_exactly(tmp_path):
    # the core (r < R/2) goes up by a, the ring down by b, every cycle: core - ring = a + b, every cycle up
    p0 = _lattice()
    core = np.hypot(p0[:, 0], p0[:, 1]) < R / 2
    a, b = 0.02 * D, 0.005 * D
    step = np.where(core, a, -b)
    frames = [p0 + np.c_[0 * step, 0 * step, k * step] for k in range(5)]
    ro = H.roll(H.displacement_profile(_run(tmp_path, "roll", frames)))
    assert ro["core_minus_ring_d"] == pytest.approx((a + b) / D, rel=1e-9)
    assert ro["cycles_core_up"] == ro["cycles"] == 4
    assert ro["ci95_hi"] - ro["ci95_lo"] < 1e-9  # the same value every cycle: no spread


def _slab_volume(zc, a, z0, z1):
    """Volume of the sphere (centre height zc, radius a) between the planes z0 and z1."""
    lo, hi = max(z0 - zc, -a), min(z1 - zc, a)
    if hi <= lo:
        return 0.0
    return math.pi * (a * a * (hi - lo) - (hi ** 3 - lo ** 3) / 3.0)


def test_radial_profile_integrates_to_the_exact_solid_fraction(tmp_path):
    # the shells' phi weighted by their areas is the solid fraction of the slab, known exactly from the spheres'
    # slab volumes; binomial error of 400 000 points ~8e-4 (4 sigma: 0.0032); shells beyond every sphere: 0
    p0 = _lattice()
    run = _run(tmp_path, "lattice", [p0, p0])
    rows = H.radial_profile(H.snapshots(run)[0], R)
    z0, z1 = 0.0 + 2 * D, float(p0[:, 2].max()) + 0.5 * D - 3 * D
    exact = sum(_slab_volume(z, 0.5 * D, z0, z1) for z in p0[:, 2]) / (math.pi * R * R * (z1 - z0))
    shell = 0.1 * D
    r_in = np.array([q["r_over_d"] * D - 0.5 * shell for q in rows])
    area = (r_in + shell) ** 2 - r_in ** 2
    phi = np.array([q["phi"] for q in rows])
    assert float((phi * area).sum() / area.sum()) == pytest.approx(exact, abs=0.0032)
    reach = float(np.hypot(p0[:, 0], p0[:, 1]).max() + 0.5 * D)
    outside = [q["phi"] for q in rows if (q["r_over_d"] * D - 0.5 * shell) > reach]
    assert outside and max(outside) == 0.0


def test_cli_writes_the_tables_and_refuses_bad_runs(tmp_path, capsys):
    p0 = _lattice(layers=12)
    frames = [p0 + [0, 0, -0.001 * D * k] for k in range(3)]
    run = _run(tmp_path, "cli", frames)
    assert main(["homogeneity", str(run), "--out", str(tmp_path / "h"), "--points", "20000"]) == 0
    for f in ("displacement.csv", "roll.csv", "radial.csv", "homogeneity.png", "homogeneity.json"):
        assert (tmp_path / "h" / f).is_file()
    import pandas as pd

    ro = pd.read_csv(tmp_path / "h" / "roll.csv")
    assert list(ro["run"]) == ["cli"] and abs(float(ro["core_minus_ring_d"].iloc[0])) < 1e-9  # a uniform shift
    assert "cli: " in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    assert main(["homogeneity", str(tmp_path / "empty"), "--out", str(tmp_path / "h2")]) == 2
    err = capsys.readouterr().err
    assert "no snapshots/cycle_NNN.npz" in err and len(err.strip().splitlines()) == 1
    one = _run(tmp_path, "one", [p0])
    assert main(["homogeneity", str(one), "--out", str(tmp_path / "h3")]) == 2
    assert "one snapshot only" in capsys.readouterr().err
    other = _run(tmp_path, "other", [p0, p0[:-1]])
    with pytest.raises(InputError, match="different grains"):
        H.displacement_profile(other)
    assert main(["homogeneity", str(run), "--out", str(tmp_path / "h4"), "--tube-radius", "-1"]) == 2
    assert "tube radius" in capsys.readouterr().err


def test_an_ensemble_folder_is_its_realisations(tmp_path, capsys):
    # ENSEMBLE/runs/SCENE/rNNN/out: every realisation with two cycles or more, labelled SCENE/rNNN; one with a
    # single snapshot (still pouring) is left out with a note
    p0 = _lattice(layers=10)
    ens = tmp_path / "ens"
    for i, n in enumerate((3, 1)):
        _run(ens / "runs" / "quick" / f"r{i:03d}", "out", [p0] * n)
    (ens / "ensemble.toml").write_text("realisations = 2\n")
    assert main(["homogeneity", str(ens), "--out", str(tmp_path / "h"), "--points", "20000", "--no-plot"]) == 0
    import pandas as pd

    assert list(pd.read_csv(tmp_path / "h" / "roll.csv")["run"]) == ["quick/r000"]
    assert "1 of 2 realisations have fewer than two cycles" in capsys.readouterr().err
