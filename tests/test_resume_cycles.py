"""Provenance on resume and the exit status of a finished run (issue 22,
defect 6 and "Exit status, decided once").

The cycles are a stand-in (``run_cycle`` returns the pile unchanged, with
the static flag the test chooses): what is checked is the bookkeeping, whose
reference is the run's own files: ``scene.toml``, ``cycles.csv`` and
``manifest.json`` must agree on the number of cycles, and the exit status
must follow the table of docs/sim.md ("Exit status").
"""
import json
import tomllib

import pytest

from ftlab.cli import main
from ftlab.sim import freeze_thaw as FT
from test_bad_input import SCENE, lattice_pile


@pytest.fixture()
def scenes(tmp_path):
    from ftlab.sim.io import save_snapshot

    save_snapshot(tmp_path / "pile.npz", lattice_pile())
    for c in (1, 3):
        (tmp_path / f"c{c}.toml").write_text(SCENE.format(seed=3, count=40, cycles=c, pile="pile.npz"))
    return tmp_path


def stand_in(monkeypatch, static):
    """run_cycle replaced: the pile comes back unchanged; ``static(n)`` says
    whether the n-th call's settle ended static."""
    calls = []

    def fake(st, scene, cfg, threads=None):
        calls.append(1)
        info = {f"t_{k}_s": 0.0 for k in ("voids", "freeze", "thaw", "settle")}
        info.update(static=static(len(calls)), steps=10, rise_mm=0.0, ke_end_mgd=1e-3)
        return st, info

    monkeypatch.setattr(FT, "run_cycle", fake)
    return calls


def agree(run):
    """cycles in scene.toml, rows in cycles.csv, manifest's planned/done."""
    planned = tomllib.loads((run / "scene.toml").read_text())["freeze_thaw"]["cycles"]
    rows = (run / "cycles.csv").read_text().strip().splitlines()[1:]
    man = json.loads((run / "manifest.json").read_text())
    return planned, len(rows) - 1, man["cycles_planned"], man["cycles_done"], man["complete"]


def test_resume_extends_a_finished_run_consistently(scenes, monkeypatch, capsys):
    stand_in(monkeypatch, lambda n: True)
    run = scenes / "run"
    assert main(["sim", "run", str(scenes / "c1.toml"), "--out", str(run), "--quiet"]) == 0
    assert agree(run) == (1, 1, 1, 1, True)
    # more cycles on --resume: the run is extended and every file says 3
    assert main(["sim", "run", str(scenes / "c3.toml"), "--out", str(run), "--resume", "--quiet"]) == 0
    assert agree(run) == (3, 3, 3, 3, True)
    # fewer than done: refused, and the files still agree
    assert main(["sim", "run", str(scenes / "c1.toml"), "--out", str(run), "--resume", "--quiet"]) == 2
    assert "3 cycles are done" in capsys.readouterr().err
    assert agree(run) == (3, 3, 3, 3, True)
    assert not (run / ".lock").exists()


def test_capped_settle_is_exit_0_with_a_warning_and_1_under_strict(scenes, monkeypatch, capsys):
    # cycles 1 and 3 capped (static False), cycle 2 static
    stand_in(monkeypatch, lambda n: n == 2)
    run = scenes / "run"
    assert main(["sim", "run", str(scenes / "c3.toml"), "--out", str(run), "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ftlab: warning:") and "cycles 1, 3" in err[0], err
    man = json.loads((run / "manifest.json").read_text())
    assert man["capped_cycles"] == [1, 3] and man["collapsed_cycles"] == []
    # the same finished run under --strict (resume: nothing left to compute)
    assert main(["sim", "run", str(scenes / "c3.toml"), "--out", str(run), "--resume", "--quiet",
                 "--strict"]) == 1
    assert "cycles 1, 3" in capsys.readouterr().err


def test_all_static_is_silent_exit_0(scenes, monkeypatch, capsys):
    stand_in(monkeypatch, lambda n: True)
    assert main(["sim", "run", str(scenes / "c3.toml"), "--out", str(scenes / "run"), "--quiet",
                 "--strict"]) == 0
    assert capsys.readouterr().err == ""
