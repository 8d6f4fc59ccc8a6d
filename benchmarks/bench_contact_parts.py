"""The contact-list force path, part by part, on a settled pile.

    python benchmarks/bench_contact_parts.py DUMP [--threads 1] [--reps 2000] [--repeats 5]

DUMP: a LAMMPS dump of a settled pile in the bench scene's tube
(``benchmarks/bench_dem.py`` leaves ``settled_N1850.dump`` in its ``--work``
folder). Run it with ``NUMBA_NUM_THREADS`` set to ``--threads``. Prints, in
ns per particle (medians of ``--repeats``, each ``--reps`` calls on the same
state; the state is not advanced, so the parts can be timed alone):

- ``law``: the contact-law loop alone on one block of 64 contacts kept in
  L1, in ns per contact: what the vectorised loop costs on this CPU;
- ``pass``: the whole force pass (`ftlab.sim._contacts.force_pass`);
- ``pass without X``: the pass with one of its loops left out (load,
  gather, law, Coulomb limit, history store, scatter), pairs only;
- ``kick``: the kick (force buffers reduced over the rows each thread wrote,
  velocity and position update, `ftlab.sim._integrate.kick_drift`), and its parallel-region
  launch alone (``first`` and no ``drift``: nothing to do).

The docs/performance.md figures of 2026-12-17 come from this script.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))


def main(argv=None):
    import numba
    from numba import njit

    import ftlab.sim._contacts as KC
    import ftlab.sim._integrate as KI
    from ftlab.sim.engine import Engine
    from ftlab.sim.scene import load_scene
    from ftlab.sim.io import read_state

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dump")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args(argv)
    if a.threads > numba.config.NUMBA_NUM_THREADS:
        raise SystemExit(f"bench_contact_parts: --threads {a.threads} needs NUMBA_NUM_THREADS >= {a.threads}")

    st = read_state(a.dump)
    sc = load_scene(REPO / "scenes" / "bench_pour.toml")
    e = Engine(st, sc.engine_params(), threads=a.threads, sort_every=1000)
    e.run(200)   # sorted into cell order at the start, lists built
    numba.set_num_threads(a.threads)
    # the engine's own arrays (a benchmark of its parts: private on purpose)
    s = e.state
    B = KC.BLK
    parts, inner, walls = e._parts(), e._inner, e._walls
    npair, nwall, ok = KI.draw_inner(e._model, e._use_t, e.inner_skin, parts, e._nl, inner, walls,
                                     e._law, e._bufs.counters)
    assert ok
    cl = {"pw": inner.pw, "pi": inner.pi}
    box, per = walls.box, walls.periodic
    n = s.n

    def median_ns(f, per):
        f()
        ts = []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            for _ in range(a.reps):
                f()
            ts.append((time.perf_counter() - t0) / a.reps / per * 1e9)
        return statistics.median(ts)

    out = {}

    # the law alone, on the first block (kept in L1)
    w = np.empty(KC.NF * B)
    KC._load(B, w, cl["pw"][0])
    KC._gather_pairs(B, w, cl["pi"][0], s.pos, s.vel, s.omega, True, False, box, per)

    @njit
    def law_reps(w, reps, dt):
        for _ in range(reps):
            KC._block_law(64, w, False, 0, True, False, dt)

    w0 = w.copy()
    out["law, ns per contact"] = median_ns(lambda: law_reps(w0.copy(), 200, 0.0), 200 * B)

    @njit
    def pairs(mask, npair, pw, pi_, pos, vel, omega, dt, fb, tb, box, per):
        w = np.empty(KC.NF * B)
        omx = 0.0
        lo, hi = fb.shape[0], 0
        for b in range((npair + B - 1) // B):
            m = min(B, npair - b * B)
            if mask & 1:
                KC._load(m, w, pw[b])
            if mask & 2:
                KC._gather_pairs(m, w, pi_[b], pos, vel, omega, True, False, box, per)
            if mask & 4:
                KC._block_law(m, w, False, 0, True, False, dt)
            if mask & 8:
                KC._block_coulomb(m, w, False)
            if mask & 16:
                KC._store_history(m, w, pw[b])
            if mask & 32:
                omx, lo, hi = KC._scatter(m, w, pi_[b], fb, tb, False, True, omx, lo, hi)
        return omx

    pw_copy = cl["pw"].copy()   # the history store writes into the blocks
    fb, tb = np.zeros((n, 3)), np.zeros((n, 3))
    names = ["load", "gather", "law", "Coulomb limit", "history store", "scatter"]
    for k, name in [(-1, None)] + list(enumerate(names)):
        mask = 63 if k < 0 else 63 - (1 << k)
        key = "pairs, all loops" if k < 0 else f"pairs, without {name}"
        out[key] = median_ns(lambda: pairs(mask, npair, pw_copy, cl["pi"], s.pos, s.vel, s.omega,
                                           0.0, fb, tb, box, per), n)

    def whole_pass():
        KC.force_pass(e._model, e._use_t, e._use_r, False, 0.0, npair, nwall, inner, parts, walls,
                      e._bonds, e._bufs)

    out["pass (pairs and walls)"] = median_ns(whole_pass, n)

    def kick(first, drift):
        # dt = 0: the state does not move, however often it is called
        KI.kick_drift(first, drift, True, 0.0, e._use_drag, e._use_fluid, parts, e._nl, inner,
                      walls, e._law, e._bufs)

    out["kick (reduce + kick + drift)"] = median_ns(lambda: kick(False, True), n)
    out["kick, launch only"] = median_ns(lambda: kick(True, False), n)

    print(f"N = {n}, {npair} inner pairs, {nwall} wall contacts, {a.threads} thread(s); "
          f"force-buffer rows per thread {e._bufs.rows.tolist()}")
    for k, v in out.items():
        unit = "" if "per contact" in k else " ns per particle"
        print(f"{k:34s} {v:8.2f}{unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
