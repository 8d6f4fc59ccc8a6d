"""Fit results: what a fit found, in a form that prints, serialises and plots.

JSON never holds NaN or inf: a number that could not be estimated is
``null`` and the reason is in ``warnings``.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def finite_or_none(v: Any) -> float | None:
    """A plain float, or None when v is None, NaN or infinite (or not a number)."""
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def clean(obj: Any) -> Any:
    """Recursively convert numpy scalars/arrays to JSON-safe Python values."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [clean(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return finite_or_none(obj)
    return obj


def fmt(v: float | None, stderr: float | None = None) -> str:
    """'0.5923 ± 0.0011' with digits chosen from the stderr."""
    if v is None:
        return "—"
    if stderr is None or not stderr > 0:
        return f"{v:.6g}"
    digits = max(0, 1 - int(math.floor(math.log10(stderr))))
    if abs(v) >= 1e6 or (abs(v) < 1e-4 and v != 0) or digits > 10:
        return f"{v:.4e} ± {stderr:.2e}"
    return f"{v:.{digits}f} ± {stderr:.{digits}f}"


@dataclass
class ParamReport:
    """One parameter of a fit.

    ``value``/``stderr`` are floats or None (None: not estimated or not
    meaningful, the reason is in the report's warnings).  ``fixed``: held at
    its value by the user; ``expr``: tied to an expression; ``at_bound``: the
    optimum sits on a bound, so its stderr is not meaningful.
    """

    name: str
    value: float | None
    stderr: float | None = None
    fixed: bool = False
    expr: str | None = None
    at_bound: bool = False
    init: float | None = None
    min: float | None = None
    max: float | None = None

    @property
    def tied(self) -> bool:
        """Whether the parameter is tied to an expression of the others."""
        return self.expr is not None

    def __getitem__(self, key: str) -> Any:  # report.params["tau"]["value"] works too
        if key == "tied":
            return self.tied
        return getattr(self, key)

    def to_dict(self) -> dict[str, Any]:
        return clean(
            {
                "value": self.value,
                "stderr": self.stderr,
                "fixed": self.fixed,
                "tied": self.expr,
                "at_bound": self.at_bound,
                "init": self.init,
            }
        )


@dataclass
class FitReport:
    """Everything needed to judge one fit of one law to one series.

    Attributes
    ----------
    law : str
        Name of the law fitted ("mehta", "kww", "nowak" or a model name).
    model : str
        The model actually reported: the law's name, or "constant" when the
        law is not identifiable (then ``eta_inf`` is the weighted mean).
    params : dict[str, ParamReport]
    correl : dict[str, dict[str, float]]
        Correlation coefficients between varied parameters (|r| >= 0.1 kept).
    chisqr, redchi, aic, bic : float | None
        lmfit's definitions (aic = N ln(chisqr/N) + 2 k).
    ndata, nvarys : int
    identifiable : bool
    warnings : list[str]
        Trouble: not identifiable, at a bound, no covariance, no convergence.
    notes : list[str]
        Cautions that do not invalidate the fit: parameters correlated
        beyond |r| = 0.99 (linear stderr may understate the uncertainty),
        a series shorter than tau (eta_inf extrapolated).
    ci : dict | None
        lmfit conf_interval: {name: {"-2s": v, "-1s": v, "best": v, "+1s": v, "+2s": v}}.
    free_fit : FitReport | None
        For an unidentifiable fit: the law's own (meaningless) optimum, kept
        for inspection only.
    result : lmfit.model.ModelResult | None
        lmfit's own result of the fit (``result.params``, ``result.covar``,
        ``result.fit_report()``, ``result.plot()``, ``result.conf_interval()``);
        for the constant model, the result of the law's free fit.
    """

    law: str
    model: str
    params: dict[str, ParamReport]
    formula: str = ""
    correl: dict[str, dict[str, float]] = field(default_factory=dict)
    chisqr: float | None = None
    redchi: float | None = None
    aic: float | None = None
    bic: float | None = None
    ndata: int = 0
    nvarys: int = 0
    identifiable: bool = True
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    ci: dict[str, dict[str, float | None]] | None = None
    success: bool = True
    message: str = ""
    nfev: int = 0
    weighted: bool = False
    absolute_sigma: bool = False
    constant_test: dict[str, float | None] = field(default_factory=dict)
    free_fit: "FitReport | None" = None
    label: str | None = None
    _func: Callable[..., Any] | None = None  # callable(n, **values) giving the reported model
    result: Any = field(default=None, repr=False, compare=False)  # lmfit ModelResult | None

    @property
    def _result(self) -> Any:  # the name the fitting core sets
        return self.result

    @_result.setter
    def _result(self, value: Any) -> None:
        self.result = value

    @property
    def values(self) -> dict[str, float | None]:
        """Parameter name -> value (None where not estimated)."""
        return {k: p.value for k, p in self.params.items()}

    def eval(self, x: ArrayLike) -> np.ndarray:
        """The reported model at x (the constant model when not identifiable)."""
        x = np.asarray(x, dtype=float)
        if self.model == "constant":
            return np.full_like(x, self.params["eta_inf"].value, dtype=float)
        if self._func is None:
            raise TypeError(f"FitReport of law '{self.law}' has no model function (_func) to evaluate")
        return np.asarray(self._func(x, **self.values), dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """The DESIGN.md Fit JSON object (extended)."""
        d: dict[str, Any] = {
            "law": self.law,
            "model": self.model,
            "formula": self.formula,
            "params": {k: p.to_dict() for k, p in self.params.items()},
            "redchi": self.redchi,
            "chisqr": self.chisqr,
            "aic": self.aic,
            "bic": self.bic,
            "ndata": self.ndata,
            "nvarys": self.nvarys,
            "identifiable": self.identifiable,
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "success": self.success,
            "message": self.message,
            "nfev": self.nfev,
            "weighted": self.weighted,
            "absolute_sigma": self.absolute_sigma,
            "correl": self.correl,
            "constant_test": self.constant_test,
            "ci": self.ci,
        }
        if self.label is not None:
            d["label"] = self.label
        if self.free_fit is not None:
            d["free_fit"] = self.free_fit.to_dict()
        return clean(d)

    def table(self) -> str:
        """Readable text: parameters ± stderr, fit statistics, warnings."""
        head = f"{self.label}: " if self.label else ""
        lines = [f"{head}law {self.law}: {self.formula}"]
        if self.model == "constant":
            lines.append("  reported model: constant (eta = eta_inf); the law is not identifiable")
        lines.append(f"  {'parameter':<10} {'value ± stderr':<28} note")
        for name, p in self.params.items():
            note = []
            if p.fixed:
                note.append("fixed")
            if p.expr:
                note.append(f"tied: {p.expr}")
            if p.at_bound:
                note.append("AT BOUND")
            if p.value is None:
                note.append("not identifiable")
            lines.append(f"  {name:<10} {fmt(p.value, p.stderr):<28} {', '.join(note)}")
        if self.ci:
            lines.append("  confidence intervals (lmfit conf_interval):")
            for name, c in self.ci.items():
                lines.append(
                    f"    {name:<10} 1σ [{_g(c.get('-1s'))}, {_g(c.get('+1s'))}]  "
                    f"2σ [{_g(c.get('-2s'))}, {_g(c.get('+2s'))}]"
                )
        lines.append(
            f"  N = {self.ndata}, varied = {self.nvarys}, chi2 = {_g(self.chisqr)}, "
            f"redchi = {_g(self.redchi)}, AIC = {_g(self.aic, '.2f')}, BIC = {_g(self.bic, '.2f')}"
        )
        lines.append(f"  identifiable: {'yes' if self.identifiable else 'NO'}")
        for w in self.warnings:
            lines.append(f"  warning: {w}")
        for w in self.notes:
            lines.append(f"  note: {w}")
        return "\n".join(lines)


def _g(v: float | None, spec: str = ".4g") -> str:
    return "—" if v is None else format(v, spec)
