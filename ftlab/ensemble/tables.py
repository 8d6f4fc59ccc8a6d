"""An ensemble folder's tables: ``realisations.csv``, ``ensemble.csv``, ``summary.json``.

Column contract (``docs/ensembles.md``):

- ``realisations.csv``: one row per (scene, realisation, cycle): ``scene,
  realisation, seed, cycle`` then the run's ``cycles.csv`` columns
  (``eta_bulk``, ``eta_height``, ``eta_core``, ``sigma_v``, ``static``,
  ``cpu_s``, ...). Only realisations that finished every cycle asked for.
- ``ensemble.csv``: one row per (scene, cycle): ``scene, cycle, n``, then for
  each of ``eta_bulk``, ``eta_height``, ``sigma_v``: ``<col>_mean, <col>_sd,
  <col>_sem, <col>_lo, <col>_hi`` (95 % interval of the mean).
- ``summary.json``: per scene η∞ two ways and τ with intervals, the
  common-η∞ test across the scenes, and ``paired``: scenes run from the same
  piles compared pile by pile (:func:`summarise`).
- ``paired.csv`` (only when two scenes share their piles: the same seed and
  the same cycle-0 η_bulk, realisation by realisation): one row per (a, b,
  cycle): ``n, diff_mean, diff_sd, diff_sem, diff_lo, diff_hi, equivalent``
  for η_bulk of b − a (:func:`paired_table`).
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


def _frame(table: pd.DataFrame, scene: str, col: str) -> pd.DataFrame:
    """`col` for one scene, realisations by cycles (both sorted)."""
    t = table[table["scene"] == scene]
    return t.pivot(index="realisation", columns="cycle", values=col)


def _matrix(table: pd.DataFrame, scene: str, col: str) -> np.ndarray:
    """(R, K) array of `col` for one scene (rows: realisations, columns: cycles)."""
    return _frame(table, scene, col).to_numpy(dtype=float)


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


EQUIVALENCE_MARGIN = 0.002  # |paired mean difference of eta_bulk| (95 % interval) for "equivalent" settings


def paired_scenes(table: pd.DataFrame) -> list[tuple[str, str, list[int]]]:
    """Pairs of scenes run from the same piles: (a, b, realisations) where
    realisation i of both has the same seed and bit for bit the same
    cycle-0 eta_bulk (the same pile measured the same way), for every
    realisation the two scenes share (at least 2)."""
    out = []
    scenes = list(dict.fromkeys(table["scene"]))
    c0 = table[table["cycle"] == 0].set_index(["scene", "realisation"])
    for i, a in enumerate(scenes):
        for b in scenes[i + 1:]:
            ra = set(c0.loc[a].index) if a in c0.index.get_level_values(0) else set()
            rb = set(c0.loc[b].index) if b in c0.index.get_level_values(0) else set()
            both = sorted(ra & rb)
            if len(both) < 2:
                continue
            same = all(c0.loc[(a, r), "seed"] == c0.loc[(b, r), "seed"]
                       and c0.loc[(a, r), "eta_bulk"] == c0.loc[(b, r), "eta_bulk"] for r in both)
            if same:
                out.append((a, b, both))
    return out


def paired_table(table: pd.DataFrame, margin: float = EQUIVALENCE_MARGIN, pairs=None) -> pd.DataFrame:
    """Per pair of scenes on the same piles (`paired_scenes`, or the given
    ``pairs``: (a, b, realisations)) and cycle: the paired difference b − a of
    eta_bulk (n, mean, sd, sem, lo, hi) and whether its interval lies inside
    ±margin."""
    rows = []
    for a, b, reals in (paired_scenes(table) if pairs is None else pairs):
        fa, fb = _frame(table, a, "eta_bulk").loc[reals], _frame(table, b, "eta_bulk").loc[reals]
        k = min(fa.shape[1], fb.shape[1])
        ea, eb = fa.to_numpy(float)[:, :k], fb.to_numpy(float)[:, :k]
        ok = np.isfinite(ea).all(0) & np.isfinite(eb).all(0)
        k = int(np.argmin(ok)) if not ok.all() else k  # the cycles every pair has
        if k < 1:
            continue
        st = S.paired_difference(ea[:, :k], eb[:, :k], margin=margin)
        for j in range(k):
            rows.append({"a": a, "b": b, "cycle": j, "n": int(st["n"][j]), "diff_mean": st["mean"][j],
                         "diff_sd": st["sd"][j], "diff_sem": st["sem"][j], "diff_lo": st["lo"][j],
                         "diff_hi": st["hi"][j], "equivalent": bool(st["equivalent"][j])})
    cols = ["a", "b", "cycle", "n", "diff_mean", "diff_sd", "diff_sem", "diff_lo", "diff_hi", "equivalent"]
    return pd.DataFrame(rows, columns=cols)


def paired_summary(paired: pd.DataFrame, margin: float = EQUIVALENCE_MARGIN) -> list[dict]:
    """summary.json's ``paired``: per pair, the difference at cycle 10 (if run)
    and at the last cycle, with the equivalence call."""
    out = []
    for (a, b), g in paired.groupby(["a", "b"], sort=False):
        entry = {"a": a, "b": b, "realisations": int(g["n"].iloc[0]), "margin": margin,
                 "what": "eta_bulk of b minus a, paired by pile; equivalent = the 95 % interval inside +/- margin"}
        for label, cyc in (("cycle_10", 10), ("last", int(g["cycle"].max()))):
            r = g[g["cycle"] == cyc]
            if len(r):
                r = r.iloc[0]
                entry[label] = {"cycle": cyc, "mean": float(r["diff_mean"]), "lo": float(r["diff_lo"]),
                                "hi": float(r["diff_hi"]), "equivalent": bool(r["equivalent"])}
        out.append(entry)
    return out


def summarise(table: pd.DataFrame, *, n_boot: int = 400, failures=(), extra=None, paired=None) -> dict:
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
            "paired": paired_summary(paired if paired is not None else paired_table(table)) if len(table) else [],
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
    paired = paired_table(table) if len(table) else None
    if paired is not None and len(paired):
        atomic_write_text(out / "paired.csv", paired.to_csv(index=False))
    summary = summarise(table, n_boot=n_boot, failures=failures, extra=extra, paired=paired)
    write_json(out / "summary.json", summary)
    return summary


def is_ensemble_folder(path) -> bool:
    """A folder is an ensemble folder when it holds ensemble.csv and realisations.csv."""
    p = Path(path)
    return (p / "ensemble.csv").is_file() and (p / "realisations.csv").is_file()


def read_summary(path) -> dict:
    return json.loads((Path(path) / "summary.json").read_text())
