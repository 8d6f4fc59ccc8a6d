"""The forces an Engine computes at its start, in two checkouts, on one pile.

    python benchmarks/ab_setup_forces.py OTHER_TREE PILE.npz SCENE.toml [--no-history]

Each tree loads the pile, builds ``Engine(state, scene.engine_params(), threads=1)``
and runs its setup pass (``run(0)``) in a fresh process; the script prints the
largest difference of force and torque relative to the largest value (0 when
bit-identical). ``--no-history`` zeroes the contact histories first. Used for
docs/performance.md ("One force path"): where two builds' runs part.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CODE = """
import sys, numpy as np
sys.path.insert(0, sys.argv[1])
from ftlab.sim.io import load_snapshot
from ftlab.sim.scene import load_scene
from ftlab.sim.engine import Engine
st, _ = load_snapshot(sys.argv[2])
if sys.argv[5] == "1":
    st.pair_shear[:] = 0
    st.wall_hist[:] = 0
e = Engine(st, load_scene(sys.argv[3]).engine_params(), threads=1)
e.run(0)
np.savez(sys.argv[4], force=e.state.force, torque=e.state.torque)
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path)
    ap.add_argument("pile", type=Path)
    ap.add_argument("scene", type=Path)
    ap.add_argument("--no-history", action="store_true")
    a = ap.parse_args()
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as tmp:
        out = []
        for i, tree in enumerate((REPO, a.other.resolve())):
            f = Path(tmp) / f"{i}.npz"
            subprocess.run([sys.executable, "-c", CODE, str(tree), str(a.pile), str(a.scene), str(f),
                            "1" if a.no_history else "0"], check=True, env=env)
            out.append(np.load(f))
        for k in ("force", "torque"):
            x, y = out[0][k], out[1][k]
            d = float(np.abs(x - y).max() / max(np.abs(x).max(), 1e-300))
            print(f"{k}: {'bit-identical' if np.array_equal(x, y) else f'largest difference {d:.2e} of the largest value'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
