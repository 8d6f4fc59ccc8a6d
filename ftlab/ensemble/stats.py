"""Statistics of η(n) over independent realisations (pure numpy/scipy/lmfit).

Input everywhere is an array ``eta`` of shape (R, K): R independent
realisations (piles), K cycles n = 0 .. K-1, no missing values. Every
interval here comes from the scatter *between* realisations, never from
the covariance of one fit: a trajectory's residuals are autocorrelated, so
a single fit's standard errors are too small (issue 15).

- :func:`cycle_stats`: per cycle mean, sd, sem and the Student-t 95 %
  interval of the mean.
- :func:`eta_inf_mehta`: Mehta fit (``ftlab.fit``) of the ensemble mean,
  η(n) = η∞ − Δη exp(−n/τ).
- :func:`map_fit`, :func:`map_fixed_point`: the one-cycle map
  F(η) = E[η_{n+1} | η_n], linear, least squares over every pair
  (η_n, η_{n+1}) of every realisation; its fixed point η* = a / (1 − b).
- :func:`bootstrap`: resample realisations (whole trajectories) with
  replacement; :func:`interval_from_replicates` turns the replicates into a
  95 % interval (see there).
- :func:`common_value_test`: one common η∞ across scenes, Welch's
  heteroscedastic test on the per-scene estimates and their between-
  realisation standard errors, and every pairwise difference with its
  interval.

Bias of the map's fixed point (measured in ``benchmarks/ensemble/``, derived
in ``docs/ensembles.md``): least squares on pairs is consistent when the
scatter is *dynamic* (η_{n+1} = a + b η_n + ξ_n, the noise carried forward by
the map). When part of the scatter is measurement-like (η_n = m(n) + u_n with
u an AR(1) of lag-1 correlation φ ≠ b), the regressor η_n carries noise
correlated with the response's and the slope is pulled towards φ; the fixed
point is then pulled towards the mean of the observed η (towards the start),
by about (b − b̂)/(1 − b̂) · (η̄ − η∞).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats as _st

from ftlab.errors import FtlabError, InputError, NumericalError

LEVEL = 0.95


def _check(eta, what="eta", min_r=2, min_k=1) -> np.ndarray:
    a = np.asarray(eta, dtype=float)
    if a.ndim != 2:
        raise InputError(f"{what}: expected an array of shape (realisations, cycles), got shape {a.shape}")
    if a.shape[0] < min_r:
        raise InputError(f"{what}: {a.shape[0]} realisation(s); ensemble statistics need at least {min_r}")
    if a.shape[1] < min_k:
        raise InputError(f"{what}: {a.shape[1]} value(s) per realisation (cycles 0 to {a.shape[1] - 1}); "
                         f"need cycles 0 to {min_k - 1} at least (--cycles {min_k - 1})")
    if not np.isfinite(a).all():
        r, k = np.argwhere(~np.isfinite(a))[0]
        raise InputError(f"{what}: value {a[r, k]} at realisation {r}, cycle {k}; every value must be finite")
    return a


def t_quantile(df: float, level: float = LEVEL) -> float:
    """Two-sided Student-t quantile t_{(1+level)/2, df}."""
    return float(_st.t.ppf(0.5 + level / 2.0, df))


def cycle_stats(eta, level: float = LEVEL) -> dict:
    """Per-cycle statistics over realisations.

    Parameters
    ----------
    eta : array_like, shape (R, K)
        η (or any observable) of R realisations at K cycles; R >= 2.
    level : float
        Confidence level of the interval of the mean.

    Returns
    -------
    dict of arrays, shape (K,)
        ``n`` (R), ``mean``, ``sd`` (ddof 1), ``sem`` = sd / √R, ``lo``, ``hi``
        = mean ∓ t_{(1+level)/2, R−1} sem (exact for normal scatter).
    """
    a = _check(eta)
    r = a.shape[0]
    mean = a.mean(axis=0)
    sd = a.std(axis=0, ddof=1)
    sem = sd / math.sqrt(r)
    half = t_quantile(r - 1, level) * sem
    return {"n": np.full(a.shape[1], r), "mean": mean, "sd": sd, "sem": sem,
            "lo": mean - half, "hi": mean + half}


# ------------------------------------------------------------------ the one-cycle map

def _pair_sums(a: np.ndarray) -> np.ndarray:
    """Per realisation: (count, Σx, Σy, Σxx, Σxy) of its pairs (x, y) = (η_n, η_{n+1}),
    centred on the overall mean for round-off."""
    c = a.mean()
    x, y = a[:, :-1] - c, a[:, 1:] - c
    m = x.shape[1]
    return np.stack([np.full(a.shape[0], float(m)), x.sum(1), y.sum(1), (x * x).sum(1),
                     (x * y).sum(1)], axis=1), c


def _line_from_sums(s: np.ndarray, c: float):
    """Least-squares line y = a + b x from summed (count, Σx, Σy, Σxx, Σxy) (last axis)."""
    n, sx, sy, sxx, sxy = (s[..., i] for i in range(5))
    with np.errstate(divide="ignore", invalid="ignore"):
        b = (n * sxy - sx * sy) / (n * sxx - sx * sx)
        a0 = (sy - b * sx) / n
    # back from centred coordinates: y - c = a0 + b (x - c)
    return a0 + c - b * c, b


def map_fit(eta) -> tuple[float, float]:
    """Linear one-cycle map η_{n+1} = a + b η_n, least squares over every pair.

    Parameters
    ----------
    eta : array_like, shape (R, K), K >= 3

    Returns
    -------
    (a, b) : intercept (same unit as η) and slope (dimensionless).
    """
    a = _check(eta, min_r=1, min_k=3)
    s, c = _pair_sums(a)
    icpt, slope = _line_from_sums(s.sum(0), c)
    if not (np.isfinite(icpt) and np.isfinite(slope)):
        raise NumericalError("one-cycle map: η_n does not vary over the pairs, so the map's slope is "
                             "undefined; the realisations have not moved (run more cycles or check the scene)")
    return float(icpt), float(slope)


def _fixed_point(icpt, slope, max_slope):
    with np.errstate(divide="ignore", invalid="ignore"):
        fp = icpt / (1.0 - slope)
    return np.where(np.isfinite(fp) & (slope < max_slope), fp, np.nan)


MAX_SLOPE = 0.99  # a map steeper than this converges over > 100 cycles: its fixed point is an extrapolation


def map_fixed_point(eta) -> dict:
    """Fixed point η* = a / (1 − b) of the linear one-cycle map.

    Raises NumericalError when the map is not contracting (b >= 0.99: η* would be
    an extrapolation over more than ~100 cycles, or does not exist).

    Returns
    -------
    dict : ``value`` (η*), ``a``, ``b``, ``tau_map`` = −1 / ln b (cycles; the
    Mehta τ of the deterministic map), ``pairs``.
    """
    a = _check(eta, min_r=1, min_k=3)
    icpt, slope = map_fit(a)
    fp = float(_fixed_point(icpt, slope, MAX_SLOPE))
    if not math.isfinite(fp):
        raise NumericalError(f"one-cycle map: slope b = {slope:.4g} >= {MAX_SLOPE}: the map is not "
                             "contracting, so its fixed point is not identified; run more cycles")
    tau = -1.0 / math.log(slope) if 0 < slope < 1 else None  # no Mehta time for b <= 0
    return {"value": fp, "a": icpt, "b": slope, "tau_map": tau, "pairs": int(a.shape[0] * (a.shape[1] - 1))}


def bootstrap_map(eta, idx: np.ndarray) -> np.ndarray:
    """Fixed points of the map refitted on resampled realisations.

    ``idx`` (B, R): realisation indices of each replicate. Replicates whose map
    is not contracting come out NaN (counted by the caller). Vectorised: each
    realisation's pair sums once, then B sums.
    """
    a = _check(eta, min_r=1, min_k=3)
    s, c = _pair_sums(a)
    icpt, slope = _line_from_sums(s[idx].sum(axis=1), c)
    return _fixed_point(icpt, slope, MAX_SLOPE)


# ------------------------------------------------------------------ Mehta fit of the mean

def mehta_fit(mean, cycles=None) -> dict:
    """Mehta law fitted to an ensemble-mean trajectory with ``ftlab.fit.fit_law``.

    Returns ``eta_inf``, ``delta_eta``, ``tau`` (cycles) values, or raises
    NumericalError when the fit cannot identify the law (η flat within noise).
    """
    from ftlab.fit import fit_law

    y = np.asarray(mean, dtype=float)
    x = np.arange(y.size, dtype=float) if cycles is None else np.asarray(cycles, dtype=float)
    rep = fit_law(x, y, law="mehta")
    if not rep.identifiable:
        raise NumericalError("Mehta fit of the ensemble mean: not identifiable (η(n) flat within its "
                             "scatter); use the map's fixed point or run more cycles")
    return {k: float(rep.params[k].value) for k in ("eta_inf", "delta_eta", "tau")}


# ------------------------------------------------------------------ bootstrap and intervals

def resample_indices(n_real: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, n_real) realisation indices drawn with replacement (numpy PCG64, `seed`)."""
    return np.random.default_rng(seed).integers(0, n_real, size=(n_boot, n_real))


def interval_from_replicates(value: float, reps, n_real: int, level: float = LEVEL) -> dict:
    """95 % interval from bootstrap replicates over realisations.

    The bootstrap variance of a mean of R values is (R−1)/R times the usual
    s²/R; so the standard error is sd(replicates)·√(R/(R−1)) and the interval
    value ∓ t_{(1+level)/2, R−1}·se, which is exact for the mean of normal
    realisations and, for a smooth statistic, keeps the nominal coverage at
    the R ~ 10 of an ensemble where percentile intervals undercover.
    Replicates that failed (NaN) are dropped and counted; more than 10 %
    failed raises NumericalError.
    """
    reps = np.asarray(reps, dtype=float)
    ok = reps[np.isfinite(reps)]
    failed = reps.size - ok.size
    if ok.size < 2 or failed > 0.1 * reps.size:
        raise NumericalError(f"bootstrap: {failed} of {reps.size} replicates failed (the estimator is not "
                             "identified on resampled realisations); run more realisations or cycles")
    se = float(ok.std(ddof=1) * math.sqrt(n_real / (n_real - 1)))
    half = t_quantile(n_real - 1, level) * se
    return {"value": float(value), "lo": float(value - half), "hi": float(value + half), "se": se,
            "df": n_real - 1, "bootstrap": int(reps.size), "bootstrap_failed": int(failed)}


def bootstrap(eta, statistic, idx: np.ndarray) -> np.ndarray:
    """``statistic(eta[idx[i]])`` for each replicate i; NaN where it raised NumericalError."""
    a = _check(eta)
    out = np.empty(idx.shape[0])
    for i, rows in enumerate(idx):
        try:
            out[i] = statistic(a[rows])
        except NumericalError:
            out[i] = np.nan
    return out


def estimate_scene(eta, *, n_boot: int = 400, seed: int = 0, level: float = LEVEL) -> dict:
    """η∞ of one scene two ways, τ, each with a between-realisation interval.

    Parameters
    ----------
    eta : array_like, shape (R, K)
        η_bulk of R >= 2 realisations at cycles 0 .. K−1 (K >= 3; the Mehta fit needs K >= 4).
    n_boot : int
        Bootstrap replicates (resampled realisations).
    seed : int
        Seed of the resampling (recorded by the caller).

    Returns
    -------
    dict
        ``eta_inf_mehta``, ``eta_inf_map``, ``tau`` (Mehta τ of the mean,
        cycles): each {"value", "lo", "hi", "se", ...}, or {"error": message}
        when that estimator is not identified; ``map`` (a, b, tau_map).
    """
    a = _check(eta, min_k=3)
    r = a.shape[0]
    idx = resample_indices(r, n_boot, seed)
    out = {}
    try:
        fit = mehta_fit(a.mean(0))
        reps = np.full((n_boot, 2), np.nan)
        for i, rows in enumerate(idx):
            try:
                f = mehta_fit(a[rows].mean(0))
                reps[i] = f["eta_inf"], f["tau"]
            except NumericalError:
                pass
        out["eta_inf_mehta"] = interval_from_replicates(fit["eta_inf"], reps[:, 0], r, level)
        out["tau"] = interval_from_replicates(fit["tau"], reps[:, 1], r, level)
        out["delta_eta"] = fit["delta_eta"]
    except FtlabError as exc:  # not identifiable, or too few cycles for three parameters
        out["eta_inf_mehta"] = out["tau"] = {"error": str(exc)}
    try:
        mp = map_fixed_point(a)
        out["eta_inf_map"] = interval_from_replicates(mp["value"], bootstrap_map(a, idx), r, level)
        out["map"] = {k: mp[k] for k in ("a", "b", "tau_map", "pairs")}
    except NumericalError as exc:
        out["eta_inf_map"] = {"error": str(exc)}
    return out


# ------------------------------------------------------------------ one common value?

def welch_df(se2, n):
    """Welch–Satterthwaite degrees of freedom of a sum of variances se2 with n−1 df each."""
    se2, n = np.asarray(se2, float), np.asarray(n, float)
    return float(se2.sum() ** 2 / np.sum(se2**2 / (n - 1)))


def common_value_test(estimates: dict, level: float = LEVEL) -> dict:
    """Test one common value across scenes (Welch 1951, heteroscedastic groups).

    Parameters
    ----------
    estimates : dict
        scene -> {"value", "se", "n"}: an estimate, its between-realisation
        standard error and the number of realisations behind it (>= 2 scenes).

    Returns
    -------
    dict
        ``value`` (inverse-variance weighted common value) with ``lo``/``hi``,
        ``F``, ``df1`` = S−1, ``df2``, ``p_value``, ``reject`` (at 1 − level),
        and ``differences``: every pair a − b with its Welch interval.

    Notes
    -----
    Welch's statistic, with w_s = 1/se_s², θ̄ = Σ w θ / Σ w and
    Λ = Σ (1 − w_s/Σw)² / (n_s − 1):
    F = [Σ w (θ − θ̄)² / (S−1)] / [1 + 2 (S−2) Λ / (S²−1)], F ~ F(S−1, (S²−1)/(3Λ)).
    For two scenes it is the square of Welch's t for the difference.
    """
    names = list(estimates)
    if len(names) < 2:
        raise InputError("common-value test: needs at least two scenes")
    th = np.array([estimates[k]["value"] for k in names], float)
    se = np.array([estimates[k]["se"] for k in names], float)
    n = np.array([estimates[k]["n"] for k in names], float)
    if not (se > 0).all():
        raise NumericalError("common-value test: a standard error is zero (identical realisations?)")
    w = 1.0 / se**2
    s = len(names)
    mean = float(np.sum(w * th) / w.sum())
    lam = float(np.sum((1 - w / w.sum()) ** 2 / (n - 1)))
    df2 = (s * s - 1) / (3 * lam)
    f = float(np.sum(w * (th - mean) ** 2) / (s - 1) / (1 + 2 * (s - 2) * lam / (s * s - 1)))
    p = float(_st.f.sf(f, s - 1, df2))
    se_mean = math.sqrt(1.0 / w.sum())
    half = t_quantile(n.sum() - s, level) * se_mean  # the realisations' pooled degrees of freedom
    diffs = []
    for i in range(s):
        for j in range(i + 1, s):
            d = th[i] - th[j]
            sd = math.sqrt(se[i] ** 2 + se[j] ** 2)
            df = welch_df([se[i] ** 2, se[j] ** 2], [n[i], n[j]])
            h = t_quantile(df, level) * sd
            diffs.append({"a": names[i], "b": names[j], "value": float(d), "lo": float(d - h),
                          "hi": float(d + h), "df": df,
                          "p_value": float(2 * _st.t.sf(abs(d) / sd, df))})
    return {"value": mean, "lo": mean - half, "hi": mean + half, "F": f, "df1": s - 1, "df2": float(df2),
            "p_value": p, "reject": bool(p < 1 - level), "level": level, "differences": diffs}


# ------------------------------------------------------------------ paired settings

def paired_difference(a, b, level: float = LEVEL, margin: float | None = None) -> dict:
    """The paired difference b − a of two settings run from the same piles.

    Parameters
    ----------
    a, b : array_like, shape (R, K)
        The same R piles (row r of each from pile r) under two settings,
        cycles 0 … K−1; R >= 2.
    level : float
        Confidence level of the interval of the mean difference.
    margin : float, optional
        An equivalence margin: the settings are called ``equivalent`` at a
        cycle when the whole interval lies inside ±margin (the two
        one-sided tests at (1 − level)/2 each).

    Returns
    -------
    dict of arrays, shape (K,)
        ``n``, ``mean``, ``sd``, ``sem``, ``lo``, ``hi`` of d_r = b_r − a_r
        (Student t with R − 1 degrees of freedom: the pile-to-pile scatter
        cancels in d, so the interval is as wide as the settings' own
        effect on one pile varies), and with ``margin``, ``equivalent``.
    """
    a, b = _check(a, "paired a"), _check(b, "paired b")
    if a.shape != b.shape:
        raise InputError(f"paired difference: shapes {a.shape} and {b.shape} differ; "
                         "the two settings need the same piles and cycles")
    out = cycle_stats(b - a, level)
    if margin is not None:
        if not margin > 0:
            raise InputError(f"paired difference: margin is {margin}; expected > 0")
        out["equivalent"] = (out["lo"] > -margin) & (out["hi"] < margin)
    return out
