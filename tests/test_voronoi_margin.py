"""`ftlab voronoi` on a run's snapshot uses (and says) the run's bulk margin,
the one its cycles.csv used, so that the command and the report agree."""
from __future__ import annotations

import json

import pytest

from ftlab.cli import main


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from ftlab.report.demo import tiny_pile

    run = tmp_path_factory.mktemp("margin") / "run"
    (run / "snapshots").mkdir(parents=True)
    tiny_pile(run / "snapshots" / "cycle_000.npz", 3, tube=7e-3, layers=10)
    (run / "scene.toml").write_text('name = "m"\n[container]\nkind = "cylinder"\ndiameter = 0.007\n'
                                    '[freeze_thaw]\nbulk_margin = 1.5\n')
    return run


def test_default_margin_is_the_scene_s(run, tmp_path, capsys):
    from ftlab.structure import analyze, read_packing

    rc = main(["voronoi", str(run / "snapshots" / "cycle_000.npz"), "--out", str(tmp_path / "c.csv"), "--json",
               "--bulk-only"])
    assert rc == 0
    out = capsys.readouterr()
    got = json.loads(out.out)
    assert got["bulk_margin"] == 1.5 and "freeze_thaw.bulk_margin" in got["bulk_margin_source"]
    assert "bulk margin 1.5 d" in out.err
    # reference: the same tessellation called with the scene's margin by hand
    pk = read_packing(run / "snapshots" / "cycle_000.npz")
    _, ref = analyze(pk.positions, pk.radii, pk.container, ids=pk.ids, bulk_margin=1.5, cells="bulk")
    assert got["n_bulk"] == ref["n_bulk"] and got["eta"] == pytest.approx(ref["eta"], rel=1e-12)
    # an explicit option wins, and is said
    rc = main(["voronoi", str(run / "snapshots" / "cycle_000.npz"), "--out", str(tmp_path / "d.csv"), "--json",
               "--bulk-only", "--bulk-margin", "1.0"])
    got = json.loads(capsys.readouterr().out)
    assert rc == 0 and got["bulk_margin"] == 1.0 and got["bulk_margin_source"] == "--bulk-margin"
