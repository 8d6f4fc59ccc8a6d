"""benchmarks/ensembles/archive.py: the finished realisations of an ensemble kept and put back, byte for byte,
so that a resumed ensemble skips them and the tables come out the same."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ftlab.ensemble import folder as F
from ftlab.ensemble.study import collect

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "ensembles" / "archive.py"


def _ensemble(root: Path, states: dict) -> Path:
    """Two starts, 3 realisations; states[(start, i)] = (status state, cycles in cycles.csv)."""
    import tomli_w

    root.mkdir(parents=True)
    plan = {"realisations": 3, "scenes": [{"name": s, "cycles": 4, "scene": {}} for s in ("loose", "dense")]}
    (root / "ensemble.toml").write_text(tomli_w.dumps(plan))
    for (start, i), (state, n) in states.items():
        rd = F.run_dir(root, start, i)
        (rd / "out" / "snapshots").mkdir(parents=True)
        (rd / "scene.toml").write_text(f"seed = {10 * len(start) + i}\n")
        (rd / "status.json").write_text(json.dumps({"state": state}))
        rows = ["cycle,eta_bulk,cpu_s"] + [f"{c},{0.58 + 0.001 * c + 0.0001 * i!r},{c * 1.5}" for c in range(n + 1)]
        (rd / "out" / "cycles.csv").write_text("\n".join(rows) + "\n")
        (rd / "out" / "manifest.json").write_text(json.dumps({"cycles": n}))
        (rd / "out" / "snapshots" / "cycle_000.npz").write_bytes(b"x" * 1000)
    return root


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_save_keeps_the_finished_and_restore_puts_them_back(tmp_path):
    states = {(s, i): ("done", 4) for s in ("loose", "dense") for i in range(3)}
    states[("loose", 2)] = ("running", 2)          # interrupted: not kept (it cannot resume without checkpoints)
    ens = _ensemble(tmp_path / "runs" / "ens", states)
    keep = tmp_path / "repo" / "ens"
    r = _run("save", ens, keep)
    assert r.returncode == 0, r.stderr
    assert "5 realisation(s) saved" in r.stdout
    assert not F.run_dir(keep, "loose", 2).exists()
    assert not list(keep.rglob("*.npz"))                 # snapshots stay behind
    src = F.run_dir(ens, "dense", 1) / "out" / "cycles.csv"
    assert (F.run_dir(keep, "dense", 1) / "out" / "cycles.csv").read_bytes() == src.read_bytes()
    # saving again copies nothing new
    assert "0 realisation(s) saved" in _run("save", ens, keep).stdout

    fresh = tmp_path / "runs2" / "ens"
    r = _run("restore", keep, fresh)
    assert r.returncode == 0, r.stderr
    assert "5 realisation(s) restored" in r.stdout
    for s, i in states:
        want = F.is_complete(F.run_dir(ens, s, i), 4)
        assert F.is_complete(F.run_dir(fresh, s, i), 4) == want
    # the same tables from the restored folder as from the original, realisation by realisation
    a, ka = collect([("x", ens, 0.0)], cycles=4)
    b, kb = collect([("x", fresh, 0.0)], cycles=4)
    assert ka == kb == 4 and a.equals(b) and len(a) == 5 * 5


def test_restore_never_replaces_a_longer_run_and_refuses_another_plan(tmp_path):
    ens = _ensemble(tmp_path / "a", {("loose", 0): ("done", 4), ("dense", 0): ("done", 4)})
    keep = tmp_path / "keep"
    _run("save", ens, keep)
    live = _ensemble(tmp_path / "b", {("loose", 0): ("done", 6)})
    before = (F.run_dir(live, "loose", 0) / "out" / "cycles.csv").read_text()
    r = _run("restore", keep, live)
    assert "1 realisation(s) restored" in r.stdout       # dense r000 only
    assert (F.run_dir(live, "loose", 0) / "out" / "cycles.csv").read_text() == before
    other = tmp_path / "c"
    other.mkdir()
    (other / "ensemble.toml").write_text('realisations = 3\n[[scenes]]\nname = "tube"\ncycles = 4\n')
    r = _run("restore", keep, other)
    assert r.returncode == 2 and "restore into the ensemble it was saved from" in r.stderr
    r = _run("save", tmp_path / "nowhere", keep)
    assert r.returncode == 2 and "not an ensemble folder" in r.stderr
    # a setting with nothing finished leaves no folder behind in the repository
    started = _ensemble(tmp_path / "d", {("loose", 0): ("running", 1)})
    r = _run("save", started, tmp_path / "repo_d")
    assert r.returncode == 0 and "0 realisation(s) saved" in r.stdout
    assert not (tmp_path / "repo_d").exists()


@pytest.mark.parametrize("cmd", ["save", "restore"])
def test_usage_errors_name_the_command(cmd):
    r = _run(cmd)
    assert r.returncode == 2 and cmd in r.stderr


def test_partial_tables_refuse_a_start_with_too_few_realisations(tmp_path):
    # benchmarks/ensembles/partial_tables.py at a stop: a setting just begun (one start has fewer than 2
    # realisations at the cycles asked) gets no tables, and says so, instead of an empty realisations.csv
    script = REPO / "benchmarks" / "ensembles" / "partial_tables.py"
    ens = _ensemble(tmp_path / "e", {("loose", 0): ("done", 4), ("loose", 1): ("done", 4), ("dense", 0): ("done", 4),
                                      ("dense", 1): ("running", 2)})
    r = subprocess.run([sys.executable, str(script), str(ens), "--out", str(tmp_path / "t"), "--cycles", "4"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "fewer than 2 realisation(s) of dense" in r.stderr
    assert not (tmp_path / "t").exists()


def test_roundoff_counts_the_rows_that_are_the_same_to_the_last_digit(tmp_path):
    """roundoff.py on two constructed tables: the rms of B − A per start and cycle, and the identical rows."""
    import pandas as pd

    script = REPO / "benchmarks" / "ensembles" / "physics" / "roundoff.py"
    rows = [{"scene": s, "realisation": i, "seed": 7 + i, "cycle": c, "eta_bulk": 0.58 + 0.001 * c + 0.01 * i}
            for s in ("paper_loose", "paper_dense") for i in range(2) for c in range(3)]
    a = pd.DataFrame(rows)
    b = a.copy()
    # one pile of one start moved by ±3e-4 at cycles 1 and 2: rms over the 2 piles = 3e-4 / sqrt(2)
    sel = (b["scene"] == "paper_loose") & (b["realisation"] == 1) & (b["cycle"] > 0)
    b.loc[sel, "eta_bulk"] += 3e-4 * b.loc[sel, "cycle"].map({1: 1, 2: -1})
    a.to_csv(tmp_path / "a.csv", index=False)
    b.iloc[:-1].to_csv(tmp_path / "b.csv", index=False)        # B lacks one row: only the common rows count
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "a.csv"), str(tmp_path / "b.csv"),
                        "--cycles", "1", "2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "| paper_loose | 1 | 2 | 0.0002 |" in r.stdout          # 2.12e-4
    assert "| paper_dense | 2 | 1 | 0.0000 |" in r.stdout          # the row B lacks is not a pile of cycle 2
    assert "rows (pile, cycle) that both have: 11; the same eta_bulk to the last digit: 9" in r.stdout
