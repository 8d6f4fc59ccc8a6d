"""Global fits: several series fitted at once, sharing parameters, and the
test of shared against separate parameters.

The test (docs/fit.md): the shared model is nested in the separate one
(each series its own law), so with chi2_s (k_s varied parameters) and
chi2_p (k_p) on the N points of all series together,

    F = ((chi2_s - chi2_p) / (k_p - k_s)) / (chi2_p / (N - k_p)),

p = P(F_{k_p-k_s, N-k_p} > F).  p < 0.05 rejects the shared value.  The
Akaike difference dAIC = AIC_shared - AIC_separate (AIC = N ln(chi2/N) + 2k)
is given beside it: negative favours sharing.  This is the paper's central
claim put to the test: that eta_inf does not depend on eta_0.
"""
from __future__ import annotations

import math
import warnings as _warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Union

import numpy as np
import lmfit
from numpy.typing import ArrayLike

from ftlab.errors import FitError, InputError
from ftlab.fit.core import (
    FIT_KWS,
    MAX_NFEV,
    P_IDENTIFIABLE,
    POLISH_KWS,
    _aic_bic,
    _apply_constraints,
    f_test,
    fit_law,
    validate,
)
from ftlab.fit.laws import LAWS
from ftlab.fit.report import FitReport, ParamReport, clean, finite_or_none, fmt

if TYPE_CHECKING:
    import pandas as pd

#: one series given to :func:`fit_global`: (x, y), (x, y, sigma) or a DataFrame
SeriesLike = Union[
    tuple[ArrayLike, ArrayLike], tuple[ArrayLike, ArrayLike, "ArrayLike | None"], "pd.DataFrame"
]


@dataclass
class GlobalFitReport:
    """Result of :func:`fit_global`.

    Attributes
    ----------
    law : str
    share : tuple[str, ...]
        Names of the shared parameters.
    labels : list[str]
    shared : dict[str, ParamReport]
        The shared value(s) ± stderr.
    series : list[dict[str, ParamReport]]
        Per-series parameters of the global fit (shared ones repeated).
    separate : list[FitReport]
        Each series fitted on its own (the alternative model).
    comparison : dict
        chi2/k/AIC/BIC of both models, F, p_value, delta_aic,
        ``shared_rejected`` (bool) and a plain-language ``verdict``.
    """

    law: str
    share: tuple[str, ...]
    labels: list[str]
    shared: dict[str, ParamReport]
    series: list[dict[str, ParamReport]]
    separate: list[FitReport]
    comparison: dict[str, Any]
    chisqr: float | None = None
    redchi: float | None = None
    aic: float | None = None
    bic: float | None = None
    ndata: int = 0
    nvarys: int = 0
    success: bool = True
    warnings: list[str] = field(default_factory=list)
    correl: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        return self.comparison["verdict"]

    def eval(self, i: int, x: ArrayLike) -> np.ndarray:
        """Global-fit model curve of series i at x."""
        # shape parameters of a constant (not identifiable) series are None
        vals = {k: (1.0 if p.value is None else p.value) for k, p in self.series[i].items()}
        return LAWS[self.law].eval(n=np.asarray(x, float), **vals)

    def to_dict(self) -> dict[str, Any]:
        return clean(
            {
                "law": self.law,
                "formula": LAWS[self.law].formula,
                "share": list(self.share),
                "shared": {k: {"value": p.value, "stderr": p.stderr} for k, p in self.shared.items()},
                "series": [
                    {
                        "label": lab,
                        "params": {k: p.to_dict() for k, p in s.items()},
                    }
                    for lab, s in zip(self.labels, self.series)
                ],
                "separate": [r.to_dict() for r in self.separate],
                "comparison": self.comparison,
                "chisqr": self.chisqr,
                "redchi": self.redchi,
                "aic": self.aic,
                "bic": self.bic,
                "ndata": self.ndata,
                "nvarys": self.nvarys,
                "success": self.success,
                "warnings": self.warnings,
                "correl": self.correl,
            }
        )

    def table(self) -> str:
        law = LAWS[self.law]
        lines = [f"global fit, law {self.law}: {law.formula}; shared: {', '.join(self.share)}"]
        for k, p in self.shared.items():
            lines.append(f"  shared {k:<10} {fmt(p.value, p.stderr)}")
        names = list(law.param_names)
        w = max(12, max(len(str(lab)) for lab in self.labels) + 2)
        lines.append("  " + f"{'series':<{w}}" + "".join(f"{n:<28}" for n in names))
        for lab, s in zip(self.labels, self.series):
            cells = []
            for n in names:
                p = s[n]
                note = " (shared)" if n in self.share else (" (fixed)" if p.fixed else "")
                cells.append(f"{(fmt(p.value, p.stderr) + note):<28}")
            lines.append("  " + f"{str(lab):<{w}}" + "".join(cells))
        lines.append("  separate fits:")
        for r in self.separate:
            shared_vals = ", ".join(
                f"{k} = {fmt(r.params[k].value, r.params[k].stderr)}" for k in self.share
            )
            tag = (" (not identifiable: constant model)" if r.model == "constant"
                   else "" if r.identifiable else " (not identifiable)")
            lines.append(f"    {r.label}: {shared_vals}{tag}")
        c = self.comparison
        lines.append(
            f"  shared vs separate: chi2 {c['chisqr_shared']:.4g} (k={c['nvarys_shared']}) vs "
            f"{c['chisqr_separate']:.4g} (k={c['nvarys_separate']}); "
            f"F = {_g(c['F'])}, p = {_g(c['p_value'])}, dAIC = {_g(c['delta_aic'], '.2f')}"
        )
        lines.append(f"  verdict: {c['verdict']}")
        for wn in self.warnings:
            lines.append(f"  warning: {wn}")
        return "\n".join(lines)


def _g(v: float | None, spec: str = ".3g") -> str:
    return "—" if v is None else format(v, spec)


def _coerce_series(item, i):
    """(x, y, sigma|None) or (x, y) or a DataFrame with n|cycle, eta[, eta_err]."""
    if hasattr(item, "columns"):
        cols = list(item.columns)
        xc = next((c for c in ("n", "cycle") if c in cols), None)
        if xc is None or "eta" not in cols:
            raise InputError(
                f"series {i}: a DataFrame needs columns 'n' or 'cycle' and 'eta'; found {', '.join(map(str, cols))}"
            )
        s = item["eta_err"].to_numpy(float) if "eta_err" in cols else None
        return item[xc].to_numpy(float), item["eta"].to_numpy(float), s
    if len(item) == 2:
        return item[0], item[1], None
    if len(item) == 3:
        return item[0], item[1], item[2]
    raise InputError(f"series {i}: expected (x, y) or (x, y, sigma) or a DataFrame")


def fit_global(
    series: Sequence[SeriesLike],
    law: str = "mehta",
    share: Iterable[str] = ("eta_inf",),
    labels: Sequence[str] | None = None,
    fix: Mapping[str, float] | None = None,
    tie: Mapping[str, str] | None = None,
    absolute_sigma: bool = False,
) -> GlobalFitReport:
    """Fit one law to several series at once with shared parameter(s).

    Parameters
    ----------
    series : list
        Each item (x, y), (x, y, sigma) or a DataFrame with columns ``n`` or
        ``cycle``, ``eta`` and optionally ``eta_err``.  At least two.
    law : str
        A key of :data:`ftlab.fit.LAWS`.
    share : sequence of str
        Parameters common to all series (default eta_inf).
    labels : list of str, optional
        Names of the series (default "series 0", ...).
    fix, tie : dict, optional
        As in :func:`fit_law`, applied to every series (tie expressions refer
        to the same series' parameters).
    absolute_sigma : bool
        Treat sigma as absolute.

    Returns
    -------
    GlobalFitReport
        Series on which the law is not identifiable (no change beyond noise)
        enter with the constant model (delta_eta = 0), said in ``warnings``.
    """
    model, share, labels, data = _checked_inputs(series, law, share, labels, fix, tie)
    separate = [
        fit_law(x, y, s, law=law, fix=fix, tie=tie, absolute_sigma=absolute_sigma, label=str(lab))
        for (x, y, s), lab in zip(data, labels)
    ]
    warns: list[str] = []
    params = _joint_params(model, law, share, separate, fix, tie, warns)
    res = _minimise(model, law, params, data, absolute_sigma, warns)

    shared = {n: _pr(res.params[n], n) for n in share}
    per = []
    for i in range(len(data)):
        d = {}
        for n in model.param_names:
            p = res.params[f"s{i}_{n}"]
            d[n] = _pr(p, n)
            if separate[i].model == "constant" and n in model.shape_params and n not in share:
                d[n].value = None  # meaningless: this series has delta_eta = 0
        per.append(d)
    for n in share:
        if shared[n].stderr is None and res.errorbars:
            warns.append(f"shared {n}: stderr could not be estimated")
    comparison = _shared_against_separate(res, separate, share)
    correl = {}
    for n in share:
        c = res.params[n].correl or {}
        row = {k: float(v) for k, v in c.items() if math.isfinite(v) and abs(v) >= 0.1}
        if row:
            correl[n] = row
    return GlobalFitReport(
        law=law,
        share=tuple(share),
        labels=[str(x) for x in labels],
        shared=shared,
        series=per,
        separate=separate,
        comparison=comparison,
        chisqr=comparison["chisqr_shared"],
        redchi=finite_or_none(res.redchi),
        aic=comparison["aic_shared"],
        bic=comparison["bic_shared"],
        ndata=comparison["ndata"],
        nvarys=comparison["nvarys_shared"],
        success=bool(res.success),
        warnings=warns,
        correl=correl,
    )


def _checked_inputs(series, law, share, labels, fix, tie):
    """(model, share, labels, [(x, y, sigma)]) after every argument check."""
    if law not in LAWS:
        raise InputError(f"unknown law '{law}'; choose one of {', '.join(LAWS)}")
    model = LAWS[law]
    share = tuple(share)
    if len(series) < 2:
        raise InputError(f"a global fit needs at least two series; got {len(series)}")
    for name in share:
        if name not in model.param_names:
            raise InputError(
                f"--share {name}: law '{law}' has no parameter '{name}'; its parameters are "
                f"{', '.join(model.param_names)}"
            )
        if name in (fix or {}) or name in (tie or {}):
            raise InputError(f"--share {name}: a shared parameter cannot also be fixed or tied")
    if not share:
        raise InputError("a global fit needs at least one shared parameter (--share P)")
    labels = list(labels) if labels is not None else [f"series {i}" for i in range(len(series))]
    if len(labels) != len(series):
        raise InputError(f"{len(labels)} labels for {len(series)} series")
    data = [validate(*_coerce_series(item, i), source=str(labels[i])) for i, item in enumerate(series)]
    return model, share, labels, data


def _joint_params(model, law, share, separate, fix, tie, warns):
    """The joint parameters: s{i}_<name> per series, the shared ones tied to
    a global <name> started at the stderr-weighted mean of the separate fits."""
    params = lmfit.Parameters()
    for name in share:
        vals, wts = [], []
        for r in separate:
            p = r.params[name]
            src = r.free_fit or r
            v = p.value if p.value is not None else src.params[name].value
            if v is None:
                continue
            vals.append(v)
            wts.append(1.0 / p.stderr**2 if p.stderr else 1.0)
        start = float(np.average(vals, weights=wts)) if vals else 0.0
        hint = model.param_hints.get(name, {})
        params.add(name, value=start, min=hint.get("min", -np.inf), max=hint.get("max", np.inf))
    for i, r in enumerate(separate):
        pre = f"s{i}_"
        single = model.make_params()
        src = r.free_fit or r  # the law's own optimum, also when a constant is reported
        constant = r.model == "constant"
        for name in model.param_names:
            v = src.params[name].value
            if v is not None:
                single[name].set(value=v)
        single = _apply_constraints(single, law, None, fix, None)
        if constant:
            warns.append(
                f"{r.label}: the law is not identifiable on this series; it enters the global "
                "fit as a constant (delta_eta = 0)"
            )
            single["delta_eta"].set(value=0.0, vary=False, expr=None)
            for sp in model.shape_params:
                if sp not in share:
                    single[sp].set(vary=False, expr=None)
        for name, p in single.items():
            if name in share:
                params.add(pre + name, expr=name)
            else:
                params.add(pre + name, value=p.value, vary=p.vary, min=p.min, max=p.max)
        for name, expr in (tie or {}).items():
            if not constant or name != "delta_eta":
                params[pre + name].set(expr=_prefix_expr(expr, model.param_names, pre, share))
    return params


def _minimise(model, law, params, data, absolute_sigma, warns):
    """Levenberg-Marquardt on the stacked residuals, then the polishing pass
    of single fits (central differences) when it does not make chi^2 worse."""
    func = model.func

    def residual(p):
        out = []
        for i, (x, y, s) in enumerate(data):
            vals = {n: p[f"s{i}_{n}"].value for n in model.param_names}
            r = y - func(x, **vals)
            out.append(r if s is None else r / s)
        return np.concatenate(out)

    try:
        with np.errstate(all="ignore"), _warnings.catch_warnings():
            _warnings.simplefilter("ignore", RuntimeWarning)
            mini = lmfit.Minimizer(residual, params, scale_covar=not absolute_sigma, max_nfev=MAX_NFEV)
            res = mini.minimize(method="leastsq", **FIT_KWS)
    except ValueError as exc:
        raise FitError(f"global fit of law '{law}': the model produced NaN/inf ({exc})") from None
    if res.success:
        try:
            with np.errstate(all="ignore"), _warnings.catch_warnings():
                _warnings.simplefilter("ignore", RuntimeWarning)
                pol = lmfit.Minimizer(residual, res.params, scale_covar=not absolute_sigma,
                                      max_nfev=MAX_NFEV).minimize(method="least_squares", **POLISH_KWS)
            if pol.success and np.isfinite(pol.chisqr) and pol.chisqr <= res.chisqr:
                pol.nfev += res.nfev
                res = pol
        except ValueError:
            pass  # the polish wandered into NaN; keep the LM optimum
    if not res.success:
        warns.append(f"the global fit did not converge: {res.message}")
    if not res.errorbars:
        warns.append("global fit: the covariance could not be estimated; stderr not reported")
    return res


def _shared_against_separate(res, separate, share):
    """The F-test and AIC/BIC of the shared fit against the separate fits,
    with a one-line verdict."""
    ndata = int(res.ndata)
    chi_s, k_s = float(res.chisqr), int(res.nvarys)
    chi_p = float(sum(r.chisqr for r in separate))
    k_p = int(sum(r.nvarys for r in separate))
    F, p = f_test(chi_s, k_s, chi_p, k_p, ndata)
    aic_s, bic_s = _aic_bic(chi_s, ndata, k_s)
    aic_p, bic_p = _aic_bic(chi_p, ndata, k_p)
    daic = finite_or_none(aic_s - aic_p)
    names = ", ".join(share)
    if p is None:
        rejected = None
        verdict = f"cannot test shared {names}: no degrees of freedom left"
    elif p < P_IDENTIFIABLE:
        rejected = True
        verdict = (
            f"shared {names} REJECTED: the series need different values "
            f"(F-test p = {p:.3g} < {P_IDENTIFIABLE}"
            + (f"; dAIC = {daic:+.1f} favours separate" if daic is not None and daic > 0 else
               f"; dAIC = {daic:+.1f}" if daic is not None else "")
            + ")"
        )
    else:
        rejected = False
        verdict = (
            f"shared {names} is consistent with the data: one common value is not rejected "
            f"(F-test p = {p:.3g} >= {P_IDENTIFIABLE}"
            + (f"; dAIC = {daic:+.1f} favours shared" if daic is not None and daic < 0 else
               f"; dAIC = {daic:+.1f}" if daic is not None else "")
            + ")"
        )
    return {
        "chisqr_shared": chi_s,
        "nvarys_shared": k_s,
        "chisqr_separate": chi_p,
        "nvarys_separate": k_p,
        "ndata": ndata,
        "F": finite_or_none(F),
        "p_value": p,
        "aic_shared": finite_or_none(aic_s),
        "aic_separate": finite_or_none(aic_p),
        "delta_aic": daic,
        "bic_shared": finite_or_none(bic_s),
        "bic_separate": finite_or_none(bic_p),
        "delta_bic": finite_or_none(bic_s - bic_p),
        "shared_rejected": rejected,
        "verdict": verdict,
    }


def _pr(p, name):
    return ParamReport(
        name=name,
        value=finite_or_none(p.value),
        stderr=finite_or_none(p.stderr) if (p.vary or p.expr) else None,
        fixed=not p.vary and not p.expr,
        expr=p.expr,
    )


def _prefix_expr(expr, names, pre, share):
    """Rewrite a tie expression on one series' names to the prefixed names."""
    import re

    def sub(m):
        w = m.group(0)
        if w in names and w not in share:
            return pre + w
        return w

    return re.sub(r"[A-Za-z_][A-Za-z_0-9]*", sub, expr)
