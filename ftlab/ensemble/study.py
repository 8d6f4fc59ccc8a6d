"""A study over settings: several ensembles of the same starts, one per value of a knob.

Issue 16's question is how η∞ of each start depends on a cycling setting
(rolling resistance, the water, the ice). Each setting is one ensemble
folder (``ftlab ensemble ... --set KEY=VALUE --piles-from SOURCE``), every
one started from the same piles, so realisation *i* of a start is the same
packing in every setting and the settings are compared pile by pile.

``collect`` reads the run folders themselves (a running or stopped ensemble
works too), or a folder of an ensemble's committed tables (its
``realisations.csv``: the run folders need not survive): the realisations
of each start that reached ``cycles`` cycles in *every* setting, each cut
at that cycle. ``summarise_study`` gives, per (start, setting), η∞ two ways with intervals (``ftlab.ensemble.stats``),
η at the first and last cycle, the heave against its bound and the cost; per
setting, the test of one common η∞ across the starts; per start and pair of
settings, the paired difference at the last cycle; and per start, the slope
dη∞/d(value) with an interval from a bootstrap that resamples realisations
jointly across the settings (the pairing kept).

``docs/ensembles.md``, "A study over settings".
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from ftlab.ensemble import folder as F
from ftlab.ensemble import stats as S
from ftlab.ensemble.tables import (BOOT_SEED, _frame, common_tests, paired_table, realisation_table,
                                   scene_summary)
from ftlab.errors import FtlabError, InputError, NumericalError


def _table_source(ens: Path):
    """The ``realisations.csv`` a setting is read from when ``ens`` is a folder of committed
    tables (``ftlab ensemble``'s own, or ``partial_tables.py``'s) instead of run folders; else None."""
    p = ens / "realisations.csv"
    return p if not (ens / "ensemble.toml").is_file() and p.is_file() else None


def _read_source_table(p: Path) -> pd.DataFrame:
    t = pd.read_csv(p)
    missing = [k for k in ("scene", "realisation", "seed", "cycle", "eta_bulk") if k not in t.columns]
    if missing:
        raise InputError(f"{p}: no column(s) {', '.join(missing)}; not an ensemble's realisations.csv")
    return t


def _reached(ens: Path) -> tuple[dict, dict]:
    """({(start, i): cycles done}, {(start, i): seed}) of an ensemble folder's realisations
    (or of a folder of its tables: the cycles its ``realisations.csv`` holds)."""
    src = _table_source(ens)
    if src is not None:
        t = _read_source_table(src)
        g = t.groupby(["scene", "realisation"], sort=True)
        done = {(n, int(i)): int(c) for (n, i), c in g["cycle"].max().items()}
        seeds = {(n, int(i)): int(v) for (n, i), v in g["seed"].first().items()}
        return done, seeds
    plan = F.read_plan(ens)
    done, seeds = {}, {}
    for s in plan.get("scenes", []):
        for i in range(int(plan["realisations"])):
            rd = F.run_dir(ens, s["name"], i)
            if (rd / "scene.toml").exists():
                done[(s["name"], i)] = F.cycles_done(rd)
                seeds[(s["name"], i)] = tomllib.loads((rd / "scene.toml").read_text())["seed"]
    return done, seeds


def collect(settings, cycles: int | None = None, starts=None) -> tuple[pd.DataFrame, int]:
    """The realisation rows of every setting, over the realisations common to all.

    Parameters
    ----------
    settings : list of (label, folder, value)
        One ensemble folder per setting; ``value`` the knob's number (or None).
    cycles : int, optional
        Cycles to use; default the largest K that at least 2 realisations of
        every start reached in every setting.
    starts : list of str, optional
        Scene names to use (default: those every setting has).

    Returns
    -------
    (table, K): ``realisation_table`` rows with ``setting``, ``value`` and
    ``start`` columns added (``scene`` is ``start@setting``).
    """
    if not settings:
        raise InputError("study: no ensembles given")
    labels = [lab for lab, _, _ in settings]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise InputError(f"study: setting labels {dup} are given twice; give each ensemble its own label")
    info = {}
    for lab, ens, _ in settings:
        ens = Path(ens)
        if not (ens / "ensemble.toml").is_file() and _table_source(ens) is None:
            raise InputError(f"{ens}: not an ensemble folder (no ensemble.toml) nor one of its tables "
                             f"(no realisations.csv); setting '{lab}'")
        info[lab] = _reached(ens)
    have = [set(n for n, _ in d) for d, _ in info.values()]
    common = sorted(set.intersection(*have))
    starts = list(starts) if starts else common
    for st in starts:
        if st not in common:
            raise InputError(f"study: start '{st}' is not in every ensemble (common: {', '.join(common) or 'none'})")

    def shared(st, k):
        sets = [{i for (n, i), c in d.items() if n == st and c >= k} for d, _ in info.values()]
        both = sorted(set.intersection(*sets))
        # the same start in every setting: the same seed, realisation by realisation
        return [i for i in both if len({info[lab][1][(st, i)] for lab in labels}) == 1]

    if cycles is None:
        top = max((c for d, _ in info.values() for (n, _), c in d.items() if n in starts), default=-1)
        cycles = next((k for k in range(top, 0, -1) if all(len(shared(st, k)) >= 2 for st in starts)), -1)
    if cycles < 1:
        raise InputError("study: fewer than 2 realisations of some start have a cycle in every setting yet")
    frames = []
    for lab, ens, value in settings:
        src = _table_source(Path(ens))
        if src is not None:
            t = _read_source_table(src)
            keep = pd.Series(False, index=t.index)
            for st in starts:
                keep |= (t["scene"] == st) & t["realisation"].isin(shared(st, cycles))
            t = t[keep & (t["cycle"] <= cycles)].copy()
            t["scene"] = t["scene"] + f"@{lab}"
            t = t.sort_values(["scene", "realisation", "cycle"], kind="stable").reset_index(drop=True)
        else:
            rows = []
            for st in starts:
                for i in shared(st, cycles):
                    rows.append((f"{st}@{lab}", i, info[lab][1][(st, i)], F.run_dir(ens, st, i), cycles))
            t = realisation_table(rows)
        t.insert(1, "start", t["scene"].str.rsplit("@", n=1).str[0])
        t.insert(2, "setting", lab)
        t.insert(3, "value", np.nan if value is None else float(value))
        frames.append(t)
    return pd.concat(frames, ignore_index=True), cycles


def slope_replicates(etas, values, idx, estimator: str) -> tuple[float, np.ndarray]:
    """Least-squares slope of η∞ against ``values`` over the settings, and its
    bootstrap replicates.

    ``etas``: list of (R, K) arrays, one per setting, rows the *same*
    realisations (same piles); ``idx`` (B, R): each replicate resamples the
    rows once for every setting, so the pairing is kept. ``estimator``:
    ``"map"`` (fixed point of the one-cycle map) or ``"mehta"`` (Mehta fit of
    the mean). A replicate where a setting's estimator fails is NaN.
    """
    x = np.asarray(values, float)
    if x.size < 2 or np.ptp(x) == 0:
        raise InputError("study: the slope needs at least two settings with different values")
    xc = x - x.mean()

    def fit(vals):
        return float(np.dot(xc, vals - vals.mean()) / np.dot(xc, xc))

    if estimator == "map":
        point = np.array([S.map_fixed_point(e)["value"] for e in etas])
        reps = np.stack([S.bootstrap_map(e, idx) for e in etas], axis=1)
    elif estimator == "mehta":
        point = np.array([S.mehta_fit(e.mean(0))["eta_inf"] for e in etas])
        reps = np.full((idx.shape[0], len(etas)), np.nan)
        for b, rows in enumerate(idx):
            for j, e in enumerate(etas):
                try:
                    reps[b, j] = S.mehta_fit(e[rows].mean(0))["eta_inf"]
                except NumericalError:
                    pass
    else:
        raise InputError(f"study: estimator {estimator!r}; expected 'map' or 'mehta'")
    slopes = np.full(idx.shape[0], np.nan)
    ok = np.isfinite(reps).all(1)
    slopes[ok] = (reps[ok] - reps[ok].mean(1, keepdims=True)) @ xc / np.dot(xc, xc)
    return fit(point), slopes


def summarise_study(table: pd.DataFrame, *, n_boot: int = 400) -> dict:
    """The study's summary (see the module doc) from `collect`'s table."""
    settings = list(dict.fromkeys(table["setting"]))
    starts = list(dict.fromkeys(table["start"]))
    values = table.groupby("setting", sort=False)["value"].first().to_dict()
    rows, per_setting = [], {}
    for k, lab in enumerate(settings):
        scenes = {}
        for j, st in enumerate(starts):
            sc = f"{st}@{lab}"
            t = table[table["scene"] == sc]
            eta = _frame(table, sc, "eta_bulk").to_numpy(float)
            s = scene_summary(eta, n_boot, BOOT_SEED + 100 * k + j)
            later = t[t["cycle"] > 0]
            ratio = (pd.to_numeric(later.get("rise_mm"), errors="coerce")
                     / pd.to_numeric(later.get("rise_bound_mm"), errors="coerce")) if "rise_mm" in t else None
            s["rise_over_bound"] = ({"median": float(np.nanmedian(ratio)), "max": float(np.nanmax(ratio))}
                                    if ratio is not None and np.isfinite(ratio).any() else None)
            cpu = pd.to_numeric(later.get("cpu_s"), errors="coerce") if "cpu_s" in t else None
            s["cpu_s_per_cycle_median"] = float(np.nanmedian(cpu)) if cpu is not None and len(cpu) else None
            scenes[st] = s
            rows.append({"start": st, "setting": lab, "value": values[lab], **_flat(s)})
        per_setting[lab] = {"common_eta_inf": common_tests(scenes)}
    # every pair of settings, start by start, over the realisations `collect` kept: the same source pile
    # (the same seed) in each. Not `paired_scenes`' test of the same cycle-0 η: a setting's own resettle
    # (another contact) moves the start, and that move is part of what the settings differ by.
    pile_pairs = []
    for st in starts:
        labs = [lab for lab in settings if len(table[table["scene"] == f"{st}@{lab}"])]
        for i, a in enumerate(labs):
            for b in labs[i + 1:]:
                ra = set(table[table["scene"] == f"{st}@{a}"]["realisation"])
                rb = set(table[table["scene"] == f"{st}@{b}"]["realisation"])
                both = sorted(ra & rb)
                if len(both) >= 2:
                    pile_pairs.append((f"{st}@{a}", f"{st}@{b}", both))
    paired = paired_table(table, pairs=pile_pairs)
    last = int(table["cycle"].max())
    pairs = []
    for (a, b), g in paired.groupby(["a", "b"], sort=False):
        r = g[g["cycle"] == g["cycle"].max()].iloc[0]
        pairs.append({"a": a, "b": b, "cycle": int(r["cycle"]), "n": int(r["n"]), "mean": float(r["diff_mean"]),
                      "lo": float(r["diff_lo"]), "hi": float(r["diff_hi"]), "equivalent": bool(r["equivalent"])})
    slopes = {}
    have_values = [lab for lab in settings if np.isfinite(values[lab])]
    if len({values[lab] for lab in have_values}) >= 2:
        for j, st in enumerate(starts):
            etas = [_frame(table, f"{st}@{lab}", "eta_bulk").to_numpy(float) for lab in have_values]
            r = etas[0].shape[0]
            idx = S.resample_indices(r, n_boot, BOOT_SEED + 7 + j)
            slopes[st] = {}
            for est in ("mehta", "map"):
                try:
                    point, reps = slope_replicates(etas, [values[lab] for lab in have_values], idx, est)
                    slopes[st][f"eta_inf_{est}"] = S.interval_from_replicates(point, reps, r)
                except FtlabError as exc:
                    slopes[st][f"eta_inf_{est}"] = {"error": str(exc)}
    cpu = float(pd.to_numeric(table.get("cpu_s"), errors="coerce").sum()) / 3600 if "cpu_s" in table else None
    return {"cycles": last, "starts": starts, "settings": {lab: {"value": values[lab], **per_setting[lab]}
                                                           for lab in settings},
            "rows": rows, "paired_last_cycle": pairs, "slope": slopes, "cpu_hours": cpu,
            "bootstrap": {"replicates": n_boot, "seed": BOOT_SEED,
                          "slope": "realisations resampled jointly across the settings (paired)"}}


def _flat(s: dict) -> dict:
    out = {"n": s["n_realisations"]}
    for key in ("eta_inf_mehta", "eta_inf_map", "tau"):
        v = s.get(key, {})
        out[key] = v.get("value", np.nan)
        out[key + "_lo"] = v.get("lo", np.nan)
        out[key + "_hi"] = v.get("hi", np.nan)
    out["eta_0"] = s.get("eta_0", {}).get("mean", np.nan)
    out["eta_last"] = s.get("eta_final", {}).get("mean", np.nan)
    out["eta_last_sd"] = s.get("eta_final", {}).get("sd", np.nan)
    rb = s.get("rise_over_bound") or {}
    out["rise_over_bound_median"] = rb.get("median", np.nan)
    out["rise_over_bound_max"] = rb.get("max", np.nan)
    out["cpu_s_per_cycle"] = s.get("cpu_s_per_cycle_median") or np.nan
    return out


def markdown(summary: dict) -> str:
    """The study as Markdown tables: per start and setting, the common-η∞ tests, the slopes."""
    f4 = "{:.4f}".format

    def iv(v, lo, hi):
        return "—" if not np.isfinite(v) else f"{f4(v)} [{f4(lo)}, {f4(hi)}]"

    lines = [f"{summary['cycles']} cycles; η∞ with 95 % intervals over realisations "
             "(Mehta fit of the mean; fixed point of the one-cycle map)", "",
             "| start | setting | n | η0 | η(last) ± sd | η∞ Mehta | η∞ map | τ | rise/bound median (max) | CPU s/cycle |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in summary["rows"]:
        lines.append(f"| {r['start']} | {r['setting']} | {r['n']} | {f4(r['eta_0'])} | {f4(r['eta_last'])} ± "
                     f"{f4(r['eta_last_sd'])} | {iv(r['eta_inf_mehta'], r['eta_inf_mehta_lo'], r['eta_inf_mehta_hi'])} | "
                     f"{iv(r['eta_inf_map'], r['eta_inf_map_lo'], r['eta_inf_map_hi'])} | "
                     + ("—" if not np.isfinite(r["tau"]) else f"{r['tau']:.1f}")
                     + f" | {r['rise_over_bound_median']:.2f} ({r['rise_over_bound_max']:.2f}) | "
                     f"{r['cpu_s_per_cycle']:.0f} |")
    lines += ["", "| setting | one common η∞ across the starts: Mehta | map |", "|---|---|---|"]
    for lab, s in summary["settings"].items():
        cells = []
        for est in ("eta_inf_mehta", "eta_inf_map"):
            t = s["common_eta_inf"].get(est, {})
            cells.append(f"{t['value']:.4f}, p = {t['p_value']:.2g}" + (" (rejected)" if t.get("reject") else "")
                         if isinstance(t, dict) and "p_value" in t else (t.get("error", "—")
                                                                          if isinstance(t, dict) else "—"))
        lines.append(f"| {lab} | {cells[0]} | {cells[1]} |")
    if summary["paired_last_cycle"]:
        lines += ["", "| b − a (η_bulk, paired by pile, last cycle) | n | mean [95 %] |", "|---|---|---|"]
        for p in summary["paired_last_cycle"]:
            lines.append(f"| {p['b']} − {p['a']} | {p['n']} | {p['mean']:+.4f} [{p['lo']:+.4f}, {p['hi']:+.4f}] |")
    if summary["slope"]:
        lines += ["", "| start | dη∞/d(value), Mehta | map |", "|---|---|---|"]
        for st, s in summary["slope"].items():
            cells = [f"{v['value']:+.4f} [{v['lo']:+.4f}, {v['hi']:+.4f}]" if "value" in v else v["error"]
                     for v in (s["eta_inf_mehta"], s["eta_inf_map"])]
            lines.append(f"| {st} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"
