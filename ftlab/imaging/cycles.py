"""Freeze-thaw cycles from a heights table -> packing fraction per cycle.

Segmentation. With a pile temperature (``T_pile_C``), frames colder than the
mid-temperature ``(T_hi + T_lo) / 2`` (5th/95th percentiles) form the cold
spells; cycle n is the n-th cold spell and the warm frames after it, cycle 0
the frames before the first one. Without a temperature the water height does
the same job (it rises when the water freezes). The end-of-thaw plateau of
a cycle is its frames within ``warm_tol_C`` of ``T_hi`` after the cold spell
(or, from the water signal, back within 15 % of the rise from the baseline).

Packing fraction. The bed of grain mass M (density rho) in a tube of inner
area A = pi D^2 / 4 with absolute height H has eta = M / (rho A H). The
height of cycle n is H_n = H_0 + (h_n - h_0), h the plateau mean of
``h_grain_mm`` (mean of its last ``n_last`` good frames); H_0 is ``h0_mm``,
or M / (rho A eta0) when both ``eta0`` and the mass are given. With only
``eta0`` and ``h0_mm``: eta_n = eta0 H_0 / H_n (the mass cancels).

Plateau height: the mean of the plateau frames weighted by 1 / err^2, err
the per-frame error ``grain_err_mm`` (or ``grain_err_px`` times the scale);
its standard error s_n = sqrt(1 / sum w) * max(1, sqrt(chi^2 / (k - 1))), so
scatter beyond the frames' own error bars widens it (Birge ratio). Without
per-frame errors: the plain mean and its scatter's standard error.

Error: eta_err = eta * sqrt(s_n^2 + (c * |H_n - H_0|)^2) / H_n, c the relative
calibration error. Cycle 0 gets its own plateau's s_n like every cycle (the
error of the reference height itself is common to all cycles).

Thermal expansion (option): eta at the plateau temperature T is
eta * (1 + beta_g (T - T_ref)) / (1 + (2/3) beta_t (T - T_ref)), with
volumetric coefficients beta_g = 25.5e-6 /K (beads) and beta_t = 9.9e-6 /K
(borosilicate tube), from the paper.

Water check: the free water volume changes by A * (h_water,n - h_water,n-1)
between plateaus (the grain volume is fixed); beyond ``water_tol_mm`` the
cycle is flagged ``water_loss`` (leak, evaporation) or ``water_gain``.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ftlab.errors import InputError

BETA_GLASS = 25.5e-6  # 1/K, volumetric, glass beads (paper)
BETA_TUBE = 9.9e-6  # 1/K, volumetric, borosilicate tube (paper)

ETA_COLUMNS = ["cycle", "time_s", "h_grain_mm", "eta", "eta_err", "n_frames", "T_pile_C", "h_water_mm",
               "water_dV_uL", "water_flag"]


def _runs(mask):
    """Start/stop indices of the runs of True in a boolean array."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def segment_cycles(df, *, warm_tol_C: float = 2.0):
    """Label each frame with its cycle and phase.

    Returns
    -------
    cycle : ndarray of int
    phase : ndarray of str
        From the temperature: ``warm`` (end-of-thaw plateau, or cycle 0),
        ``cooling``, ``freezing``, ``cold``, ``heating``, ``melting``,
        ``warming``; ``no_temperature`` for frames outside the log. From the water
        height: ``warm``, ``frozen``, ``transition``.
    how : str
        ``"temperature"`` or ``"water height"``.

    Raises
    ------
    InputError
        Neither signal shows freeze-thaw cycles.
    """
    n = len(df)
    T = df["T_pile_C"].to_numpy(float) if "T_pile_C" in df else None
    if T is not None and np.isfinite(T).sum() >= 4 and np.nanmax(T) - np.nanmin(T) >= 5.0:
        t_hi, t_lo = np.nanpercentile(T, 95), np.nanpercentile(T, 5)
        Tf = np.where(np.isfinite(T), T, t_hi)
        cold = Tf < 0.5 * (t_hi + t_lo)
        runs = _runs(cold)
        cyc = np.zeros(n, int)
        phase = np.empty(n, object)
        for k, (a, b) in enumerate(runs, start=1):
            cyc[a:] = k
        for k, (a, b) in enumerate(runs, start=1):
            j = a + int(np.argmin(Tf[a:b]))
            jmin_pre = a + int(np.argmin(Tf[a:j + 1]))
            for i in range(a, b):
                if i < j:
                    phase[i] = "freezing" if (abs(Tf[i]) < 0.5 and i > jmin_pre) else "cooling"
                elif i == j:
                    phase[i] = "cold"
                else:
                    phase[i] = "melting" if abs(Tf[i]) < 0.5 else "heating"
        for i in range(n):
            if phase[i] is None:
                if Tf[i] >= t_hi - warm_tol_C:
                    phase[i] = "warm"
                else:
                    nxt = i + 1 < n and Tf[i + 1] < Tf[i]
                    phase[i] = "cooling" if nxt else "warming"
        # a frame outside the temperature log (NaN) has an unknown state: never an end-of-thaw plateau
        phase[~np.isfinite(T)] = "no_temperature"
        if not runs:
            raise InputError("temperature: no cold spell found in T_pile_C (is the log aligned with the frames?)")
        return cyc, phase.astype(str), "temperature"
    h = df["h_water_mm"].to_numpy(float) if "h_water_mm" in df else np.full(n, np.nan)
    okw = df["water_ok"].to_numpy(bool) if "water_ok" in df else np.isfinite(h)
    h = np.where(okw, h, np.nan)
    if np.isfinite(h).sum() >= 4:
        b, top = np.nanpercentile(h, 10), np.nanpercentile(h, 95)
        noise = 1.4826 * np.nanmedian(np.abs(np.diff(h[np.isfinite(h)])))
        if top - b > max(0.02, 8 * noise):
            hf = np.where(np.isfinite(h), h, b)
            cold = hf > b + 0.5 * (top - b)
            runs = _runs(cold)
            cyc = np.zeros(n, int)
            for k, (a, _) in enumerate(runs, start=1):
                cyc[a:] = k
            phase = np.where(cold, "frozen", np.where(hf < b + 0.15 * (top - b), "warm", "transition"))
            return cyc, phase.astype(str), "water height"
    raise InputError("heights: no freeze-thaw cycles found (T_pile_C missing or flat, and the water height "
                     "shows no freezing rise); give --temperature LOG.csv")


def _frame_errors_mm(df, idx):
    """Per-frame bed-height errors (mm) of the rows ``idx``: ``grain_err_mm``,
    else ``grain_err_px`` times the table's scale; NaN where unknown."""
    if "grain_err_mm" in df:
        return df["grain_err_mm"].to_numpy(float)[idx]
    if "grain_err_px" in df and df.attrs.get("mm_per_px"):
        return df["grain_err_px"].to_numpy(float)[idx] * float(df.attrs["mm_per_px"])
    return np.full(len(idx), np.nan)


def _plateau_mean(h, e):
    """Weighted mean of plateau heights and its standard error (see module doc)."""
    k = h.size
    if np.all(np.isfinite(e) & (e > 0)):
        w = 1.0 / e ** 2
        m = float(np.sum(w * h) / np.sum(w))
        s = math.sqrt(1.0 / float(np.sum(w)))
        if k >= 2:
            s *= max(1.0, math.sqrt(float(np.sum(w * (h - m) ** 2)) / (k - 1)))
        return m, s
    m = float(h.mean())
    return m, float(h.std(ddof=1) / math.sqrt(k)) if k >= 2 else 0.0


def cycles_from_heights(heights_df, *, eta0: float | None = None, grain_mass_g: float | None = None,
                        grain_density: float = 2500.0, h0_mm: float | None = None, tube_inner_mm: float = 18.4,
                        n_last: int = 3, warm_tol_C: float = 2.0, thermal_expansion: bool = False,
                        T_ref_C: float = 20.0, calib_rel_err: float = 0.005, water_tol_mm: float = 0.05):
    """Packing fraction per freeze-thaw cycle from a heights table.

    Parameters
    ----------
    heights_df : DataFrame
        The ``heights.csv`` table (``cycle`` and ``phase`` are computed when
        absent).
    eta0 : float, optional
        Packing fraction of the initial state (cycle 0).
    grain_mass_g : float, optional
        Mass of the beads (g); with ``grain_density`` (kg/m^3, glass 2500).
    h0_mm : float, optional
        Absolute bed height of the initial state (mm). Needed unless both
        ``eta0`` and ``grain_mass_g`` are given (then H_0 = M / (rho A eta0)).
    tube_inner_mm : float
        Inner diameter of the tube (mm; the paper's 18.4).
    n_last : int
        Plateau frames averaged per cycle (its last good ones).
    thermal_expansion : bool
        Correct eta to the plateau temperature (off by default; see module doc).
    calib_rel_err : float
        Relative uncertainty of the mm/px scale, propagated into eta_err.
    water_tol_mm : float
        Water-height change between plateaus beyond which a cycle is flagged.

    Returns
    -------
    DataFrame
        ``cycle, time_s, h_grain_mm`` (absolute), ``eta, eta_err, n_frames,
        T_pile_C, h_water_mm, water_dV_uL, water_flag`` (eta.csv).
    """
    import pandas as pd

    df = heights_df
    need = ["time_s", "h_grain_mm", "grain_ok"]
    miss = [c for c in need if c not in df]
    if miss:
        raise InputError(f"heights: column '{miss[0]}' is missing; columns found: {', '.join(map(str, df.columns))}")
    if eta0 is None and grain_mass_g is None:
        raise InputError("cycles: give --eta0 X or --grain-mass-g M")
    if eta0 is not None and not 0.3 < eta0 < 0.75:
        raise InputError(f"--eta0 {eta0}: expected a packing fraction between 0.3 and 0.75")
    if grain_mass_g is not None and not grain_mass_g > 0:
        raise InputError(f"--grain-mass-g {grain_mass_g}: expected a positive mass")
    if not grain_density > 0:
        raise InputError(f"--grain-density {grain_density}: expected kg/m^3 > 0")
    if not tube_inner_mm > 0:
        raise InputError(f"--tube-inner-mm {tube_inner_mm}: expected a positive inner diameter (mm)")
    if not (isinstance(n_last, (int, np.integer)) and n_last >= 1):
        raise InputError(f"--n-last {n_last}: expected a whole number of plateau frames >= 1")
    if not calib_rel_err >= 0:
        raise InputError(f"--calib-rel-err {calib_rel_err}: expected a relative error >= 0")
    area = math.pi * (0.5 * tube_inner_mm) ** 2  # mm^2
    rho = grain_density * 1e-6  # g/mm^3
    if "cycle" not in df or "phase" not in df:
        cyc, phase, _ = segment_cycles(df, warm_tol_C=warm_tol_C)
        df = df.assign(cycle=cyc, phase=phase)
    ok = df["grain_ok"].astype(bool).to_numpy() & np.isfinite(df["h_grain_mm"].to_numpy(float))
    rows, skipped = [], []
    for c in sorted(df["cycle"].unique()):
        sel = (df["cycle"].to_numpy() == c) & ok & (df["phase"].astype(str).to_numpy() == "warm")
        idx = np.flatnonzero(sel)[-n_last:]
        if idx.size == 0:
            skipped.append(int(c))
            continue
        h = df["h_grain_mm"].to_numpy(float)[idx]
        h_mean, sem = _plateau_mean(h, _frame_errors_mm(df, idx))
        T = float(np.nanmean(df["T_pile_C"].to_numpy(float)[idx])) if "T_pile_C" in df else float("nan")
        hw = float("nan")
        if "h_water_mm" in df and "water_ok" in df:
            wsel = (df["cycle"].to_numpy() == c) & df["water_ok"].astype(bool).to_numpy() & \
                   (df["phase"].astype(str).to_numpy() == "warm")
            wi = np.flatnonzero(wsel)[-n_last:]
            if wi.size:
                hw = float(np.mean(df["h_water_mm"].to_numpy(float)[wi]))
        rows.append(dict(cycle=int(c), time_s=float(df["time_s"].to_numpy(float)[idx].mean()), h_rel=h_mean,
                         sem=sem, n_frames=int(idx.size), T_pile_C=T, h_water_mm=hw))
    if skipped:
        warnings.warn(f"cycles without a good end-of-thaw plateau were left out: {skipped}", stacklevel=2)
    if not rows or rows[0]["cycle"] != 0:
        raise InputError("heights: no good frame in the initial state (cycle 0); cannot reference the heights")
    out = pd.DataFrame(rows)
    dh = out["h_rel"] - out["h_rel"].iloc[0]
    absolute = h0_mm is None and df.attrs.get("h_grain0_mm") is not None
    if h0_mm is not None:
        if not h0_mm > 0:
            raise InputError(f"--h0-mm {h0_mm}: expected a positive bed height")
        H0 = float(h0_mm)
    elif absolute:
        H0 = float(out["h_rel"].iloc[0])
    elif eta0 is not None and grain_mass_g is not None:
        H0 = grain_mass_g / (rho * area * eta0)
    else:
        raise InputError("cycles: the absolute bed height is unknown; give --h0-mm H (initial bed height, mm) "
                         "or both --eta0 and --grain-mass-g")
    H = H0 + dh
    if not (H > 0).all():
        k = int(np.flatnonzero(~(H.to_numpy() > 0))[0])
        raise InputError(f"cycles: bed height {H.iloc[k]:.4g} mm at cycle {int(out['cycle'].iloc[k])} "
                         f"(H0 = {H0:.4g} mm plus the measured change {dh.iloc[k]:.4g} mm) is not positive; "
                         "check --h0-mm / --grain-mass-g and the mm/px scale")
    if grain_mass_g is not None:
        eta = grain_mass_g / (rho * area * H)
        if eta0 is not None and abs(eta.iloc[0] - eta0) > 0.005:
            warnings.warn(f"--eta0 {eta0} disagrees with the mass and height (eta0 = {eta.iloc[0]:.4f}); "
                          "using the mass", stacklevel=2)
    else:
        eta = eta0 * H0 / H
    err = eta * np.sqrt(out["sem"] ** 2 + (calib_rel_err * dh.abs()) ** 2) / H
    if thermal_expansion:
        dT = out["T_pile_C"] - T_ref_C
        if dT.isna().any():
            raise InputError("--thermal-expansion needs T_pile_C in the heights (give --temperature)")
        eta = eta * (1 + BETA_GLASS * dT) / (1 + (2.0 / 3.0) * BETA_TUBE * dT)
    dhw = out["h_water_mm"] - out["h_water_mm"].iloc[0]
    step = out["h_water_mm"].diff()
    flag = np.where(step < -water_tol_mm, "water_loss", np.where(step > water_tol_mm, "water_gain", ""))
    flag = np.where(out["h_water_mm"].isna(), "no_water_signal", flag)
    res = pd.DataFrame({"cycle": out["cycle"], "time_s": out["time_s"], "h_grain_mm": H, "eta": eta,
                        "eta_err": err, "n_frames": out["n_frames"], "T_pile_C": out["T_pile_C"],
                        "h_water_mm": out["h_water_mm"], "water_dV_uL": area * dhw, "water_flag": flag})
    res.attrs.update(h0_mm=H0, tube_inner_mm=tube_inner_mm, grain_density=grain_density,
                     grain_mass_g=grain_mass_g, eta0=eta0, thermal_expansion=thermal_expansion,
                     skipped_cycles=skipped)
    return res
