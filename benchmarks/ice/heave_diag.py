"""Where the heave of a freeze comes from (issue 16): one-cycle runs with
``write_frozen = true``; per run, the top's rise against its bound, the
grains' vertical displacement at full freeze against their height (bulk
strain: the slope below H0 - 3 d; top layer: grains within 1.5 d of the
top), and the voids' volume as a sum of spheres and as their union (Monte
Carlo, 4e5 points below H0), at insertion and at full freeze, as a fraction
of the pore water and as the heave it would make if it all went up.

Also: the rise of the top by the mean over lateral cells of the highest grain
(``top_height_cells``, a mean surface, where the camera's silhouette is a
maximum along each line of sight), and the top grains' mean vertical velocity
at full freeze (a pile still rising, or in flight, has it well above zero).

Usage: python benchmarks/ice/heave_diag.py RUN [RUN ...]  (tube radius and grain diameter from RUN/scene.toml)
"""
import csv
import math
import sys

import tomllib
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ftlab.sim.io import load_snapshot
from ftlab.sim.measure import top_height, top_height_cells


def union_volume(c, r, H, R, n=400000, seed=1):
    rng = np.random.default_rng(seed)
    p = np.c_[rng.uniform(-R, R, (n, 2)), rng.uniform(0, H, n)]
    p = p[np.hypot(p[:, 0], p[:, 1]) < R]
    dist, idx = cKDTree(c).query(p, k=8)
    return (dist < r[idx]).any(axis=1).mean() * math.pi * R**2 * H


print("| run | rise mm | bound mm | bulk strain | top grains rise mm | voids sum/pore (ins -> frozen) | "
      "union/pore | ice added, sum, as heave mm | ice added, union, as heave mm | rise of the cell-mean top mm | "
      "top grains' v_z at full freeze mm/s |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for run in sys.argv[1:]:
    sc = tomllib.loads(Path(f"{run}/scene.toml").read_text())
    R, d = 0.5 * float(sc["container"]["diameter"]), float(sc["grains"]["diameter"])
    s0, _ = load_snapshot(f"{run}/snapshots/cycle_000.npz")
    fr, _ = load_snapshot(f"{run}/snapshots/frozen_001.npz")
    g, v = fr.select(fr.kind == 0), fr.select(fr.kind == 1)
    row = list(csv.DictReader(open(f"{run}/cycles.csv")))[1]
    H0, Hf = top_height(s0, R), top_height(g, R)
    o0, of = np.argsort(s0.id), np.argsort(g.id)
    z0 = s0.pos[o0, 2]
    dz = g.pos[of, 2] - z0
    bulk = z0 < H0 - 3 * d
    eps = np.polyfit(z0[bulk], dz[bulk], 1)[0]
    top = z0 > H0 - 1.5 * d
    A = math.pi * R**2
    pore = A * H0 - (4 / 3 * math.pi * s0.radius**3).sum()
    F = float(row["dilation_used"])
    rf = v.radius
    r0 = rf / F
    s_0, s_f = (4 / 3 * math.pi * r0**3).sum(), (4 / 3 * math.pi * rf**3).sum()
    u_0, u_f = union_volume(v.pos, r0, H0, R), union_volume(v.pos, rf, H0, R)  # both at the frozen centres
    print(f"| {run.rstrip('/').split('/')[-1]} | {1e3 * (Hf - H0):.3f} | {float(row['rise_bound_mm']):.3f} | "
          f"{eps:.4f} | {1e3 * np.median(dz[top]):.3f} | {s_0 / pore:.3f} -> {s_f / pore:.3f} | "
          f"{u_0 / pore:.3f} -> {u_f / pore:.3f} | {1e3 * (s_f - s_0) / A:.3f} | {1e3 * (u_f - u_0) / A:.3f} | "
          f"{1e3 * (top_height_cells(g, R) - top_height_cells(s0, R)):.3f} | {1e3 * g.vel[of, 2][top].mean():.2f} |")
