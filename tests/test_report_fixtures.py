"""Small report inputs with known ground truth, built by the tests themselves.

- ``eta.csv``: eta(n) = eta_inf - delta_eta exp(-n/tau) + Gaussian noise of
  known sigma (so the Mehta fit must recover the parameters within a few
  sigma of their standard errors).
- ``heights.csv``: one freeze-thaw cycle per 10 frames, with a temperature
  column, the paper's Fig. 2 shape (heights rise on freezing, fall on thaw).
- a RUN folder: cycles.csv from a Mehta law, manifest.json, scene.toml and
  voronoi/cells_000.csv, cells_020.csv whose volumes are Gamma distributed
  with a known shape k and mean mu_v (eta = V_grain / mu_v).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

LOOSE = {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5}
DENSE = {"eta_inf": 0.596, "delta_eta": -0.021, "tau": 3.4}
SIM_LOOSE = {"eta_inf": 0.594, "delta_eta": 0.019, "tau": 9.7}
SIM_DENSE = {"eta_inf": 0.600, "delta_eta": -0.005, "tau": 5.0}
NOISE = 5e-4  # sigma of the eta noise, also written as eta_err
V_GRAIN = math.pi / 6.0  # grain of diameter 1 (simulation units)


def mehta(n, p):
    return p["eta_inf"] - p["delta_eta"] * np.exp(-np.asarray(n, float) / p["tau"])


def write_eta(path: Path, p: dict, cycles: int = 20, seed: int = 0, noise: float = NOISE) -> Path:
    rng = np.random.default_rng(seed)
    n = np.arange(cycles + 1)
    eta = mehta(n, p) + rng.normal(0.0, noise, n.size)
    pd.DataFrame({"cycle": n, "time_s": n * 3600.0, "h_grain_mm": 40.0 * 0.6 / eta, "eta": eta,
                  "eta_err": np.full(n.size, noise)}).to_csv(path, index=False)
    return path


def write_heights(path: Path, cycles: int = 3, frames_per_cycle: int = 10, with_temperature=True) -> Path:
    rows = []
    period = 3600.0
    for c in range(cycles):
        for j in range(frames_per_cycle):
            t = (c * frames_per_cycle + j) * period / frames_per_cycle
            phase = j / frames_per_cycle
            frozen = 0.3 < phase < 0.8
            T = 24.0 - 28.0 * math.sin(math.pi * phase) if not frozen else min(0.0, -4.0 * math.sin(math.pi * phase))
            dh = 0.4 * math.sin(math.pi * (phase - 0.3) / 0.5) if frozen else 0.0
            hg = -0.05 * c + dh
            hw = -0.05 * c + 1.1 * dh
            rows.append({"frame": len(rows), "file": f"frame_{len(rows):04d}.png", "time_s": t,
                         "grain_row_px": 300.0 - 20 * hg, "water_row_px": 100.0 - 20 * hw,
                         "h_grain_mm": hg, "h_water_mm": hw, "frame_ok": True, "frame_flag": "",
                         "grain_ok": True, "grain_flag": "", "water_ok": True, "water_flag": "",
                         **({"T_pile_C": T, "cycle": c} if with_temperature else {})})
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def gamma_cells(path: Path, eta: float, k: float, n: int, seed: int) -> Path:
    """Voronoi cells whose volumes are Gamma(k) with mean V_grain/eta."""
    rng = np.random.default_rng(seed)
    mu = V_GRAIN / eta
    # Gamma of shape k, for V - V_min with V_min = 0.6 mu (Aste's k-Gamma with an offset)
    vmin = 0.6 * mu
    vol = vmin + rng.gamma(k, (mu - vmin) / k, n)
    xyz = rng.uniform(-4, 4, (n, 3))
    bulk = (np.hypot(xyz[:, 0], xyz[:, 1]) < 3.0).astype(int)
    pd.DataFrame({"id": np.arange(n), "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "radius": 0.5,
                  "volume": vol, "bulk": bulk, "faces": 14}).to_csv(path, index=False)
    return path


def write_run(run: Path, p: dict, cycles: int = 20, seed: int = 1, k0: float = 12.0, k1: float = 14.0) -> Path:
    run.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    n = np.arange(cycles + 1)
    eta = mehta(n, p) + rng.normal(0.0, 3e-4, n.size)
    # sigma_v falls with eta (Aste & Di Matteo), a smooth stand-in
    sigma_v = 0.06 - 0.2 * (eta - 0.57)
    pd.DataFrame({"cycle": n, "eta_bulk": eta, "eta_height": eta - 0.01, "sigma_v": sigma_v,
                  "n_voids": 8000, "steps": 1000 * n}).to_csv(run / "cycles.csv", index=False)
    json.dump({"version": "0.1.0", "seed": seed, "steps": int(1000 * cycles), "wall_s": 1.5,
               "host": {"hostname": "test"}}, open(run / "manifest.json", "w"))
    (run / "scene.toml").write_text(
        f'name = "test_{run.name}"\nseed = {seed}\n\n[pile]\nn_grains = 1850\npreparation = "{run.name}"\n\n'
        f'[protocol]\ncycles = {cycles}\ndilation = 0.09\n')
    (run / "voronoi").mkdir(exist_ok=True)
    gamma_cells(run / "voronoi" / "cells_000.csv", eta[0], k0, 1500, seed + 10)
    gamma_cells(run / "voronoi" / f"cells_{cycles:03d}.csv", eta[-1], k1, 1500, seed + 20)
    return run
