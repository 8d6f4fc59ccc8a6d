"""Bad input through the CLI: one line on stderr, exit 2, no traceback.

Every case of issue 22, defect 7 (and the resume cases of defect 6) runs
through ``ftlab.cli.main`` as a user would type it.  The reference is the
CLI contract of DESIGN.md ("Errors"): exit status 2, exactly one line on
stderr that starts with ``ftlab: error:`` and names the file or option, no
traceback, and (where it says so) nothing left behind.  No case runs a
simulation: every refusal happens before the first time step.

File-system refusals that root (the test user here) cannot provoke with
permissions, a read-only folder and a full disk, are injected at the
system call ftlab makes (``tempfile.TemporaryFile`` for the write probe,
``atomic_write_bytes`` for the write), with the errno the kernel gives.
"""
import errno
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from ftlab.cli import main

SCENE = """name = "bad_input"
seed = {seed}
[container]
kind = "cylinder"
diameter = 0.006
[grains]
count = {count}
diameter = 0.001
[prep]
ke_threshold = 1e-3
check_every = 1000
max_time = 0.01
[freeze_thaw]
cycles = {cycles}
pile = "{pile}"
freeze_steps = 100
hold_steps = 10
thaw_steps = 100
settle_chunk = 100
settle_max_steps = 100
bulk_margin = 0.5
threads = 1
"""


def lattice_pile(overlap=0.0):
    """A 'pile' built at rest, without overlaps by construction: 1 mm grains
    on a square lattice of pitch 1.05 mm, 3 layers, in the 6 mm tube (the
    checks before a run read only its geometry).  ``overlap`` > 0 moves
    grain 1 onto grain 0 until they overlap by that fraction of d."""
    from ftlab.sim.state import State

    a, pitch = 0.5e-3, 1.05e-3
    g = np.arange(-2, 3) * pitch
    X, Y, Z = np.meshgrid(g, g, a + pitch * np.arange(3), indexing="ij")
    P = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    P = P[np.hypot(P[:, 0], P[:, 1]) < 3e-3 - 1.01 * a]
    P = P[np.lexsort((P[:, 1], P[:, 0], P[:, 2]))]
    if overlap:
        P[1] = P[0] + np.array([2 * a * (1 - overlap), 0, 0])
    return State.spheres(P, a, 2500.0)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One folder of inputs shared by every case: scenes, piles, tables."""
    from ftlab.sim.io import save_snapshot

    d = tmp_path_factory.mktemp("bad_input")
    save_snapshot(d / "pile.npz", lattice_pile())
    save_snapshot(d / "overlapping.npz", lattice_pile(overlap=0.3))

    def scene(name, seed=3, count=40, cycles=1, pile="pile.npz"):
        (d / name).write_text(SCENE.format(seed=seed, count=count, cycles=cycles, pile=pile))

    scene("ok.toml")
    scene("seed_neg.toml", seed=-5)
    scene("count_float.toml", count="1e9")
    scene("count_huge.toml", count=1_000_000_000)
    scene("count_zero.toml", count=0, pile="")
    scene("overlap.toml", pile="overlapping.npz")
    scene("two_cycles.toml", cycles=2)
    (d / "binary.toml").write_bytes(bytes(range(256)) * 2)
    (d / "binary.csv").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(128, 256)))
    (d / "empty.csv").write_text("")
    n = np.arange(10)
    eta = 0.6 - 0.02 * np.exp(-n / 3.0) + 0.001 * np.sin(n)
    rows = "cycle,eta,eta_err\n" + "".join(f"{i},{float(e)!r},0.001\n" for i, e in zip(n, eta))
    (d / "eta.csv").write_text(rows)
    (d / "ser $\\foo$.csv").write_text(rows)
    big = eta.copy()
    big[3] = 1e308
    (d / "eta_1e308.csv").write_text("cycle,eta\n" + "".join(f"{i},{float(e)!r}\n" for i, e in zip(n, big)))
    (d / "eta_tiny.csv").write_text("cycle,eta,eta_err\n" + "".join(
        f"{i},{float(e) * 1e-300!r},{1e-303!r}\n" for i, e in zip(n, eta)))
    (d / "abc.csv").write_text("x,y,z,radius\nabc,0,0,0.5\n1,1,1,0.5\n")
    (d / "afile").write_text("a file, not a folder\n")
    (d / "user_folder").mkdir()
    (d / "user_folder" / "thesis.tex").write_text("\\documentclass{article}\n")
    return d


def finished_run(files, tmp_path, cycles_done=2, scene="two_cycles.toml"):
    """A run folder as ``sim run`` leaves it after ``cycles_done`` cycles
    (scene.toml resolved, cycles.csv, manifest.json, snapshots): written
    here, not simulated, so that the resume checks can be reached fast."""
    from ftlab.sim.freeze_thaw import FreezeThawConfig, resolved_toml
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.scene import load_scene

    run = tmp_path / "run"
    (run / "snapshots").mkdir(parents=True)
    sc = load_scene(files / scene)
    (run / "scene.toml").write_text(resolved_toml(sc, FreezeThawConfig.from_table(sc.freeze_thaw)))
    lines = ["cycle,eta_bulk,steps,static"] + [f"{c},0.58,{100 * c},1" for c in range(cycles_done + 1)]
    (run / "cycles.csv").write_text("\n".join(lines) + "\n")
    (run / "manifest.json").write_text(json.dumps({"kind": "freeze_thaw", "cycles_done": cycles_done}))
    for c in range(cycles_done + 1):
        save_snapshot(run / "snapshots" / f"cycle_{c:03d}.npz", lattice_pile())
    return run


def fail_probe(monkeypatch, code):
    """The write probe of ftlab.outputs fails as the kernel would (EROFS: a
    read-only mount; EACCES: no permission)."""
    import tempfile

    def refuse(*args, dir=None, **kw):
        raise OSError(code, os.strerror(code), dir)

    monkeypatch.setattr(tempfile, "TemporaryFile", refuse)


def disk_full(monkeypatch):
    """Every atomic write fails with ENOSPC (a full disk), naming its file."""
    import ftlab.provenance as prov

    def full(path, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(prov, "atomic_write_bytes", full)


NEST = "tau=" + "-" * 100_000 + "1"

# (case id, argv with {d} = inputs folder and {t} = this case's tmp folder,
#  what to break first or None, text the line must hold)
CASES = [
    ("sim-run-out-is-file", ["sim", "run", "{d}/ok.toml", "--out", "{d}/afile"], None, "is a file"),
    ("sim-pile-out-is-file", ["sim", "pile", "{d}/ok.toml", "--out", "{d}/afile"], None, "is a file"),
    ("sim-run-read-only", ["sim", "run", "{d}/ok.toml", "--out", "{t}/run"], "erofs", "cannot write"),
    ("sim-run-no-permission", ["sim", "run", "{d}/ok.toml", "--out", "{t}/run"], "eacces", "cannot write"),
    ("sim-run-disk-full", ["sim", "run", "{d}/ok.toml", "--out", "{t}/run"], "enospc", "no space left"),
    ("fit-plot-read-only", ["fit", "{d}/eta.csv", "--plot", "{t}/f.png"], "erofs", "--plot"),
    ("fit-plot-disk-full", ["fit", "{d}/eta.csv", "--plot", "{t}/f.png"], "enospc", "no space left"),
    ("voronoi-out-read-only", ["voronoi", "{d}/abc.csv", "--out", "{t}/c.csv", "--cylinder-radius", "3"],
     "erofs", "--out"),
    ("tie-tower", ["fit", "{d}/eta.csv", "--tie", "tau=9**9**9"], None, "overflows"),
    ("tie-float-overflow", ["fit", "{d}/eta.csv", "--tie", "tau=10.0**400"], None, "overflows"),
    ("tie-big-int", ["fit", "{d}/eta.csv", "--tie", "tau=2**10000"], None, "overflows"),
    ("tie-nested-minus", ["fit", "{d}/eta.csv", "--tie", NEST], None, "characters"),
    ("tie-deep", ["fit", "{d}/eta.csv", "--tie", "tau=" + "-" * 200 + "1"], None, "nested"),
    ("fit-overflow-1e308", ["fit", "{d}/eta_1e308.csv", "--sigma-col", "none"], None, "rescale"),
    ("fit-scaled-1e-300", ["fit", "{d}/eta_tiny.csv"], None, "rescale"),
    ("binary-scene", ["sim", "run", "{d}/binary.toml", "--out", "{t}/run"], None, "binary.toml"),
    ("binary-scene-pile", ["sim", "pile", "{d}/binary.toml", "--out", "{t}/run"], None, "binary.toml"),
    ("report-binary", ["report", "--experiment", "{d}/binary.csv", "--out", "{t}/rep"], None, "binary.csv"),
    ("report-empty", ["report", "--experiment", "{d}/empty.csv", "--out", "{t}/rep"], None, "empty.csv"),
    ("voronoi-abc", ["voronoi", "{d}/abc.csv", "--out", "{t}/c.csv", "--cylinder-radius", "3"], None,
     "'abc'"),
    ("seed-negative", ["sim", "run", "{d}/seed_neg.toml", "--out", "{t}/run"], None, "seed"),
    ("count-1e9-float", ["sim", "run", "{d}/count_float.toml", "--out", "{t}/run"], None, "count"),
    ("count-1e9", ["sim", "pile", "{d}/count_huge.toml", "--out", "{t}/run"], None, "count"),
    ("count-zero", ["sim", "run", "{d}/count_zero.toml", "--out", "{t}/run"], None, "count"),
    ("overlapping-pile", ["sim", "run", "{d}/overlap.toml", "--out", "{t}/run"], None, "input pile"),
    ("foreign-folder", ["sim", "run", "{d}/ok.toml", "--out", "{d}/user_folder"], None, "not an ftlab run"),
    ("foreign-folder-resume", ["sim", "run", "{d}/ok.toml", "--out", "{d}/user_folder", "--resume"], None,
     "not an ftlab run"),
]


@pytest.mark.parametrize("name,argv,breaks,text", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line(name, argv, breaks, text, files, tmp_path, monkeypatch, capsys):
    if breaks in ("erofs", "eacces"):
        fail_probe(monkeypatch, errno.EROFS if breaks == "erofs" else errno.EACCES)
    elif breaks == "enospc":
        disk_full(monkeypatch)
    args = [a.format(d=files, t=tmp_path) for a in argv]
    rc = main(args)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("ftlab: error: ") and "Traceback" not in err
    assert text in lines[0], lines[0]
    if name in ("seed-negative", "count-zero", "count-1e9", "binary-scene", "overlapping-pile"):
        assert not (tmp_path / "run").exists(), "a refused start must leave no RUN folder"
    if name.startswith("foreign-folder"):
        assert "--resume" not in lines[0]
        assert sorted(p.name for p in (files / "user_folder").iterdir()) == ["thesis.tex"]


def test_mathtext_in_user_text(files, tmp_path, capsys):
    """A label and a file name with $...$ are drawn as typed (exit 0, the
    figure written): before, matplotlib's mathtext parser raised."""
    assert main(["fit", str(files / "ser $\\foo$.csv"), "--plot", str(tmp_path / "f.png")]) == 0
    assert (tmp_path / "f.png").stat().st_size > 0
    assert main(["report", "--experiment", str(files / "eta.csv"), "--label", "run $\\foo$",
                 "--out", str(tmp_path / "rep")]) == 0
    assert "Traceback" not in capsys.readouterr().err


RESUME_CASES = [
    ("truncated-cycles", lambda run: (run / "cycles.csv").write_text(
        (run / "cycles.csv").read_text()[:-9]), "cycles.csv"),
    ("corrupt-manifest", lambda run: (run / "manifest.json").write_text('{"kind": "freeze_th'),
     "manifest.json"),
]


@pytest.mark.parametrize("name,damage,text", RESUME_CASES, ids=[c[0] for c in RESUME_CASES])
def test_resume_on_damaged_run(name, damage, text, files, tmp_path, capsys):
    run = finished_run(files, tmp_path)
    damage(run)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    rc = main(["sim", "run", str(files / "two_cycles.toml"), "--out", str(run), "--resume"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and text in lines[0], lines
    # nothing computed is lost or changed, and no lock is left behind
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before


def test_resume_with_fewer_cycles_is_refused(files, tmp_path, capsys):
    """A finished 2-cycle run resumed with cycles = 1: scene.toml would say 1
    while cycles.csv has 2; refused, nothing rewritten."""
    run = finished_run(files, tmp_path)
    toml = (run / "scene.toml").read_text()
    rc = main(["sim", "run", str(files / "ok.toml"), "--out", str(run), "--resume"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "2 cycles are done" in lines[0], lines
    assert (run / "scene.toml").read_text() == toml


def test_run_of_this_scene_needs_resume(files, tmp_path, capsys):
    run = finished_run(files, tmp_path)
    rc = main(["sim", "run", str(files / "two_cycles.toml"), "--out", str(run)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "--resume" in lines[0], lines


def test_live_lock_names_the_other_process(files, tmp_path, capsys):
    """A second writer is refused while the first holds RUN/.lock; the line
    names the other process's pid (a live `sleep` stands in for it)."""
    import socket

    run = finished_run(files, tmp_path)
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        # written after the process started, as a real lock is
        (run / ".lock").write_text(json.dumps({"pid": other.pid, "host": socket.gethostname(),
                                               "started": time.time()}))
        rc = main(["sim", "run", str(files / "two_cycles.toml"), "--out", str(run), "--resume"])
        lines = capsys.readouterr().err.strip().splitlines()
    finally:
        other.kill()
        other.wait()
    assert rc == 2 and len(lines) == 1 and f"pid {other.pid}" in lines[0], lines
    assert json.loads((run / ".lock").read_text())["pid"] == other.pid  # not taken from it


def test_stale_lock_is_taken_over(tmp_path):
    """A lock left by a process that is gone (same host, pid not running)
    is replaced by ours while we hold it, and removed when we are done."""
    import socket

    from ftlab.sim.runfolder import run_lock

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    (tmp_path / ".lock").write_text(json.dumps({"pid": gone.pid, "host": socket.gethostname()}))
    with run_lock(tmp_path):
        assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()
    assert not (tmp_path / ".lock").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_lock_of_a_zombie_or_of_a_reused_pid_is_taken_over(tmp_path):
    """An ensemble killed with ``kill -9`` leaves its runs' processes unreaped
    wherever init does not reap (containers): ``kill(pid, 0)`` finds the
    zombie, yet it writes nothing. And a live process that started after the
    lock was written cannot have written it (its pid was reused). Both locks
    are taken over; a lock of that same live process written after it started
    is not (test_live_lock_names_the_other_process)."""
    import socket

    from ftlab.sim.runfolder import run_lock

    host = socket.gethostname()
    zombie = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.time() + 30
    while time.time() < deadline:  # exited, and not waited for: a zombie of ours
        with open(f"/proc/{zombie.pid}/stat") as f:
            if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                break
        time.sleep(0.02)
    else:
        pytest.fail("the child did not become a zombie")
    try:
        os.kill(zombie.pid, 0)  # the old test of life says alive
        (tmp_path / ".lock").write_text(json.dumps({"pid": zombie.pid, "host": host,
                                                    "started": time.time()}))
        with run_lock(tmp_path):
            assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()
    finally:
        zombie.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / ".lock").write_text(json.dumps({"pid": live.pid, "host": host,
                                                    "started": time.time() - 3600.0}))
        with run_lock(tmp_path):
            assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()
    finally:
        live.kill()
        live.wait()
    assert not (tmp_path / ".lock").exists()
    assert not list(tmp_path.glob(".lock*.tmp"))  # the lock's temporary file is gone too


def test_empty_lock_is_taken_over_only_when_old(tmp_path):
    """An empty lock (a writer killed between creating and filling it, by an
    older ftlab) names nobody: taken over when older than a minute, refused
    while it may be a writer about to fill it."""
    from ftlab.errors import InputError
    from ftlab.sim.runfolder import run_lock

    lock = tmp_path / ".lock"
    lock.write_text("")
    with pytest.raises(InputError, match="another ftlab process"):
        with run_lock(tmp_path):
            pass
    assert lock.exists() and lock.read_text() == ""
    old = time.time() - 120.0
    os.utime(lock, (old, old))
    with run_lock(tmp_path):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()


def test_failed_start_does_not_block_the_corrected_scene(files, tmp_path):
    """A folder holding only what a failed start leaves (scene.toml, empty
    snapshots/) is not a run: another scene may start there."""
    from ftlab.sim.runfolder import check_run_folder

    run = tmp_path / "run"
    (run / "snapshots").mkdir(parents=True)
    (run / "scene.toml").write_text('name = "old"\n')
    assert check_run_folder(run, 'name = "new"\n', resume=False) == "new"


def test_resume_on_missing_folder_says_it_starts_fresh(files, tmp_path, capsys, monkeypatch):
    """--resume on a folder that does not exist: a note says a fresh run
    starts (the run itself is stubbed out here: only the note is checked)."""
    import ftlab.sim.freeze_thaw as FT

    monkeypatch.setattr(FT, "run_protocol", lambda *a, **k: 0)
    out = tmp_path / "nothing"
    main(["sim", "run", str(files / "ok.toml"), "--out", str(out), "--resume"])
    assert "starting a fresh one" in capsys.readouterr().err.splitlines()[0]


def test_auto_dt_follows_a_stiff_wall():
    """time.dt = "auto" with contact.wall_kn = 1e7 N/m (2000 x kn) is within
    the engine's stability limit (before, auto used the grain-grain t_c only,
    and the engine then refused it and offered "auto" again)."""
    import tomllib

    from ftlab.sim.engine import stable_dt
    from ftlab.sim.scene import scene_from_dict

    sc = scene_from_dict(tomllib.loads(SCENE.format(seed=1, count=10, cycles=1, pile="")
                                       + "[contact]\nwall_kn = 1e7\n"))
    _, dt_max = stable_dt(sc.engine_params(), lattice_pile())
    assert sc.resolved_dt() <= dt_max


def test_collapse_and_cap_are_named():
    """Constructed rows: cycle 2 capped with eta_bulk falling 0.58 -> 0.24
    (the issue's collapse) and cycle 3 capped without a fall."""
    from ftlab.sim.runstatus import exit_status, settle_status, warning_lines

    rows = [{"cycle": "0", "eta_bulk": "0.58", "static": "", "ke_end_mgd": ""},
            {"cycle": "1", "eta_bulk": "0.582", "static": "1", "ke_end_mgd": "1e-5"},
            {"cycle": "2", "eta_bulk": "0.24", "static": "0", "ke_end_mgd": "0.3"},
            {"cycle": "3", "eta_bulk": "0.30", "static": "0", "ke_end_mgd": "0.01"}]
    st = settle_status(rows)
    assert st == {"capped_cycles": [2, 3], "collapsed_cycles": [2]}
    lines = warning_lines(st, rows)
    assert len(lines) == 2 and "cycle 2 collapsed" in lines[0] and "0.582 to 0.240" in lines[0]
    assert exit_status(st) == 0 and exit_status(st, strict=True) == 1
