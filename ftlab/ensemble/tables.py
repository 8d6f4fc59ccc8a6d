"""An ensemble folder's tables: ``realisations.csv``, ``ensemble.csv``, ``summary.json``.

Column contract (``docs/ensembles.md``):

- ``realisations.csv``: one row per (scene, realisation, cycle): ``scene,
  realisation, seed, cycle`` then the run's ``cycles.csv`` columns
  (``eta_bulk``, ``eta_height``, ``eta_core``, ``sigma_v``, ``static``,
  ``cpu_s``, ...). Only realisations that finished every cycle asked for.
- ``ensemble.csv``: one row per (scene, cycle): ``scene, cycle, n``, then for
  each of ``eta_bulk``, ``eta_height``, ``sigma_v``: ``<col>_mean, <col>_sd,
  <col>_sem, <col>_lo, <col>_hi`` (95 % interval of the mean).
- ``summary.json``: per scene η∞ two ways and τ with intervals, and the
  common-η∞ test across the scenes (:func:`summarise`).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ftlab.ensemble import stats as S
from ftlab.errors import FtlabError
from ftlab.provenance import atomic_write_text, write_json

STAT_COLUMNS = ("eta_bulk", "eta_height", "sigma_v")
KEYS = ("scene", "realisation", "seed", "cycle")
BOOT_SEED = 20261217  # seed of the bootstrap resampling (recorded in summary.json)


def realisation_table(realisations) -> pd.DataFrame:
    """Rows of every complete realisation: ``realisations`` is a list of
    (scene name, index, seed, run folder, cycles)."""
    frames = []
    for name, i, seed, rd, cycles in realisations:
        c = pd.read_csv(Path(rd) / "out" / "cycles.csv")
        c = c[c["cycle"] <= cycles]
        c.insert(0, "seed", seed)
        c.insert(0, "realisation", i)
        c.insert(0, "scene", name)
        frames.append(c[list(KEYS) + [k for k in c.columns if k not in KEYS]])
    if not frames:
        return pd.DataFrame(columns=list(KEYS))
    return pd.concat(frames, ignore_index=True)


def _matrix(table: pd.DataFrame, scene: str, col: str) -> np.ndarray:
    """(R, K) array of `col` for one scene (rows: realisations, columns: cycles)."""
    t = table[table["scene"] == scene]
    return t.pivot(index="realisation", columns="cycle", values=col).to_numpy(dtype=float)


def ensemble_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per scene and cycle: n and mean, sd, sem, 95 % interval of each STAT_COLUMNS
    (cells of a cycle with fewer than two finite values stay empty)."""
    rows = []
    for scene in dict.fromkeys(table["scene"]):
        cyc = sorted(table.loc[table["scene"] == scene, "cycle"].unique())
        block = {"scene": scene, "cycle": cyc}
        n_eta = None
        for col in STAT_COLUMNS:
            m = _matrix(table, scene, col) if col in table else np.full((0, len(cyc)), np.nan)
            vals = {k: np.full(len(cyc), np.nan) for k in ("mean", "sd", "sem", "lo", "hi")}
            counts = np.isfinite(m).sum(0)
            for j in range(len(cyc)):
                v = m[np.isfinite(m[:, j]), j][:, None]
                if v.shape[0] >= 2:
                    st = S.cycle_stats(v)
                    for k in vals:
                        vals[k][j] = st[k][0]
            if n_eta is None:
                n_eta = counts
            for k, v in vals.items():
                block[f"{col}_{k}"] = v
        block["n"] = n_eta
        rows.append(pd.DataFrame(block))
    cols = ["scene", "cycle", "n"] + [f"{c}_{k}" for c in STAT_COLUMNS for k in ("mean", "sd", "sem", "lo", "hi")]
    return pd.concat(rows, ignore_index=True)[cols] if rows else pd.DataFrame(columns=cols)


def _interval(values) -> dict:
    st = S.cycle_stats(np.asarray(values, float)[:, None])
    return {"mean": float(st["mean"][0]), "sd": float(st["sd"][0]), "lo": float(st["lo"][0]),
            "hi": float(st["hi"][0])}


def scene_summary(eta: np.ndarray, n_boot: int, seed: int) -> dict:
    """summary.json entry of one scene from its (R, K) η_bulk array."""
    out = {"n_realisations": int(eta.shape[0]), "cycles": int(eta.shape[1] - 1)}
    if eta.shape[0] < 2:
        msg = f"{eta.shape[0]} complete realisation(s); the statistics need at least 2"
        return {**out, "eta_inf_mehta": {"error": msg}, "eta_inf_map": {"error": msg}, "tau": {"error": msg}}
    out["eta_0"] = _interval(eta[:, 0])
    out["eta_final"] = _interval(eta[:, -1])
    try:
        out.update(S.estimate_scene(eta, n_boot=n_boot, seed=seed))
    except FtlabError as exc:  # too few cycles for any estimator
        msg = str(exc)
        out.update({"eta_inf_mehta": {"error": msg}, "eta_inf_map": {"error": msg}, "tau": {"error": msg}})
    for key in ("eta_inf_mehta", "eta_inf_map", "tau"):
        out.setdefault(key, {"error": "not estimated"})
    return out


def common_tests(scenes: dict) -> dict:
    """The common-η∞ test for each estimator, over the scenes where it is defined."""
    if len(scenes) < 2:
        return {"note": "one scene: give two or more scenes together for the common-eta_inf test"}
    out = {}
    for est in ("eta_inf_mehta", "eta_inf_map"):
        have = {k: {"value": v[est]["value"], "se": v[est]["se"], "n": v["n_realisations"]}
                for k, v in scenes.items() if "value" in v.get(est, {})}
        if len(have) < 2:
            out[est] = {"error": f"defined for {len(have)} scene(s) only; needs two"}
            continue
        try:
            out[est] = {"scenes": list(have), **S.common_value_test(have)}
        except FtlabError as exc:
            out[est] = {"error": str(exc)}
    return out


def summarise(table: pd.DataFrame, *, n_boot: int = 400, failures=(), extra=None) -> dict:
    """summary.json: per scene η∞ (Mehta of the mean, fixed point of the map), τ,
    η at the first and last cycle, and the common-η∞ tests."""
    scenes = {}
    for k, scene in enumerate(dict.fromkeys(table["scene"])):
        eta = _matrix(table, scene, "eta_bulk")
        eta = eta[np.isfinite(eta).all(1)]
        scenes[scene] = scene_summary(eta, n_boot, BOOT_SEED + k)
    cpu = float(pd.to_numeric(table.get("cpu_s", pd.Series(dtype=float)), errors="coerce").sum())
    n_rc = int((table["cycle"] > 0).sum()) if len(table) else 0
    return {"scenes": scenes, "common_eta_inf": common_tests(scenes),
            "bootstrap": {"replicates": n_boot, "seed": BOOT_SEED, "seed_rule": "BOOT_SEED + scene index",
                          "resamples": "realisations (whole trajectories), with replacement"},
            "interval": "value -/+ t_{0.975, R-1} * bootstrap sd * sqrt(R/(R-1))",
            "cpu_hours": cpu / 3600.0, "realisation_cycles": n_rc,
            "failures": list(failures), **(extra or {})}


def write_tables(out, realisations, *, n_boot: int = 400, failures=(), extra=None) -> dict:
    """Write realisations.csv, ensemble.csv and summary.json into `out`; return the summary."""
    out = Path(out)
    table = realisation_table(realisations)
    atomic_write_text(out / "realisations.csv", table.to_csv(index=False))
    atomic_write_text(out / "ensemble.csv", ensemble_table(table).to_csv(index=False))
    summary = summarise(table, n_boot=n_boot, failures=failures, extra=extra)
    write_json(out / "summary.json", summary)
    return summary


def is_ensemble_folder(path) -> bool:
    """A folder is an ensemble folder when it holds ensemble.csv and realisations.csv."""
    p = Path(path)
    return (p / "ensemble.csv").is_file() and (p / "realisations.csv").is_file()


def read_summary(path) -> dict:
    return json.loads((Path(path) / "summary.json").read_text())
