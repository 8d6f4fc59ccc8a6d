"""Read LAMMPS text dumps (ITEM: ATOMS id ... x y z radius ...) into ftlab States."""
from __future__ import annotations

import numpy as np

from ftlab.sim.state import State


def read_dump(path, density=2500.0) -> State:
    with open(path) as f:
        lines = f.readlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
    cols = lines[i].split()[2:]
    a = np.loadtxt(lines[i + 1:], ndmin=2)
    c = {n: a[:, k] for k, n in enumerate(cols)}
    pos = np.column_stack([c["x"], c["y"], c["z"]])
    vel = np.column_stack([c["vx"], c["vy"], c["vz"]]) if "vx" in c else None
    om = np.column_stack([c["omegax"], c["omegay"], c["omegaz"]]) if "omegax" in c else None
    st = State.spheres(pos, c["radius"], density, vel=vel, omega=om)
    st.id[:] = c["id"].astype(np.int64)
    return st
