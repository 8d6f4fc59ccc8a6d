"""Voronoi cells: speed (cells/s) for 2 000, 10 000, 100 000 grains, and route agreement.

Packings: random sequential addition (RSA) of spheres of diameter d = 1 in the
paper's tube (radius 5 d), the height growing with N (so the wall share is
the same and the cost should grow linearly); and N Poisson points in a
periodic box. Engines are timed side by side, medians over repeats (the
machine is shared: compare ratios within one run).

    .venv/bin/python benchmarks/bench_voronoi.py            # 2k, 10k, 100k
    .venv/bin/python benchmarks/bench_voronoi.py --n 2000 10000 --repeat 5
    .venv/bin/python benchmarks/bench_voronoi.py --fast-path --repeat 5   # per-cycle path only
    .venv/bin/python benchmarks/bench_voronoi.py --wall-study               # prism M, tangent plane
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.spatial import cKDTree

from ftlab.structure import Cylinder, PeriodicBox, voronoi_cells


def rsa_tube(n, R=5.0, d=1.0, phi=0.30, seed=0):
    """About n non-overlapping spheres in a tube of radius R, by batched RSA."""
    rng = np.random.default_rng(seed)
    H = n * (np.pi / 6 * d**3) / (phi * np.pi * R**2)
    acc = np.empty((0, 3))
    for _ in range(200):
        m = max(1000, 2 * (n - len(acc)))
        r = np.sqrt(rng.random(m)) * (R - d / 2)
        a = rng.random(m) * 2 * np.pi
        c = np.column_stack([r * np.cos(a), r * np.sin(a), d / 2 + rng.random(m) * (H - d)])
        if len(acc):
            dist, _ = cKDTree(acc).query(c, distance_upper_bound=d)
            c = c[~np.isfinite(dist)]
        # greedy within the batch: drop the later point of each close pair
        pairs = cKDTree(c).query_pairs(d, output_type="ndarray")
        drop = np.zeros(len(c), bool)
        for i, j in pairs[np.argsort(pairs[:, 1])]:
            if not drop[i]:
                drop[j] = True
        acc = np.vstack([acc, c[~drop]])
        if len(acc) >= n:
            break
    acc = acc[:n]
    return acc, Cylinder(R, 0.0, H)


def timed(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 10000, 100000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--fast-path", action="store_true",
                    help="only the per-cycle path (qhull, cells='bulk') and qhull with every cell")
    ap.add_argument("--wall-study", action="store_true",
                    help="prism facets M against M = 16384, and the tangent plane on the LAMMPS peer's pour")
    a = ap.parse_args(argv)
    if a.wall_study:
        return wall_study(a.repeat)
    # warm the numba cache and imports
    P, cyl = rsa_tube(500)
    voronoi_cells(P, 0.5, cyl)
    rows = []
    for n in a.n:
        P, cyl = rsa_tube(n)
        rep = a.repeat if n <= 20000 else min(a.repeat, 2)
        res = {}
        cases = (("qhull", "prism", "bulk"), ("qhull", "prism", "all"), ("qhull", "tangent", "all"),
                 ("clip", "prism", "all"), ("voro++", "prism", "all"))
        if a.fast_path:
            cases = cases[:2]
        for eng, wall, which in cases:
            t, df = timed(lambda: voronoi_cells(P, 0.5, cyl, engine=eng, wall=wall, cells=which), rep)
            if which == "bulk":
                print(f"tube  N={n:>6} {eng:>6}/bulk-only {t:7.3f} s  {n / t:9.0f} cells/s  "
                      f"({int(df.bulk.sum())} bulk cells)", flush=True)
                rows.append({"case": "tube-bulk", "n": n, "engine": eng, "s": t, "cells_per_s": n / t})
                continue
            res[(eng, wall)] = df
            rows.append({"case": "tube", "n": n, "engine": eng, "wall": wall, "s": t, "cells_per_s": n / t,
                         "sum_over_tube_minus_1": float(df.volume.sum() / cyl.volume() - 1),
                         "wall_cells": int(df.at_wall.sum()), "bulk": int(df.bulk.sum())})
            print(f"tube  N={n:>6} {eng:>6}/{wall:<9} {t:7.3f} s  {n / t:9.0f} cells/s  "
                  f"sum/(pi R^2 H) - 1 = {rows[-1]['sum_over_tube_minus_1']:+.2e}", flush=True)
        ref = res[("qhull", "prism")]
        inner = (ref.at_wall + ref.at_bottom + ref.at_top).to_numpy() == 0
        for key, df in res.items():
            rel = np.abs(df.volume.to_numpy() - ref.volume.to_numpy()) / ref.volume.to_numpy()
            print(f"      vs qhull/prism: {key[0]:>6}/{key[1]:<7} interior max rel {rel[inner].max():.1e}, "
                  f"all cells max rel {rel.max():.1e}")
            rows.append({"case": "agreement", "n": n, "engine": key[0], "wall": key[1],
                         "interior_max_rel": float(rel[inner].max()), "all_max_rel": float(rel.max())})
        if a.fast_path:
            continue
        L = n ** (1 / 3)
        pts = np.random.default_rng(1).random((n, 3)) * L
        for eng in ("qhull", "voro++"):
            t, df = timed(lambda: voronoi_cells(pts, 0.01, PeriodicBox((0, 0, 0), (L, L, L)), engine=eng), rep)
            rows.append({"case": "periodic", "n": n, "engine": eng, "s": t, "cells_per_s": n / t})
            print(f"box   N={n:>6} {eng:>6}         {t:7.3f} s  {n / t:9.0f} cells/s", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


def wall_study(repeat):
    """Per-cell change of the prism wall with M, and the tangent-plane model's overhang."""
    from pathlib import Path
    from ftlab.structure import bulk_summary, read_packing
    P, cyl = rsa_tube(2000)
    voronoi_cells(P[:300], 0.5, cyl)
    ref = voronoi_cells(P, 0.5, cyl, wall_facets=16384).volume.to_numpy()
    for M in (128, 256, 512, 1024, 2048, 4096):
        t, df = timed(lambda: voronoi_cells(P, 0.5, cyl, wall_facets=M), repeat)
        v = df.volume.to_numpy()
        print(f"M = {M:5d}: max per-cell rel change vs M = 16384 {np.max(np.abs(v - ref) / ref):.1e}, "
              f"bound (pi^2/3M^2) R = {np.pi**2 / (3 * M * M) * cyl.radius:.1e} d, {t:.2f} s for 2000 grains")
    dump = Path(__file__).resolve().parents[1] / "tests/data/lammps/settled_mu0_N1850.dump"
    pk = read_packing(dump, cylinder_radius=0.005, z_bottom=0.0)
    sel = pk.positions[:, 2] <= 0.0195
    a = voronoi_cells(pk.positions[sel], pk.radii[sel], pk.container, top=0.0195)
    b = voronoi_cells(pk.positions[sel], pk.radii[sel], pk.container, top=0.0195, wall="tangent")
    V = np.pi * 0.005**2 * 0.0195
    w = (a.at_wall == 1).to_numpy()
    rel = (b.volume.to_numpy() - a.volume.to_numpy()) / a.volume.to_numpy()
    print(f"LAMMPS pour, {sel.sum()} grains below 19.5 mm: sum/tube - 1: prism {a.volume.sum() / V - 1:.1e}, "
          f"tangent {b.volume.sum() / V - 1:.2e}; {w.sum()} wall cells tangent/exact - 1: mean {rel[w].mean():.2e}, "
          f"max {rel[w].max():.2e}; others max |rel| {np.abs(rel[~w]).max():.0e}; bulk eta "
          f"{bulk_summary(a)['eta']:.6f} / {bulk_summary(b)['eta']:.6f}")


if __name__ == "__main__":
    main()
