"""A run folder's life: what it holds, who writes it, what a resume may change.

``ftlab sim run`` and ``ftlab sim pile`` write into ``--out RUN``.  Before
anything is written (``docs/sim.md``, "Run folders"):

* a RUN that holds files which are not an ftlab run is refused, with or
  without ``--resume`` (a run is never written among a user's files);
* a RUN holding a run of another scene is refused; one of the same scene
  needs ``--resume``;
* a resume may ask for more cycles than the run had planned (the run is
  extended, and ``scene.toml`` and ``manifest.json`` say the new count), but
  not for fewer than it has done (``scene.toml`` would disagree with
  ``cycles.csv``);
* a lock file ``RUN/.lock`` (pid, host, start time) keeps a second writer
  out while the first runs; a lock left by a process that is gone is taken
  over.

A folder that holds only what a failed start leaves (``scene.toml``, empty
``snapshots/``, no result) is not a run: a corrected scene starts there.
"""
from __future__ import annotations

import csv
import json
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path

from ftlab.errors import InputError

LOCK = ".lock"
#: names an ftlab run writes at its top level (anything else is the user's)
RUN_NAMES = frozenset({"scene.toml", "manifest.json", "cycles.csv", "snapshots", "voronoi", "pile",
                       "pile.npz", "pile.dump", LOCK})
#: the names whose presence means that results exist
RESULT_NAMES = ("manifest.json", "cycles.csv", "pile.npz", "pile", "snapshots")


def _has_results(out: Path) -> bool:
    for name in RESULT_NAMES:
        p = out / name
        if p.is_file() or (p.is_dir() and any(p.iterdir())):
            return True
    return False


def check_run_folder(out: Path, scene_toml: str, resume: bool, *, same=None) -> str:
    """Classify ``out`` for a run of the scene whose resolved TOML is
    ``scene_toml``, refusing what must not be written into.  Writes nothing.

    Parameters
    ----------
    out : Path
        The run folder (``--out``).
    scene_toml : str
        The resolved scene of the new run.
    resume : bool
        ``--resume`` was given.
    same : callable, optional
        ``same(old_text, new_text) -> bool``: whether a run recorded with
        ``old_text`` may be continued by ``new_text`` (default: equal texts).

    Returns
    -------
    str
        ``"new"`` (missing, empty, or only a failed start's files) or
        ``"resume"`` (a run of the same scene, to continue).
    """
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder; choose a new folder name")
    if not out.exists() or not any(out.iterdir()):
        return "new"
    foreign = sorted(p.name for p in out.iterdir()
                     if p.name not in RUN_NAMES and not (p.name.startswith(".") and p.name.endswith(".tmp")))
    scene_file = out / "scene.toml"
    if foreign and not (scene_file.is_file() and _has_results(out)):
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise InputError(f"--out {out}: holds files that are not an ftlab run ({shown}); "
                         "choose a new or empty folder")
    if not _has_results(out):
        return "new"  # a failed start: nothing computed, the (corrected) scene starts here
    if not scene_file.is_file():
        raise InputError(f"--out {out}: holds run results but no scene.toml, so it cannot be "
                         "checked against this scene; choose another --out")
    try:
        old = scene_file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{scene_file}: not a text file; this folder's run cannot be "
                         "continued: choose another --out") from None
    if not (same or str.__eq__)(old, scene_toml):
        raise InputError(f"--out {out}: holds a run of a different scene (its scene.toml differs); "
                         "choose another --out")
    if not resume:
        raise InputError(f"--out {out}: already holds a run of this scene; continue it with "
                         "--resume, or choose another --out")
    return "resume"


def read_cycle_rows(path: Path, columns=("cycle", "steps", "static")) -> list[dict]:
    """The rows of a run's ``cycles.csv``, checked: every row complete, the
    ``columns`` present and ``cycle`` counting 0, 1, 2, ...  A missing file
    gives no rows.  Raises InputError naming the line of the first problem."""
    if not path.exists():
        return []
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            header = reader.fieldnames or []
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: not a readable CSV table ({exc}); restore it from a copy, "
                         "or start a new run with another --out") from None
    fix = "the file was cut short or edited: restore it from a copy, or start a new run with another --out"
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"{path}: column(s) {', '.join(missing)} missing; {fix}")
    for i, r in enumerate(rows):
        line = i + 2
        if None in r or any(v is None for v in r.values()):
            raise InputError(f"{path}: line {line} has {len([v for v in r.values() if v is not None])} "
                             f"of {len(header)} fields; {fix}")
        try:
            cyc, steps = int(r["cycle"]), float(r["steps"])
        except ValueError:
            raise InputError(f"{path}: line {line}: 'cycle' = {r['cycle']!r} or 'steps' = {r['steps']!r} "
                             f"is not a number; {fix}") from None
        if cyc != i or not steps >= 0:
            raise InputError(f"{path}: line {line}: cycle {cyc} where {i} belongs; {fix}")
    return rows


def read_manifest(path: Path) -> dict:
    """A run's ``manifest.json`` as a dict ({} when missing).  Raises
    InputError when it is not a JSON object."""
    if not path.exists():
        return {}
    try:
        man = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc}); restore it from a copy, or delete it to "
                         "resume without the earlier wall and CPU times") from None
    if not isinstance(man, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(man).__name__}; restore it "
                         "from a copy, or delete it to resume without the earlier timings")
    return man


def check_cycles(out: Path, done: int, planned: int) -> None:
    """A resume may extend a run, not shorten it below the cycles done."""
    if planned < done:
        raise InputError(f"--out {out}: {done} cycles are done; a resume with freeze_thaw.cycles = "
                         f"{planned} would leave scene.toml disagreeing with cycles.csv: set cycles >= "
                         f"{done} (more cycles extend the run), or choose another --out")


# ----------------------------------------------------------------- the lock
def _alive(pid: int, since=None) -> bool:
    """Whether the process that wrote a lock at time ``since`` (s since the
    epoch) can still be running as ``pid``.

    A zombie is not alive: a run killed with its parent (``kill -9`` of an
    ensemble) waits unreaped wherever the system's init does not reap, and
    ``kill(pid, 0)`` still finds it. Neither is a process that started after
    the lock was written: the pid was reused. Both are read from
    ``/proc/PID/stat`` where there is one."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        pass
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return True  # no /proc (or it vanished while read): kill(pid, 0) is the answer
    if fields[0] in ("Z", "X"):
        return False
    if isinstance(since, (int, float)):
        try:
            with open("/proc/stat", encoding="ascii") as f:
                boot = next(float(line.split()[1]) for line in f if line.startswith("btime "))
            started = boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError, StopIteration):
            return True
        if started > since + 2.0:  # btime and the tick count are whole seconds and ticks
            return False
    return True


def _age(path: Path) -> float:
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return 0.0


def _read_lock(path: Path) -> dict:
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        return info if isinstance(info, dict) else {}
    except (OSError, UnicodeDecodeError, ValueError):
        return {}


def _create_with(path: Path, text: str) -> None:
    """Create ``path`` holding ``text``, or raise FileExistsError: the text is
    written to a temporary file first and hard-linked into place, so a process
    killed at any moment leaves no lock, or a whole one (never an empty lock
    that names nobody). Where the file system has no hard links, an exclusive
    create and a write."""
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        try:
            os.link(tmp, path)
        except FileExistsError:
            raise
        except OSError:  # no hard links here
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
    finally:
        os.unlink(tmp)


@contextmanager
def run_lock(out: Path):
    """Hold ``out/.lock`` while the body runs (``out`` must exist).

    A lock whose process is gone (same host, pid not running) is taken
    over (a zombie, or a pid reused by a later process, counts as gone); a
    live one raises InputError naming its pid and host.
    """
    path = out / LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    for _ in range(3):
        try:
            _create_with(path, json.dumps(me))
        except FileExistsError:
            other = _read_lock(path)
            pid, host = other.get("pid"), other.get("host")
            if isinstance(pid, int) and host == me["host"] and not _alive(pid, other.get("started")):
                path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            if not other and _age(path) > 60.0:
                # an empty lock that names nobody: a process killed between creating it and
                # writing it (ftlab before the sixth session of 2026-12-24 wrote it in two steps)
                path.unlink(missing_ok=True)
                continue
            since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(other["started"])) \
                if isinstance(other.get("started"), (int, float)) else "an unknown time"
            raise InputError(f"--out {out}: another ftlab process (pid {pid}, host {host}, since "
                             f"{since}) is writing this run; wait for it to end or stop it; if it is "
                             f"gone, remove {path}") from None
        break
    else:  # pragma: no cover - three stale locks in a row: another process races us
        raise InputError(f"--out {out}: could not take the lock {path}; try again")
    try:
        yield
    finally:
        if _read_lock(path).get("pid") == me["pid"]:
            path.unlink(missing_ok=True)
