"""The shipped freeze-thaw scenes keep the ice under its heave bound (issue 16).

The bound: freezing expands the pore water below the top by alpha, so the
top of a rigid-walled pile of incompressible grains can rise by at most
(1 - eta) alpha H (docs/freeze_thaw.md, "Ice").  The fast test checks the
growth each shipped scene asks for against what the ice of its voids may add;
the slow one runs the quick scenes and compares the measured rise with the
bound the run itself records.
"""
from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import pytest

from ftlab.sim.freeze_thaw import FreezeThawConfig, ice_dilation
from ftlab.sim.scene import load_scene

REPO = Path(__file__).resolve().parents[1]


def _freeze_thaw_scenes(folder):
    for path in sorted(folder.glob("*.toml")):
        if "freeze_thaw" in tomllib.loads(path.read_text()):
            yield path


def _growth(path):
    scene = load_scene(path)
    cfg = FreezeThawConfig.from_table(scene.freeze_thaw, str(path))
    return cfg, ice_dilation(cfg, 1.0)


def test_every_shipped_freeze_thaw_scene_grows_its_voids_as_ice():
    # a void's own volume grows by exactly the water's expansion: F^3 = 1 + alpha
    # (void_growth "pore" would hand every void the whole pore's expansion, "dilation" a hand-set factor)
    paths = list(_freeze_thaw_scenes(REPO / "scenes"))
    assert len(paths) >= 6  # quick x2, paper x3, the experiment's tube
    for path in paths:
        cfg, F = _growth(path)
        assert cfg.void_growth == "water", path.name
        assert F ** 3 - 1.0 == pytest.approx(cfg.water_expansion, rel=1e-12), path.name


def test_every_shipped_freeze_thaw_scene_has_one_push():
    # docs/freeze_thaw.md, "One push for every tube": the pore-scale model is the same in every tube. Voids inserted
    # at g = void_radius_fraction of the radius that fits push their grains by (F g - 1) r, and the rise follows in
    # proportion; the worst free-field rise measured at g = 1 was 1.24x the bound (quick dense pile), so g must
    # make (F g - 1)/(F - 1) <= 1/1.24 to keep it under
    gaps = {}
    for path in _freeze_thaw_scenes(REPO / "scenes"):
        cfg, F = _growth(path)
        gaps[path.stem] = cfg.void_radius_fraction
        assert (F * cfg.void_radius_fraction - 1) / (F - 1) <= 1 / 1.24, path.name
    assert set(gaps.values()) == {0.99}, gaps


def test_the_kept_gap1_scenes_are_the_shipped_ones_but_for_the_gap_and_the_step():
    # benchmarks/scenes_gap1: the paper scenes as shipped before the gap, kept so that the ensembles started with
    # them resume (an ensemble compares a scene's content)
    for path in sorted((REPO / "benchmarks" / "scenes_gap1").glob("*.toml")):
        kept = tomllib.loads(path.read_text())
        shipped = tomllib.loads((REPO / "scenes" / path.name).read_text())
        assert "void_radius_fraction" not in kept["freeze_thaw"], path.name
        assert shipped["freeze_thaw"].pop("void_radius_fraction") == 0.99
        # and for the time step the shipped scenes took after (docs/speed_accuracy.md, t_c/12.5)
        assert "void_dt_factor" not in kept["freeze_thaw"] and "settle_dt_factor" not in kept["freeze_thaw"]
        assert shipped["freeze_thaw"].pop("void_dt_factor") == shipped["freeze_thaw"].pop("settle_dt_factor") == 4
        # and for the water the shipped scenes took in the seventh session (dry until then)
        assert "water" not in kept and shipped.pop("water") == WET
        assert kept == shipped, path.name


WET = {"buoyancy": True, "drag": "schiller_naumann", "hindered": True}   # run_study.sh's wet settings


def test_the_shipped_paper_scenes_settle_in_water_and_the_kept_dry_ones_are_them_dry():
    # since the seventh session of 2026-12-24 the paper scenes and the experiment's tube settle in water; the dry
    # scenes shipped until then are kept in benchmarks/scenes_dry/ so that the dry ensembles and probes resume
    # (an ensemble compares a scene's content): the same scene but for the [water] table
    kept = sorted((REPO / "benchmarks" / "scenes_dry").glob("*.toml"))
    assert [p.stem for p in kept] == ["experiment_tube", "paper_brlp", "paper_dense", "paper_loose"]
    for path in kept:
        dry = tomllib.loads(path.read_text())
        shipped = tomllib.loads((REPO / "scenes" / path.name).read_text())
        assert "water" not in dry and shipped.pop("water") == WET, path.name
        assert dry == shipped, path.name
        sc = load_scene(REPO / "scenes" / path.name)
        assert sc.water.on and not sc.water.pour     # the pour stays dry: the start piles are unchanged
    for name in ("quick_loose", "quick_dense"):      # the quick scenes stay dry (the demo's, and their tests')
        assert "water" not in tomllib.loads((REPO / "scenes" / f"{name}.toml").read_text())


def test_the_kept_1p10_scenes_are_what_they_say():
    # benchmarks/scenes_d110: the scenes shipped until 2026-12-24, kept (not shipped) for their benchmarks
    paths = list(_freeze_thaw_scenes(REPO / "benchmarks" / "scenes_d110"))
    assert sorted(p.stem for p in paths) == ["paper_dense", "paper_loose", "quick_dense", "quick_loose"]
    for path in paths:
        cfg, F = _growth(path)
        assert cfg.void_growth == "dilation" and F == 1.10, path.name
        assert load_scene(path).name == path.stem  # the names their runs and ensembles carry
        assert "heaves" in path.read_text()  # the header says why it is not a default


def _rows(run):
    with open(run / "cycles.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
@pytest.mark.parametrize("start", ["loose", "dense"])
def test_quick_scene_rises_less_than_its_heave_bound(tmp_path, start):
    # the shipped quick scene, poured by itself, two cycles: the top's rise during each freeze
    # stays below the bound its run records (measured 0.65-0.80 of it, benchmarks/ice/quick_defaults.csv)
    from ftlab.sim.freeze_thaw import run_protocol

    out = tmp_path / start
    run_protocol(REPO / "scenes" / f"quick_{start}.toml", out, quiet=True,
                 overrides={"freeze_thaw.cycles": 2, "freeze_thaw.write_cells": False})
    rows = [r for r in _rows(out) if int(r["cycle"]) > 0]
    assert len(rows) == 2
    for r in rows:
        rise, bound = float(r["rise_mm"]), float(r["rise_bound_mm"])
        assert 0.0 < rise < bound, (start, r["cycle"], rise, bound)
