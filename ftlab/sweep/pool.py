"""Run many independent runs on local worker processes or a Dask cluster,
surviving lost workers.

Every task is one run folder and a runner name; a worker calls
:func:`ftlab.sweep.sweep.execute` on it, which records the outcome in the
folder's ``status.json`` and never raises. What this module adds is the
handling of a worker that *dies* (killed, out of memory, a crash in native
code) instead of returning:

- **local** (:func:`run_local`): a small pool of spawned processes, one pipe
  each. When a worker dies, only the run it held is affected: it is put back
  in the queue (resumed from its checkpoints by the next worker) up to
  ``retries`` times, then recorded as failed with the exit code; a fresh
  worker replaces the dead one, and the other workers go on undisturbed.
  (``concurrent.futures.ProcessPoolExecutor`` cannot do this: one dead worker
  breaks the pool and fails every pending run.)
- **Dask** (:func:`run_dask`): the scheduler reschedules the tasks of a lost
  worker itself, up to its ``distributed.scheduler.allowed-failures`` setting
  (default 3), then raises ``KilledWorker``, which is recorded as a failure.

Both call ``on_result(task, status)`` once per task and ``on_tick()`` about
every ``tick_s`` seconds (the progress bar reads the run folders then).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import wait as mp_wait

from ftlab.provenance import write_json

DEFAULT_RETRIES = 2


@dataclass
class Task:
    """One run: its folder, its runner ("protocol" or "pile"), numba threads."""

    run_dir: str
    runner: str
    threads: int | None = None
    attempt: int = 1


def worker_init(parent_pid: int) -> None:
    """A local worker dies with the sweep that started it.

    Killing the sweep alone (``kill PID``, a batch system's time limit) would
    otherwise leave its workers running their points, orphaned, and a resumed
    sweep would start a second writer on the same run folders. Linux: the
    kernel sends SIGTERM when the parent dies (PR_SET_PDEATHSIG); elsewhere a
    thread looks for a new parent every 2 s. The run's checkpoints keep what
    it had finished.
    """
    import threading

    armed = False
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent_pid:  # the sweep died before this worker got here
        os._exit(1)
    if not armed:
        def watch():
            while os.getppid() == parent_pid:
                time.sleep(2.0)
            os._exit(1)

        threading.Thread(target=watch, daemon=True, name="ftlab-parent-watch").start()


def _worker_main(conn, parent_pid: int, target) -> None:
    """Loop of one local worker: receive a task, run it, send its status."""
    from ftlab.sweep.sweep import execute

    execute = target or execute
    worker_init(parent_pid)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        conn.send(execute(task.run_dir, task.runner, task.threads, attempt=task.attempt))


class _Worker:
    def __init__(self, ctx, target):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, os.getpid(), target), daemon=True)
        self.proc.start()
        child.close()
        self.task = None

    def give(self, task):
        self.task = task
        self.conn.send(task)

    def stop(self):
        try:
            self.conn.send(None)
        except OSError:
            pass


def _lost(task: Task, exitcode, retries: int) -> dict | None:
    """Status of a run whose worker died: None when it is to be retried."""
    if task.attempt <= retries:
        return None
    status = {"state": "failed", "attempt": task.attempt,
              "error": f"worker lost {task.attempt} times (last exit code {exitcode}); "
                       f"the run itself may kill its worker (memory?): run it alone with ftlab sim run"}
    write_json(os.path.join(task.run_dir, "status.json"), status)
    return status


def run_local(tasks, *, workers: int, retries: int = DEFAULT_RETRIES, on_result=None,
              on_tick=None, on_retry=None, tick_s: float = 2.0, target=None) -> None:
    """Run `tasks` (list of :class:`Task`) on `workers` spawned processes.

    A worker that dies costs only the run it held: that run is retried (it
    resumes from its checkpoints) up to `retries` times, then recorded as
    failed; a fresh worker takes the dead one's place. ``target``: the
    function a worker calls, ``f(run_dir, runner, threads, attempt=k) -> status``
    (top-level, picklable; default :func:`ftlab.sweep.sweep.execute`).
    """
    ctx = mp.get_context("spawn")
    queue = list(tasks)
    pool: list[_Worker] = []
    try:
        while queue or any(w.task is not None for w in pool):
            while queue and len(pool) < workers:
                pool.append(_Worker(ctx, target))
            for w in pool:
                if w.task is None and queue:
                    w.give(queue.pop(0))
            busy = [w for w in pool if w.task is not None]
            ready = set(mp_wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=tick_s))
            for w in busy:
                if w.conn in ready or w.proc.sentinel in ready:
                    status = None
                    try:
                        if w.conn.poll():
                            status = w.conn.recv()
                    except (EOFError, OSError):
                        status = None
                    if status is not None:
                        task, w.task = w.task, None
                        if on_result:
                            on_result(task, status)
                        continue
                    # no answer and the process is gone (or going): the worker died
                    w.proc.join(timeout=5)
                    task, w.task = w.task, None
                    pool.remove(w)
                    lost = _lost(task, w.proc.exitcode, retries)
                    if lost is None:
                        task.attempt += 1
                        queue.insert(0, task)
                        if on_retry:
                            on_retry(task, w.proc.exitcode)
                    elif on_result:
                        on_result(task, lost)
            if on_tick:
                on_tick()
    finally:
        for w in pool:
            w.stop()
        for w in pool:
            w.proc.join(timeout=10)
            if w.proc.is_alive():
                w.proc.terminate()
                w.proc.join(timeout=5)


def run_dask(tasks, client, *, on_result=None, on_tick=None, tick_s: float = 2.0) -> None:
    """Run `tasks` on a ``distributed.Client``; lost workers are the scheduler's
    to retry (``distributed.scheduler.allowed-failures``), a task that
    exhausts them is recorded as failed."""
    from ftlab.sweep.sweep import execute

    futs = {client.submit(execute, t.run_dir, t.runner, t.threads, pure=False): t for t in tasks}
    pending = dict(futs)
    while pending:
        for fut in [f for f in pending if f.done()]:
            task = pending.pop(fut)
            try:
                status = fut.result()
            except Exception as exc:  # KilledWorker: lost more often than allowed
                status = {"state": "failed",
                          "error": f"worker lost: {type(exc).__name__}: {exc}".splitlines()[0]}
                write_json(os.path.join(task.run_dir, "status.json"), status)
            if on_result:
                on_result(task, status)
        if on_tick:
            on_tick()
        if pending:
            time.sleep(min(tick_s, 0.5))
