"""A pour killed with SIGKILL and resumed gives the uninterrupted pile, bit for bit.

Reference: the same scene poured once without interruption, in a process
with the same build and thread count (`make_pile` promises bit-identical
results then). The interrupted pour is killed three times from the test, at
checkpoints that the test watches appear (two in the deposit, one in the
resettle at the scene's friction), and resumed each time with ``--resume``.
Before the fix the resumed pile differed (another neighbour-list and sort
history after the restart, a resettle budget counted from the resume, and a
checkpoint at the chunk that ended the deposit).
"""
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import tomli_w

from ftlab.errors import InputError
from ftlab.sim.io import load_snapshot

REPO = Path(__file__).resolve().parents[1]

# The shipped quick loose scene with 150 grains in a 6 mm tube: poured with
# high friction, resettled at the scene's, a checkpoint every 20 000 steps
# (the spacing of the reproducer; with checkpoints every 1400 or 5000
# steps the old code happened to resume exactly, with 20 000 it did not).
SCENE = tomllib.loads((REPO / "scenes" / "quick_loose.toml").read_text())
SCENE["grains"]["count"] = 150
SCENE["container"]["diameter"] = 0.006
SCENE["output"] = {"snapshot_every": 20000, "dump": False}
ENV = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def _cmd(scene, out, resume=False):
    return [sys.executable, "-m", "ftlab", "sim", "pile", str(scene), "--out", str(out), "--quiet"] + \
        (["--resume"] if resume else [])


def _checkpoint(out):
    """(step, phase) of the pour's checkpoint, or None while there is none."""
    p = out / "snapshots" / "pile_checkpoint.npz"
    try:
        st, extra = load_snapshot(p)
    except (OSError, ValueError, InputError):  # not there yet, or gone at the end
        return None
    return st.step, extra.get("phase")


def _run_until(scene, out, resume, ready, timeout=600):
    """Start a pour, SIGKILL it once ``ready(checkpoint)`` holds; returns the
    checkpoint it was killed at (None if the pour finished first)."""
    proc = subprocess.Popen(_cmd(scene, out, resume), env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    t0 = time.monotonic()
    try:
        while proc.poll() is None and time.monotonic() - t0 < timeout:
            ck = _checkpoint(out)
            if ck is not None and ready(ck):
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                return ck
            time.sleep(0.02)
        proc.wait(timeout=timeout)
        assert proc.returncode == 0, proc.stderr.read().decode()
        return None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_pour_killed_three_times_resumes_bit_for_bit(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(tomli_w.dumps(SCENE))
    a, b = tmp_path / "A", tmp_path / "B"
    r = subprocess.run(_cmd(scene, a), check=False, env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr

    kills = []
    k = _run_until(scene, b, False, lambda ck: ck[1] == "deposit")
    kills.append(k)
    k = _run_until(scene, b, True, lambda ck: ck[1] == "deposit" and ck[0] > kills[-1][0])
    kills.append(k)
    k = _run_until(scene, b, True, lambda ck: ck[1] == "resettle")
    kills.append(k)
    _run_until(scene, b, True, lambda ck: False)
    assert all(k is not None for k in kills), f"a pour ended before it was killed: {kills}"
    # three distinct moments, in order
    assert kills[0][0] < kills[1][0] <= kills[2][0], kills

    sa, _ = load_snapshot(a / "pile.npz")
    sb, _ = load_snapshot(b / "pile.npz")
    assert sa.step == sb.step
    for name in ("id", "pos", "vel", "omega", "radius", "force", "torque", "wall_hist",
                 "pair_ids", "pair_shear"):
        x, y = getattr(sa, name), getattr(sb, name)
        assert x.shape == y.shape and np.array_equal(x, y), f"{name} differs after the resume"
