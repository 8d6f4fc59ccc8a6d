"""`ftlab ensemble`: seeds, the folder contract, bad input, and small real
ensembles through the CLI (a tiny freeze-thaw scene, 3 realisations, 2 cycles):
end to end, resumed after SIGKILL and with a worker killed, each realisation
checked bit for bit against the uninterrupted ensemble (the cycle resume of
``ftlab sim run`` is bit-exact at one thread).
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ftlab.cli import main
from ftlab.ensemble import realisation_seed
from ftlab.ensemble.tables import STAT_COLUMNS, is_ensemble_folder, write_tables



pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test

# 100 grains of 1 mm in a 5 mm tube, short ramps, a gentle freeze (1.05) and a
# water-drag settle: a pour and two cycles in about 4 CPU seconds once numba's
# cache is warm; bulk cells exist (margin 1 d) so eta_bulk is defined.
TINY = """
name = "{name}"
seed = {seed}
[container]
kind = "cylinder"
diameter = 0.005
[grains]
count = 100
diameter = 0.001
density = 2500.0
[contact]
kn = 5000.0
restitution = 0.5
friction = 0.5
[time]
dt_fraction = 0.04
[prep]
friction = {prep_friction}
ke_threshold = 1e-4
check_every = 2500
max_time = 0.1
settle_time_after = 0.0
[freeze_thaw]
cycles = 2
dilation = 1.05
freeze_steps = 3000
hold_steps = 500
thaw_steps = 3000
ramp_chunk = 100
settle_drag_time = 0.002
settle_chunk = 2500
settle_max_steps = 20000
settle_ke = 1e-3
bulk_margin = 1.0
write_cells = false
threads = 1
"""
R_SMALL, C_SHORT = 3, 2
COMPARE = ("eta_bulk", "eta_height", "eta_core", "sigma_v", "steps", "settle_steps")


def _scene(path: Path, name="tiny_loose", seed=5, prep_friction=1.0, extra=""):
    path.write_text(TINY.format(name=name, seed=seed, prep_friction=prep_friction) + extra)
    return path


def test_seed_rule_is_the_seedsequence_spawn():
    # reference: numpy's own spawn of the scene seed; the i-th child does not depend
    # on how many were spawned, so extending an ensemble keeps its first realisations
    kids = np.random.SeedSequence(11).spawn(5)
    assert [realisation_seed(11, i) for i in range(5)] == [int(k.generate_state(1)[0]) for k in kids]
    assert realisation_seed(11, 2) == int(np.random.SeedSequence(11).spawn(3)[2].generate_state(1)[0])
    assert len({realisation_seed(11, i) for i in range(100)}) == 100


def _one_line_exit_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and match in err, err
    return err


def test_bad_input_one_line_exit_2(tmp_path, capsys):
    sc = _scene(tmp_path / "a.toml")
    out = tmp_path / "ens"
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "1", "--out", str(out)], "at least 2")
    # a scene with no freeze-thaw table
    no_ft = tmp_path / "pour.toml"
    no_ft.write_text(sc.read_text().split("[freeze_thaw]")[0])
    _one_line_exit_2(capsys, ["ensemble", str(no_ft), "--realisations", "3", "--out", str(out)],
                     "no [freeze_thaw] table")
    # a scene that names its pile: the realisations would not pour their own
    piled = _scene(tmp_path / "piled.toml", extra='pile = "p.npz"\n')
    _one_line_exit_2(capsys, ["ensemble", str(piled), "--realisations", "3", "--out", str(out)], "pours its own")
    # two scenes of the same name
    _one_line_exit_2(capsys, ["ensemble", str(sc), str(sc), "--realisations", "3", "--out", str(out)],
                     "share the name")
    assert not out.exists()                      # nothing written by a refused call
    # a folder of other files
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "3", "--out", str(tmp_path / "busy")],
                     "no ensemble.toml")


def test_a_folder_holding_a_different_ensemble_is_refused(tmp_path, capsys):
    # the plan written by a first call (prepare only: nothing is run), then the same
    # scene name with another contact law, and then without --resume
    from ftlab.ensemble import folder as F

    out = tmp_path / "ens"
    sc = _scene(tmp_path / "a.toml")
    F.prepare(out, [F.load_scene_for_ensemble(sc)], 3, resume=False)
    assert (out / "ensemble.toml").exists() and len(list((out / "runs" / "tiny_loose").glob("r*"))) == 3
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "3", "--out", str(out)], "--resume")
    other = _scene(tmp_path / "b.toml", prep_friction=0.1)
    _one_line_exit_2(capsys, ["ensemble", str(other), "--realisations", "3", "--out", str(out), "--resume"],
                     "different ensemble")


def test_set_reaches_every_realisation_and_a_resume_must_repeat_it(tmp_path, capsys):
    # --set on the call: each written realisation scene carries the value (the
    # value the test sets, read back from the TOML the realisation will run);
    # the plan records it, so a resume without it is a different ensemble
    import tomllib

    from ftlab.ensemble import folder as F

    out = tmp_path / "ens"
    sc = _scene(tmp_path / "a.toml")
    ov = {"contact.rolling_friction": 0.02, "freeze_thaw.dilation": 1.03}
    runs = F.prepare(out, [F.load_scene_for_ensemble(sc, overrides=ov)], 3, resume=False)
    for _, _, _, rd in runs:
        d = tomllib.loads((rd / "scene.toml").read_text())
        assert d["contact"]["rolling_friction"] == 0.02 and d["freeze_thaw"]["dilation"] == 1.03
        assert d["contact"]["friction"] == 0.5                  # the rest of the scene untouched
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "3", "--out", str(out), "--resume"],
                     "different ensemble")
    # the same --set again is the same ensemble: prepare accepts it and rewrites nothing
    before = [(rd / "scene.toml").read_text() for *_, rd in runs]
    again = F.prepare(out, [F.load_scene_for_ensemble(sc, overrides=ov)], 3, resume=True)
    assert [(rd / "scene.toml").read_text() for *_, rd in again] == before
    # a key the scene loaders refuse, and a value that is not TOML: one line, exit 2
    fresh = tmp_path / "ens2"
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "3", "--out", str(fresh),
                              "--set", "contact.frictoin=0.3"], "frictoin")
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "3", "--out", str(fresh),
                              "--set", "freeze_thaw.drag_law=uniform"], "TOML literal")
    _one_line_exit_2(capsys, ["ensemble", str(sc), "--realisations", "3", "--out", str(fresh),
                              "--set", "freeze_thaw.dilation=-1.0"], "dilation")
    assert not fresh.exists()


def _fake_realisation(rd: Path, eta, seed):
    """A finished realisation folder (constructed, no simulation)."""
    (rd / "out").mkdir(parents=True)
    rows = ["cycle,eta_bulk,eta_height,eta_core,sigma_v,static,cpu_s"]
    for n, e in enumerate(map(float, eta)):
        rows.append(f"{n},{e!r},{e - 0.02!r},{e + 0.01!r},{0.1 - e / 10!r},1,{2.0 if n else 10.0}")
    (rd / "out" / "cycles.csv").write_text("\n".join(rows) + "\n")
    (rd / "status.json").write_text('{"state": "done"}')


def test_tables_on_constructed_realisations(tmp_path):
    # two scenes, 5 realisations of 8 cycles from a Mehta law plus noise; the tables'
    # numbers against numpy on the same values
    rng = np.random.default_rng(0)
    n = np.arange(8)
    reals, truth = [], {}
    for name, d in (("loose", 0.02), ("dense", -0.01)):
        eta = 0.595 - d * np.exp(-n / 3) + 0.001 * rng.normal(size=(5, 8))
        truth[name] = eta
        for i in range(5):
            rd = tmp_path / "runs" / name / f"r{i:03d}"
            _fake_realisation(rd, eta[i], realisation_seed(1, i))
            reals.append((name, i, realisation_seed(1, i), rd, 7))
    summary = write_tables(tmp_path, reals, n_boot=100)
    assert is_ensemble_folder(tmp_path)
    real = pd.read_csv(tmp_path / "realisations.csv")
    assert list(real.columns[:4]) == ["scene", "realisation", "seed", "cycle"]
    assert {"eta_bulk", "eta_height", "eta_core", "sigma_v", "static", "cpu_s"} <= set(real.columns)
    assert len(real) == 2 * 5 * 8
    ens = pd.read_csv(tmp_path / "ensemble.csv")
    assert list(ens.columns) == ["scene", "cycle", "n"] + [f"{c}_{k}" for c in STAT_COLUMNS
                                                           for k in ("mean", "sd", "sem", "lo", "hi")]
    loose = ens[ens["scene"] == "loose"]
    assert np.allclose(loose["eta_bulk_mean"], truth["loose"].mean(0), rtol=0, atol=1e-15)
    assert np.allclose(loose["eta_bulk_sd"], truth["loose"].std(0, ddof=1), rtol=1e-12)
    # t_{0.975, 4} = 2.7764451 (tables)
    assert np.allclose(loose["eta_bulk_hi"] - loose["eta_bulk_mean"],
                       2.7764451 * truth["loose"].std(0, ddof=1) / np.sqrt(5), rtol=1e-6)
    assert (loose["n"] == 5).all()
    s = summary["scenes"]["loose"]
    assert s["n_realisations"] == 5 and s["cycles"] == 7
    for key in ("eta_inf_mehta", "eta_inf_map"):
        assert s[key]["lo"] < s[key]["value"] < s[key]["hi"]
    assert set(summary["common_eta_inf"]) == {"eta_inf_mehta", "eta_inf_map"}
    # CPU: every row's cpu_s: per realisation 10 s (cycle 0) + 7 x 2 s
    assert summary["cpu_hours"] == pytest.approx(10 * 24 / 3600, rel=1e-12)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["scenes"]["dense"]["eta_inf_map"]["value"] == summary["scenes"]["dense"]["eta_inf_map"]["value"]


# ---------------------------------------------------------------- real ensembles (DEM)

def _ftlab(*args, **kw):
    return subprocess.run([sys.executable, "-m", "ftlab", *map(str, args)], capture_output=True, text=True,
                          **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted ensemble: 3 realisations x 2 cycles of the tiny scene, 2 workers."""
    d = tmp_path_factory.mktemp("ens")
    sc = _scene(d / "tiny.toml")
    out = d / "ref"
    res = _ftlab("ensemble", sc, "--realisations", R_SMALL, "--out", out, "--workers", 2, "--quiet")
    assert res.returncode == 0, res.stderr[-3000:]
    return sc, out, res


def test_end_to_end_small_ensemble(reference):
    sc, out, res = reference
    real = pd.read_csv(out / "realisations.csv")
    assert len(real) == R_SMALL * (C_SHORT + 1)
    # seeds recorded, by the rule; each realisation poured its own pile: different cycle-0 packings
    seeds = real.groupby("realisation")["seed"].first()
    assert list(seeds) == [realisation_seed(5, i) for i in range(R_SMALL)]
    eta0 = real[real["cycle"] == 0]["eta_bulk"].to_numpy()
    assert len(set(eta0)) == R_SMALL
    # a poured and cycled pile: packing fractions between a gas and the densest packing
    assert ((real["eta_bulk"] > 0.45) & (real["eta_bulk"] < 0.74)).all()
    ens = pd.read_csv(out / "ensemble.csv")
    for col in STAT_COLUMNS:
        m = real.pivot(index="realisation", columns="cycle", values=col).to_numpy()
        assert np.allclose(ens[f"{col}_mean"], m.mean(0), rtol=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    s = summary["scenes"]["tiny_loose"]
    assert s["n_realisations"] == R_SMALL and s["cycles"] == C_SHORT
    # 3 points per realisation: the Mehta law (3 parameters) is refused by name, not NaN
    assert "error" in s["eta_inf_mehta"] and "value" not in s["eta_inf_mehta"]
    assert summary["cpu_hours"] == pytest.approx(real["cpu_s"].sum() / 3600, rel=1e-9)
    assert summary["failures"] == []
    for f in ("eta_bulk.png", "map.png"):
        assert (out / "figures" / f).stat().st_size > 1000
    plan = (out / "ensemble.toml").read_text()
    assert "seed_rule" in plan and "realisations = 3" in plan
    assert "tiny_loose: 3 realisations, 2 cycles" in res.stdout


def test_resume_of_a_finished_ensemble_runs_nothing(reference):
    sc, out, _ = reference
    before = {p: p.read_text() for p in out.glob("runs/*/r*/status.json")}
    res = _ftlab("ensemble", sc, "--realisations", R_SMALL, "--out", out, "--resume", "--quiet")
    assert res.returncode == 0, res.stderr[-2000:]
    assert {p: p.read_text() for p in out.glob("runs/*/r*/status.json")} == before


def _running_in_cycles(out):
    """(run folder, worker pid) of a realisation that is past its pour and not finished."""
    for rd in sorted(out.glob("runs/*/r*")):
        try:
            st = json.loads((rd / "status.json").read_text())
            rows = (rd / "out" / "cycles.csv").read_text().splitlines()
        except (FileNotFoundError, json.JSONDecodeError):
            continue
        if st.get("state") == "running" and 2 <= len(rows) <= C_SHORT:   # header + cycle 0, cycles left
            return rd, st["pid"]
    return None


def _wait_for(pred, proc, timeout=600):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        hit = pred()
        if hit:
            return hit
        time.sleep(0.05)
    return None


@pytest.fixture
def hold_orphans():
    """This process adopts the orphans of its children and does not reap them
    (PR_SET_CHILD_SUBREAPER), as a container's init that never reaps does:
    the workers of a killed ensemble then stay zombies, which ``kill(pid, 0)``
    still finds (the CI failure of 2026-12-24, fifth stop). Afterwards the
    adopted zombies are reaped and the setting is undone."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(36, 1, 0, 0, 0) != 0:  # PR_SET_CHILD_SUBREAPER
        pytest.skip("prctl(PR_SET_CHILD_SUBREAPER) refused here")
    try:
        yield
    finally:
        libc.prctl(36, 0, 0, 0, 0)
        for pid in _zombies_of(os.getpid()):
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass


def _zombies_of(ppid):
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if f[0] == "Z" and int(f[1]) == ppid:
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killed_worker_and_killed_ensemble_resume_to_the_same_numbers(reference, tmp_path, hold_orphans):
    # 1) SIGKILL the worker of the first realisation after its pour: only it is retried
    #    (attempt 2, resumed), the ensemble goes on; 2) SIGKILL the whole ensemble while
    #    a later realisation is in its cycles; 3) --resume. Every realisation then equals
    #    the uninterrupted reference bit for bit (same seeds, one thread, resumed cycles).
    sc, ref, _ = reference
    out = tmp_path / "ens"
    cmd = [sys.executable, "-m", "ftlab", "ensemble", str(sc), "--realisations", str(R_SMALL),
           "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        hit = _wait_for(lambda: _running_in_cycles(out), proc)
        assert hit is not None, "no realisation was caught in its cycles"
        first, pid = hit
        os.kill(pid, signal.SIGKILL)
        hit = _wait_for(lambda: (h := _running_in_cycles(out)) and h[0] != first and h, proc)
        assert hit is not None, "no second realisation was caught in its cycles"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert json.loads((first / "status.json").read_text())["attempt"] == 2
    assert not (out / "summary.json").exists()
    # the killed run's worker is a zombie now (held, unreaped) and its lock names it
    deadline = time.time() + 30
    while hit[1] not in _zombies_of(os.getpid()) and time.time() < deadline:
        time.sleep(0.05)
    assert hit[1] in _zombies_of(os.getpid())
    assert json.loads((hit[0] / "out" / ".lock").read_text())["pid"] == hit[1]
    res = _ftlab("ensemble", sc, "--realisations", R_SMALL, "--out", out, "--resume", "--quiet")
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert json.loads((hit[0] / "status.json").read_text())["resumed"] is True
    a = pd.read_csv(out / "realisations.csv")
    b = pd.read_csv(ref / "realisations.csv")
    assert len(a) == len(b) == R_SMALL * (C_SHORT + 1)
    for col in COMPARE:
        assert np.array_equal(a[col].to_numpy(), b[col].to_numpy(), equal_nan=True), col  # eta_core: empty in a pile this small


@pytest.mark.slow   # 17 s; the sweep's dask test (test_sweep.py) runs by default
def test_on_a_dask_cluster_the_same_numbers(reference, tmp_path):
    # the same ensemble on a dask.distributed LocalCluster (two worker processes):
    # each realisation equals the local pool's bit for bit (same seeds, one thread)
    distributed = pytest.importorskip("distributed")
    from ftlab.ensemble import run_ensemble

    sc, ref, _ = reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        summary = run_ensemble([sc], tmp_path / "ens", R_SMALL, client=client, quiet=True)
    assert summary["failures"] == [] and summary["workers"].startswith("dask")
    a = pd.read_csv(tmp_path / "ens" / "realisations.csv")
    b = pd.read_csv(ref / "realisations.csv")
    for col in COMPARE:
        assert np.array_equal(a[col].to_numpy(), b[col].to_numpy(), equal_nan=True), col


def test_progress_bar_starts_at_the_resumed_cycles(tmp_path):
    # a resumed ensemble's bar starts at the cycles already on disk (tqdm's `initial`), so its rate counts
    # only this session's cycles; the CPU hours are read from the realisations' cycles.csv (cpu_s)
    from types import SimpleNamespace

    from ftlab.ensemble.run import Progress

    runs = []
    for i, n_done in enumerate((3, 0, 5)):  # realisation 2 is complete (cycles 0-4 of 4)
        rd = tmp_path / f"r{i}"
        (rd / "out").mkdir(parents=True)
        if n_done:
            pd.DataFrame({"cycle": range(n_done), "cpu_s": [10.0] * n_done}).to_csv(rd / "out" / "cycles.csv",
                                                                                    index=False)
        runs.append((SimpleNamespace(cycles=4), i, 0, rd))
    p = Progress(runs, quiet=False)
    assert p.total == 15
    assert p.bar.initial == 8 and p.bar.n == 8
    assert p._scan() == (8, 80.0, 1)
    p.close()


def test_piles_from_cycles_the_same_piles_bit_for_bit(reference, tmp_path):
    # --piles-from: each realisation starts from the pile its namesake poured in the reference
    # ensemble, without pouring. The same scene then repeats the reference's cycles bit for bit
    # (the pile file holds the whole state the cycles start from); only cycle 0's step count and
    # time differ (no pour). A setting changed with --set starts from the very same packing.
    sc, ref, _ = reference
    out = tmp_path / "again"
    res = _ftlab("ensemble", sc, "--realisations", R_SMALL, "--out", out, "--workers", 2, "--quiet",
                 "--piles-from", ref)
    assert res.returncode == 0, res.stderr[-3000:]
    a = pd.read_csv(out / "realisations.csv")
    b = pd.read_csv(ref / "realisations.csv")
    assert len(a) == len(b) == R_SMALL * (C_SHORT + 1)
    for col in COMPARE:
        if col == "steps":
            later = a["cycle"] > 0
            assert np.array_equal(a.loc[later, col], b.loc[later, col]), col
            assert (a.loc[~later, col] == 0).all()
        else:
            assert np.array_equal(a[col].to_numpy(), b[col].to_numpy(), equal_nan=True), col
    assert "piles_from" in (out / "ensemble.toml").read_text()
    pile = (ref / "runs" / "tiny_loose" / "r001" / "out" / "pile" / "pile.npz").resolve()
    assert str(pile) in (out / "runs" / "tiny_loose" / "r001" / "scene.toml").read_text()
    assert not (out / "runs" / "tiny_loose" / "r001" / "out" / "pile").exists()
    # chained: an ensemble of piles-from ensembles finds the original pours
    out2 = tmp_path / "chained"
    res = _ftlab("ensemble", sc, "--realisations", 2, "--cycles", 1, "--out", out2, "--workers", 2, "--quiet",
                 "--piles-from", out, "--set", "contact.friction=0.3")
    assert res.returncode == 0, res.stderr[-3000:]
    # another contact: the pile, poured at friction 0.5, is resettled at 0.3 first (as its own pour
    # would have been), so cycle 0 has steps; the same contact (above) resettles nothing
    c = pd.read_csv(out2 / "realisations.csv")
    c0 = c[c["cycle"] == 0]
    assert (c0["steps"] > 0).all() and (a.loc[a["cycle"] == 0, "steps"] == 0).all()
    text = (out2 / "runs" / "tiny_loose" / "r001" / "scene.toml").read_text()
    assert str(pile) in text and "pile_resettle = true" in text
    assert "pile_resettle" not in (out / "runs" / "tiny_loose" / "r001" / "scene.toml").read_text()
    # a resume must name the same source
    res = _ftlab("ensemble", sc, "--realisations", R_SMALL, "--out", out, "--resume", "--quiet")
    assert res.returncode == 2 and "a resume must repeat --piles-from" in res.stderr


def test_piles_from_bad_input_one_line(reference, tmp_path, capsys):
    sc, ref, _ = reference
    other = _scene(tmp_path / "other.toml", name="tiny_other")
    wide = tmp_path / "wide.toml"
    wide.write_text(sc.read_text().replace("diameter = 0.005", "diameter = 0.006"))
    cases = [
        ((sc, "--realisations", 2, "--piles-from", tmp_path), "not an ensemble folder"),
        ((other, "--realisations", 2, "--piles-from", ref), "no scene named 'tiny_other'"),
        ((sc, "--realisations", R_SMALL + 1, "--piles-from", ref), f"realisation {R_SMALL} of 'tiny_loose'"),
        ((wide, "--realisations", 2, "--piles-from", ref), "has another [container]"),
    ]
    for args, msg in cases:
        out = tmp_path / "o"
        code = main(["ensemble", *map(str, args), "--out", str(out), "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and msg in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()  # nothing written when refused
    # a resume must say where its piles come from, as the first call did
    code = main(["ensemble", str(sc), "--realisations", str(R_SMALL), "--out", str(ref), "--resume",
                 "--quiet", "--piles-from", str(ref)])
    err = capsys.readouterr().err
    assert code == 2 and "is the --out folder itself" in err


def test_repour_makes_an_ensembles_piles_again_bit_for_bit(tmp_path):
    # benchmarks/ensembles/paper/repour.py: where an ensemble's run folders are gone, its piles are poured
    # again and checked against its committed cycle 0; the same seed, the same pile (steps and eta_bulk)
    import csv
    import subprocess
    import sys

    sc = _scene(tmp_path / "tiny.toml")
    out = tmp_path / "ens"
    assert main(["ensemble", str(sc), "--realisations", "2", "--cycles", "1", "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "ensembles" / "paper" / "repour.py"
    again = tmp_path / "again"
    r = subprocess.run([sys.executable, str(script), "--out", str(again), "--scenes", str(sc), "--cycles", "1",
                        "--realisations", "2", "--workers", "1", "--table", str(out / "realisations.csv")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 of 2 piles as the original ensemble's" in r.stdout
    # the new folder serves --piles-from as the original would
    assert (again / "runs" / "tiny_loose" / "r001" / "out" / "pile" / "manifest.json").is_file()
    # a table that disagrees is named, with exit status 1
    rows = list(csv.DictReader(open(out / "realisations.csv")))
    for row in rows:
        if row["cycle"] == "0" and row["realisation"] == "1":
            row["eta_bulk"] = repr(float(row["eta_bulk"]) + 1e-9)
    bad = tmp_path / "bad.csv"
    with open(bad, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    r = subprocess.run([sys.executable, str(script), "--out", str(again), "--scenes", str(sc), "--cycles", "1",
                        "--realisations", "2", "--workers", "1", "--table", str(bad)], capture_output=True, text=True)
    assert r.returncode == 1 and "tiny_loose r001" in r.stdout and "DIFFERS" in r.stdout
