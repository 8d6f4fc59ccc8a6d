"""Sweeps: expansion, a real dask LocalCluster with two workers, failures
recorded, and a sweep killed mid-way then resumed."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from ftlab.errors import InputError
from ftlab.sweep import expand, load_sweep, run_sweep

# A pile small enough to pour in a few seconds: 30 grains of 1 mm in a 4 mm tube.
TINY = """
name = "tiny"
seed = 1
[container]
kind = "cylinder"
diameter = 0.004
[grains]
count = 30
diameter = 0.001
[contact]
kn = 2000.0
restitution = 0.3
friction = 0.3
[prep]
ke_threshold = 1e-4
check_every = 2000
max_time = 0.2
[output]
dump = false
"""


def _write(tmp_path, sweep_text):
    (tmp_path / "tiny.toml").write_text(TINY)
    p = tmp_path / "sweep.toml"
    p.write_text(sweep_text)
    return p


def test_expand_is_a_product_with_stable_names(tmp_path):
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [1, 2, 3]\n'
                         '[grid]\n"contact.friction" = [0.1, 0.5]\n"contact.kn" = [1000.0, 2000.0]\n')
    runs = expand(load_sweep(p))
    assert len(runs) == 2 * 2 * 3  # the Cartesian product times the seeds
    assert len({r.name for r in runs}) == 12
    # the same points written in another order get the same names
    p.write_text('base = "tiny.toml"\nrunner = "pile"\nseeds = [3, 2, 1]\n'
                 '[grid]\n"contact.kn" = [2000.0, 1000.0]\n"contact.friction" = [0.5, 0.1]\n')
    assert {r.name for r in expand(load_sweep(p))} == {r.name for r in runs}


def test_seed_placeholder_in_text_overrides(tmp_path):
    # every setting of one seed names the same pile; the seed itself stays numeric
    p = _write(tmp_path, 'base = "tiny.toml"\nseeds = [4, 7]\n'
                         '[grid]\n"contact.kn" = [1000.0, 2000.0]\n'
                         '[[points]]\n"freeze_thaw.pile" = "/piles/s{seed}/pile.npz"\n')
    runs = expand(load_sweep(p))
    got = sorted((r.overrides["seed"], r.overrides["contact.kn"], r.overrides["freeze_thaw.pile"])
                 for r in runs)
    assert got == [(4, 1000.0, "/piles/s4/pile.npz"), (4, 2000.0, "/piles/s4/pile.npz"),
                   (7, 1000.0, "/piles/s7/pile.npz"), (7, 2000.0, "/piles/s7/pile.npz")]


def test_bad_sweep_files_say_what(tmp_path):
    p = _write(tmp_path, 'base = "missing.toml"\n')
    with pytest.raises(InputError, match="missing.toml"):
        load_sweep(p)
    p.write_text('base = "tiny.toml"\nrunner = "fly"\n')
    with pytest.raises(InputError, match="runner"):
        load_sweep(p)
    p.write_text('base = "tiny.toml"\nrunner = "pile"\n[grid]\n"contact.friction.x" = [1]\n')
    with pytest.raises(InputError, match="is a value, not a table"):
        load_sweep(p)


def test_typo_in_override_stops_before_running(tmp_path):
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\n[grid]\n"contact.frictoin" = [0.1]\n')
    with pytest.raises(InputError, match="frictoin"):
        run_sweep(load_sweep(p), tmp_path / "out", workers=1, quiet=True)
    assert not (tmp_path / "out" / "results.csv").exists()


def test_local_cluster_two_workers_records_failure(tmp_path):
    distributed = pytest.importorskip("distributed")
    # two good points and one whose time step is far above the stability
    # limit (t_c ~ 6e-5 s here): the engine must stop it, the sweep goes on.
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [1]\n'
                         '[[points]]\n"contact.friction" = 0.5\n'
                         '[[points]]\n"contact.friction" = 0.1\n'
                         '[[points]]\n"time.dt" = 1e-4\n')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        assert len(client.nthreads()) == 2
        table = run_sweep(load_sweep(p), tmp_path / "out", client=client, quiet=True)
    table = table.set_index("run")
    assert sorted(table["status"]) == ["done", "done", "failed"]
    failed = table[table["status"] == "failed"].iloc[0]
    assert "dt" in failed["error"]  # the error names the setting
    done = table[table["status"] == "done"]
    # a poured pile of 30 grains: a packing fraction between a gas and the densest packing
    assert ((done["eta_height"] > 0.3) & (done["eta_height"] < 0.74)).all()
    on_disk = pd.read_csv(tmp_path / "out" / "results.csv")
    assert len(on_disk) == 3


def test_killed_sweep_resumes_and_skips_finished(tmp_path):
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [1, 2, 3]\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ftlab", "sweep", str(p), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    done_first = None
    while time.time() < deadline and proc.poll() is None:
        states = {d.name: json.loads((d / "status.json").read_text()).get("state")
                  for d in (out / "runs").glob("p*") if (d / "status.json").exists()}
        finished = [n for n, s in states.items() if s == "done"]
        if finished:
            done_first = finished[0]
            break
        time.sleep(0.2)
    assert done_first is not None, "no run finished before the kill"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first_status = (out / "runs" / done_first / "status.json").read_text()
    states = [json.loads((d / "status.json").read_text())["state"]
              for d in (out / "runs").glob("p*") if (d / "status.json").exists()]
    assert "done" in states and len(states) <= 3

    table = run_sweep(load_sweep(p), out, workers=2, quiet=True)
    assert (table["status"] == "done").all() and len(table) == 3
    # the run finished before the kill was not run again
    assert (out / "runs" / done_first / "status.json").read_text() == first_status


def test_gather_takes_the_pile_summary_keys(tmp_path):
    # a finished pile run (constructed folder, no simulation): the manifest's
    # pile summary has eta_slab / eta_core (ftlab.sim.measure.pile_summary);
    # gather looked for a key 'eta_region' that no manifest has, so they were lost
    from ftlab.sweep.sweep import gather

    run = tmp_path / "runs" / "p0123456789"
    (run / "out").mkdir(parents=True)
    (run / "overrides.json").write_text('{"contact.kn": 2000.0}')
    (run / "status.json").write_text('{"state": "done", "wall_s": 1.5}')
    (run / "out" / "manifest.json").write_text(json.dumps(
        {"kind": "pile", "steps": 1000, "static": True,
         "pile": {"eta_height": 0.55, "eta_slab": 0.58, "eta_core": 0.61}}))
    row = gather(tmp_path).iloc[0]
    assert (row["eta_height"], row["eta_slab"], row["eta_core"]) == (0.55, 0.58, 0.61)
    assert row["steps"] == 1000


def test_gather_counts_cycles_that_did_not_settle(tmp_path):
    # constructed run folder: cycles 1 and 3 of 3 hit the settle cap (static 0)
    from ftlab.sweep.sweep import gather

    run = tmp_path / "runs" / "p0123456789"
    (run / "out").mkdir(parents=True)
    (run / "overrides.json").write_text('{"freeze_thaw.settle_ke": 1e-4}')
    (run / "status.json").write_text('{"state": "done", "wall_s": 1.5}')
    (run / "out" / "cycles.csv").write_text(
        "cycle,eta_bulk,static,cpu_s\n0,0.57,,9.0\n1,0.58,0,1.25\n2,0.585,1,2.5\n3,0.59,0,0.25\n")
    row = gather(tmp_path).iloc[0]
    assert row["cycles_not_static"] == 2 and row["cycles"] == 3
    assert row["cpu_s"] == 4.0          # the cycles' CPU seconds, the start (cycle 0) left out


def test_freeze_thaw_typo_stops_before_running(tmp_path):
    # a misspelt [freeze_thaw] key must fail the sweep before any run starts,
    # as a misspelt [contact] key does (the check called a method that does not exist)
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "protocol"\n[grid]\n"freeze_thaw.dilatation" = [1.1]\n')
    with pytest.raises(InputError, match="dilatation"):
        run_sweep(load_sweep(p), tmp_path / "out", workers=1, quiet=True)
    assert not (tmp_path / "out" / "results.csv").exists()


def test_relative_pile_of_the_base_scene_still_found(tmp_path):
    # the base scene names its starting pile relative to its own folder; each
    # run's scene.toml lives in OUT/runs/<name>/, where that relative path
    # pointed at nothing ("snapshot not found" in every run)
    import tomllib

    from ftlab.sweep.sweep import prepare

    (tmp_path / "base").mkdir()
    (tmp_path / "base" / "pile.npz").write_bytes(b"")
    (tmp_path / "base" / "tiny.toml").write_text(TINY + '[freeze_thaw]\npile = "pile.npz"\n')
    p = tmp_path / "sweep.toml"
    p.write_text('base = "base/tiny.toml"\nrunner = "protocol"\nseeds = [1, 2]\n')
    runs = prepare(load_sweep(p), tmp_path / "out")
    assert len(runs) == 2
    for _, run_dir in runs:
        pile = tomllib.loads((run_dir / "scene.toml").read_text())["freeze_thaw"]["pile"]
        assert Path(pile) == (tmp_path / "base" / "pile.npz").resolve()


def _alive(pid):
    """True while pid runs (a zombie waiting for its reaper counts as gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            state = [ln for ln in f if ln.startswith("State:")][0]
        return state.split()[1] != "Z"
    except (FileNotFoundError, IndexError):
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_a_killed_sweep(tmp_path):
    # a point that runs long (its static test never passes before max_time)
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [1]\n'
                         '[[points]]\n"prep.ke_threshold" = 1e-30\n"prep.max_time" = 30.0\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ftlab", "sweep", str(p), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        pid = None
        deadline = time.time() + 120
        while pid is None and time.time() < deadline and proc.poll() is None:
            for d in (out / "runs").glob("p*"):
                try:
                    pid = json.loads((d / "status.json").read_text()).get("pid")
                except (FileNotFoundError, json.JSONDecodeError):
                    pass
            time.sleep(0.2)
        assert pid is not None and _alive(pid), "the run never started"
        os.kill(proc.pid, signal.SIGKILL)       # the sweep alone, not its process group
        proc.wait()
        deadline = time.time() + 20
        while _alive(pid) and time.time() < deadline:
            time.sleep(0.2)
        assert not _alive(pid), "the worker outlived its sweep"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# ---------------------------------------------------------------- issue 22, defects 3-5

def test_refused_sweep_writes_nothing_and_does_not_pollute_the_next(tmp_path):
    # defect 3: a typo in the second point used to exit 2 *after* writing run folders,
    # which a later valid sweep into the same --out listed in results.csv
    from ftlab.sweep.sweep import gather, prepare

    out = tmp_path / "out"
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "protocol"\nseeds = [1]\n'
                         '[[points]]\n"contact.kn" = 1500.0\n'
                         '[[points]]\n"freeze_thaw.dilatoin" = 1.05\n')
    with pytest.raises(InputError, match="dilatoin"):
        run_sweep(load_sweep(p), out, workers=1, quiet=True)
    assert not out.exists()                       # validated before anything was written
    p.write_text('base = "tiny.toml"\nrunner = "pile"\nseeds = [1, 2]\n')
    spec = load_sweep(p)
    runs = prepare(spec, out)
    table = gather(out, names=[pt.name for pt, _ in runs])
    assert len(table) == 2 and set(table["seed"]) == {1, 2}
    assert not any("dilatoin" in c for c in table.columns)


def test_gather_reports_only_this_sweeps_points(tmp_path):
    # a folder shared with another sweep (constructed run folder): not in this sweep's table
    from ftlab.sweep.sweep import gather, prepare

    out = tmp_path / "out"
    other = out / "runs" / "p0000000000"
    other.mkdir(parents=True)
    (other / "overrides.json").write_text('{"freeze_thaw.dilatoin": 1.05}')
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [4]\n')
    runs = prepare(load_sweep(p), out)
    table = gather(out, names=[pt.name for pt, _ in runs])
    assert list(table["run"]) == [runs[0][0].name]


def test_size_guard_counts_before_expanding(tmp_path, capsys):
    # defect 5: a 1000 x 1000 grid = 10^6 points; counted from the list lengths, refused
    # above the limit with the number and the flag that allows it, nothing written
    from ftlab.cli import main
    from ftlab.sweep.sweep import DEFAULT_MAX_POINTS, count_points

    vals = ", ".join(str(1000.0 + i) for i in range(1000))
    fr = ", ".join(str(0.1 + i * 1e-4) for i in range(1000))
    p = _write(tmp_path, f'base = "tiny.toml"\nrunner = "pile"\n[grid]\n"contact.kn" = [{vals}]\n'
                         f'"contact.friction" = [{fr}]\n')
    spec = load_sweep(p)
    assert count_points(spec) == 1000 * 1000
    out = tmp_path / "out"
    with pytest.raises(InputError, match="1000000 points.*--max-points 1000000"):
        run_sweep(spec, out, workers=1, quiet=True)
    assert not out.exists()
    assert main(["sweep", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--max-points" in err and "Traceback" not in err
    # the dry run summarises: one line of counts, no expansion of the grid
    assert main(["sweep", str(p), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "1000000 points (1000 contact.kn x 1000 contact.friction x 1 seed)" in text
    assert f"limit of {DEFAULT_MAX_POINTS}" in text and len(text.splitlines()) == 1


def test_dry_run_lists_a_small_sweep_and_elides_the_rest(tmp_path, capsys):
    from ftlab.cli import main
    from ftlab.sweep.cli import DRY_RUN_SHOWN

    seeds = ", ".join(str(i) for i in range(30))
    p = _write(tmp_path, f'base = "tiny.toml"\nrunner = "pile"\nseeds = [{seeds}]\n')
    assert main(["sweep", str(p), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    # a summary line, DRY_RUN_SHOWN points, then "... and 10 more" (30 seeds)
    assert lines[0].startswith(f"{p}: 30 points") and len(lines) == DRY_RUN_SHOWN + 2
    assert lines[-1] == f"... and {30 - DRY_RUN_SHOWN} more"
    assert main(["sweep", str(p), "--dry-run", "--max-points", "10"]) == 0
    assert "ABOVE" in capsys.readouterr().out


@pytest.mark.slow   # 37 s; a worker killed every time (test_a_run_that_keeps_killing_its_worker_fails_alone) runs by default
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_dying_worker_costs_only_its_own_run(tmp_path):
    # defect 4: SIGKILL one of two local workers while it runs a point. Only that run is
    # retried (attempt 2); the other worker's runs finish
    # undisturbed (attempt 1) and the sweep ends with every run done.
    # Each point pours for 1.5 s of simulated time (its static test cannot pass), long
    # enough to be caught running.
    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [1, 2, 3]\n'
                         '[[points]]\n"prep.ke_threshold" = 1e-30\n"prep.max_time" = 1.5\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ftlab", "sweep", str(p), "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        victim = None
        deadline = time.time() + 300
        while victim is None and time.time() < deadline and proc.poll() is None:
            for d in sorted((out / "runs").glob("p*")):
                try:
                    st = json.loads((d / "status.json").read_text())
                except (FileNotFoundError, json.JSONDecodeError):
                    continue
                if st.get("state") == "running" and _alive(st["pid"]):
                    victim = (d.name, st["pid"])
                    break
            time.sleep(0.1)
        assert victim is not None, "no run was seen running"
        os.kill(victim[1], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stderr.decode()[-2000:]
    attempts = {d.name: json.loads((d / "status.json").read_text()) for d in (out / "runs").glob("p*")}
    assert all(s["state"] == "done" for s in attempts.values())
    assert attempts[victim[0]]["attempt"] == 2      # (resumed from a checkpoint when one had been written)
    assert sorted(s["attempt"] for s in attempts.values()) == [1, 1, 2]
    # the retry is announced, with the run, the signal and the attempt (default 2 retries)
    assert f"{victim[0]}: worker lost (exit code -9); retrying (attempt 2 of 3)".encode() in stdout
    table = pd.read_csv(out / "results.csv")
    assert (table["status"] == "done").all() and len(table) == 3


def crash_on_seed_1(run_dir, runner, threads, attempt=1):
    """A worker target that dies (no Python exception, no status) for seed 1's run
    and runs the others normally: the constructed crash of the next test."""
    import tomllib

    from ftlab.sweep.sweep import execute

    if tomllib.loads((Path(run_dir) / "scene.toml").read_text())["seed"] == 1:
        os._exit(9)
    return execute(run_dir, runner, threads, attempt=attempt)


def test_a_run_that_keeps_killing_its_worker_fails_alone(tmp_path):
    # a run whose worker dies at every attempt fails after 1 + retries attempts, with the
    # count and the exit code in its error; the other run is done
    from ftlab.sweep import pool
    from ftlab.sweep.sweep import prepare, read_status

    p = _write(tmp_path, 'base = "tiny.toml"\nrunner = "pile"\nseeds = [1, 2]\n')
    runs = {pt.overrides["seed"]: str(d) for pt, d in prepare(load_sweep(p), tmp_path / "out")}
    results, retried = {}, []
    pool.run_local([pool.Task(runs[1], "pile"), pool.Task(runs[2], "pile")], workers=2, retries=1,
                   target=crash_on_seed_1, on_result=lambda t, s: results.__setitem__(t.run_dir, s),
                   on_retry=lambda t, code: retried.append((t.run_dir, code)))
    assert retried == [(runs[1], 9)]                       # one retry, exit code of os._exit(9)
    assert results[runs[1]]["state"] == "failed"
    assert "worker lost 2 times (last exit code 9)" in results[runs[1]]["error"]
    assert read_status(Path(runs[1]))["state"] == "failed"
    assert results[runs[2]]["state"] == "done" and read_status(Path(runs[2]))["attempt"] == 1
