"""ftlab's DEM on 1 and 2 numba threads, on piles of several sizes.

    python benchmarks/bench_threads.py DUMP [DUMP ...] [--steps 1000] [--threads 1 2] [--repeats 1]

Each DUMP is a LAMMPS dump of a settled (or settling) pile in the bench
scene's tube (``benchmarks/bench_dem.py`` writes ``scaled_N.dump`` files into
its ``--work`` folder). Every (dump, thread count, repeat) runs in a fresh
process with ``NUMBA_NUM_THREADS`` set, so that numba's pool has exactly that
many threads; the engine runs 200 warm-up steps, then ``--steps`` timed ones
(``Engine.run``, checks included; rows sorted into cell order every
``--sort-every`` steps, as LAMMPS sorts its atoms). Prints µs per particle-step and the
speedup of each thread count over the first.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

CODE = """
import sys, time
sys.path.insert(0, {here!r})
from ftlab.sim.io import read_state
from ftlab.sim.scene import load_scene
from ftlab.sim.engine import Engine
st = read_state({dump!r})
e = Engine(st, load_scene({scene!r}).engine_params(), threads={t}, sort_every={sort})
e.run(200)
t0 = time.perf_counter(); e.run({n}); w = time.perf_counter() - t0
print(st.n, w / ({n} * st.n))
"""


def one(dump: str, t: int, n: int, sort: int = 1000) -> tuple[int, float]:
    code = CODE.format(here=str(HERE), dump=dump, scene=str(REPO / "scenes" / "bench_pour.toml"), t=t, n=n,
                       sort=sort)
    env = dict(os.environ, NUMBA_NUM_THREADS=str(t))
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    npart, sec = out.stdout.split()[-2:]
    return int(npart), float(sec)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dumps", nargs="+")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--sort-every", type=int, default=1000,
                    help="Engine(sort_every=...): rows back in cell order every N steps (0 = never)")
    a = ap.parse_args()
    print("| N | " + " | ".join(f"{t} thread(s), µs/particle-step" for t in a.threads)
          + " | " + " | ".join(f"speedup {t}/{a.threads[0]}" for t in a.threads[1:]) + " |")
    print("|---" * (1 + 2 * len(a.threads) - 1) + "|")
    for dump in a.dumps:
        times = {t: [] for t in a.threads}
        npart = 0
        for _ in range(a.repeats):
            for t in a.threads:  # interleaved
                npart, sec = one(dump, t, a.steps, a.sort_every)
                times[t].append(sec)
        med = {t: statistics.median(v) for t, v in times.items()}
        base = med[a.threads[0]]
        print(f"| {npart} | " + " | ".join(f"{1e6 * med[t]:.4f}" for t in a.threads) + " | "
              + " | ".join(f"{base / med[t]:.2f}x" for t in a.threads[1:]) + " |", flush=True)


if __name__ == "__main__":
    main()
