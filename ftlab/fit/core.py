"""Single-series fits: any lmfit model (``fit_model``) and the compaction
laws with fixes, ties and the identifiability rule (``fit_law``).

Identifiability rule (documented in docs/fit.md)
------------------------------------------------
A law is *not identifiable* on a series when the data show no change that
the noise cannot explain, i.e. when either

an F-test of the law against the constant model eta(n) = eta_inf (nested:
delta_eta = 0) does not reject the constant, p >= 0.05.  Then tau (and beta,
B) mean nothing; the report says so in a warning naming them and reports
the constant model, eta_inf = the weighted mean of y (``model ==
"constant"``; the law's own optimum stays in ``free_fit``).

(|delta_eta| < 2 stderr was considered and rejected as the rule: with
degenerate shape parameters, e.g. Nowak's B and tau on exponential data, the
stderr of delta_eta blows up although the curve is clearly not flat.)

When the law does beat the constant but a varied shape parameter has no
stderr or a stderr larger than its value, ``identifiable`` is also False
(warning naming it) while the law's curve is still reported.
"""
from __future__ import annotations

import ast
import math
import warnings as _warnings
from collections.abc import Collection, Iterable, Mapping

import numpy as np
import lmfit
from numpy.typing import ArrayLike
from scipy import stats

from ftlab.errors import FitError, InputError
from ftlab.fit.laws import LAWS
from ftlab.fit.report import FitReport, ParamReport, finite_or_none

#: p-value of the F-test (law vs constant) at or above which the law is
#: declared not identifiable
P_IDENTIFIABLE = 0.05
#: least-squares tolerances (tight: NIST certified values to >= 6 digits)
FIT_KWS = {"xtol": 1e-12, "ftol": 1e-12, "gtol": 1e-12}
MAX_NFEV = 20000
#: |correlation| at or above which a note is added
CORREL_NOTE = 0.99
#: polishing pass (scipy least_squares, central-difference Jacobian)
POLISH_KWS = {"xtol": 1e-15, "ftol": 1e-15, "gtol": 1e-15, "jac": "3-point"}


#: the magnitudes a series may hold (nonzero |value|): the fit squares
#: residuals/sigma and sums them, which overflows (or underflows to a
#: singular system) far outside this window
MAGNITUDE = (1e-100, 1e100)


def _check_magnitude(a: np.ndarray, source: str, name: str) -> None:
    lo, hi = MAGNITUDE
    m = np.abs(a)
    bad = np.flatnonzero((m > hi) | ((m < lo) & (m > 0)))
    if bad.size:
        raise InputError(f"{source}: {name} = {a[bad[0]]:g} at index {bad[0]} is outside the "
                         f"magnitudes {lo:g} to {hi:g} that a fit's sums of squares can hold; "
                         "rescale the column to units near 1")


def _as_series(v: ArrayLike, source: str, name: str) -> np.ndarray:
    """One column of a series as a finite 1-D float64 array, or InputError."""
    if v is None:
        raise InputError(f"{source}: {name} is missing (None); expected a 1-D array of numbers")
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{source}: {name} is not numeric") from None
    if a.ndim != 1:
        raise InputError(f"{source}: {name} must be one-dimensional, got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputError(
            f"{source}: {name} has a non-finite value ({a[bad[0]]}) at index {bad[0]}"
        )
    _check_magnitude(a, source, name)
    return a


def validate(
    x: ArrayLike,
    y: ArrayLike,
    sigma: ArrayLike | float | None = None,
    source: str = "data",
    x_name: str = "x",
    y_name: str = "y",
    sigma_name: str = "sigma",
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Check and convert one series; raise InputError naming what is wrong.

    Returns float64 arrays (x, y, sigma or None).
    """
    if sigma is not None and np.ndim(sigma) == 0 and np.ndim(y) == 1:
        sigma = np.full(np.shape(y), sigma, dtype=float)  # one sigma for every point
    xa = _as_series(x, source, x_name)
    ya = _as_series(y, source, y_name)
    sa = None if sigma is None else _as_series(sigma, source, sigma_name)
    if xa.shape != ya.shape or (sa is not None and sa.shape != ya.shape):
        shapes = f"{x_name} {xa.shape}, {y_name} {ya.shape}" + (
            f", {sigma_name} {sa.shape}" if sa is not None else ""
        )
        raise InputError(f"{source}: arrays must have the same length; got {shapes}")
    if ya.size < 2:
        raise InputError(f"{source}: {ya.size} point(s); a fit needs more points than parameters")
    if sa is not None:
        bad = np.flatnonzero(sa <= 0)
        if bad.size:
            raise InputError(
                f"{source}: {sigma_name} must be > 0, got {sa[bad[0]]} at index {bad[0]}"
            )
    if np.ptp(ya) == 0:
        raise InputError(f"{source}: {y_name} is constant ({ya[0]!r} everywhere): nothing to fit")
    if np.ptp(xa) == 0:
        raise InputError(f"{source}: {x_name} is constant ({xa[0]!r} everywhere): nothing to fit")
    return xa, ya, sa


def _constant_fit(y, sigma, absolute_sigma):
    """Weighted mean (the constant model): value, stderr, chisqr."""
    w2 = np.ones_like(y) if sigma is None else 1.0 / sigma**2
    mean = float((w2 * y).sum() / w2.sum())
    chisqr = float((w2 * (y - mean) ** 2).sum())
    var = 1.0 / w2.sum()
    if not absolute_sigma:
        var *= chisqr / (y.size - 1) if y.size > 1 else math.nan
    return mean, math.sqrt(var) if var >= 0 else math.nan, chisqr


def _aic_bic(chisqr, n, k):
    # lmfit's definitions: N ln(chi2/N) + 2k, N ln(chi2/N) + ln(N) k
    if chisqr <= 0:
        return -math.inf, -math.inf
    t = n * math.log(chisqr / n)
    return t + 2 * k, t + math.log(n) * k


def f_test(
    chi2_small: float, k_small: int, chi2_big: float, k_big: int, n: int
) -> tuple[float, float] | tuple[None, None]:
    """F-test of nested least-squares models (small nested in big).

    F = ((chi2_small - chi2_big)/(k_big - k_small)) / (chi2_big/(n - k_big));
    returns (F, p) with p = P(F' > F), or (None, None) when undefined.
    """
    dk = k_big - k_small
    dof = n - k_big
    if dk <= 0 or dof <= 0:
        return None, None
    if chi2_big <= 0:
        return math.inf, 0.0
    F = max(chi2_small - chi2_big, 0.0) / dk / (chi2_big / dof)
    return float(F), float(stats.f.sf(F, dk, dof))


def _at_bound(par, scale):
    tol = 1e-6 * scale
    lo = par.min is not None and np.isfinite(par.min) and abs(par.value - par.min) <= tol
    hi = par.max is not None and np.isfinite(par.max) and abs(par.value - par.max) <= tol
    return bool(lo or hi)


def fit_model(
    model: lmfit.Model,
    x: ArrayLike,
    y: ArrayLike,
    sigma: ArrayLike | None = None,
    params: lmfit.Parameters | None = None,
    absolute_sigma: bool = False,
    scales: Mapping[str, float] | None = None,
    law_name: str | None = None,
    formula: str = "",
    polish: bool = True,
) -> FitReport:
    """Fit any lmfit Model to one series and report it honestly.

    Parameters
    ----------
    model : lmfit.Model
        One independent variable (its first ``independent_vars`` entry).
    x, y : array_like, shape (N,)
    sigma : array_like, shape (N,), optional
        One-sigma errors of y; weights 1/sigma.
    params : lmfit.Parameters, optional
        Start values (default: ``model.make_params()``).
    absolute_sigma : bool
        If True, sigma are absolute and the covariance is not rescaled by the
        reduced chi-square (lmfit ``scale_covar=False``).
    scales : dict, optional
        Typical magnitude of each parameter, for the "at a bound" test.
    polish : bool
        After Levenberg-Marquardt (lmfit ``leastsq``), refine with a
        trust-region pass (``least_squares``, central differences), kept
        only if it does not raise chi-square.

    Returns
    -------
    FitReport
        ``success`` False and a warning when the optimiser did not converge;
        stderr None (with a warning) where the covariance could not be
        estimated; ``at_bound`` flags.

    Raises
    ------
    FitError
        When the model produced NaN/inf during the fit.
    """
    xname = model.independent_vars[0]
    if params is None:
        params = model.make_params()
    weights = None if sigma is None else 1.0 / np.asarray(sigma, float)
    starts = {k: p.value for k, p in params.items()}
    try:
        with np.errstate(all="ignore"), _warnings.catch_warnings():
            _warnings.simplefilter("ignore", RuntimeWarning)
            common = dict(weights=weights, scale_covar=not absolute_sigma, max_nfev=MAX_NFEV)
            res = model.fit(y, params, method="leastsq", fit_kws=FIT_KWS, **common, **{xname: x})
    except ValueError as exc:
        # lmfit raises ValueError when the model gives NaN (nan_policy='raise')
        raise FitError(
            f"{law_name or model.name}: the model produced NaN/inf during the fit ({exc}); "
            "try other start values or bounds"
        ) from None
    if polish and res.success:
        # Levenberg-Marquardt with forward differences stops ~1e-6 short on
        # flat minima (BoxBOD); a trust-region pass with central differences
        # from its optimum reaches ~1e-9.  Kept only if it is no worse.
        try:
            with np.errstate(all="ignore"), _warnings.catch_warnings():
                _warnings.simplefilter("ignore", RuntimeWarning)
                pol = model.fit(y, res.params, method="least_squares", fit_kws=POLISH_KWS,
                                **common, **{xname: x})
        except ValueError:
            pol = None  # the polish wandered into NaN; keep the LM optimum
        if pol is not None and pol.success and np.isfinite(pol.chisqr) and pol.chisqr <= res.chisqr:
            pol.nfev += res.nfev
            res = pol
    rep = _report_from_result(res, model, x, y, sigma, absolute_sigma, scales, law_name, formula)
    for k, pr in rep.params.items():
        if pr.init is not None:
            pr.init = finite_or_none(starts.get(k))
    return rep


def _report_from_result(res, model, x, y, sigma, absolute_sigma, scales, law_name, formula):
    scales = scales or {}
    warns = []
    pars = {}
    for name, par in res.params.items():
        scale = scales.get(name, max(abs(par.value), 1.0))
        ab = par.vary and _at_bound(par, scale)
        stderr = finite_or_none(par.stderr) if (par.vary or par.expr) else None
        value = finite_or_none(par.value)
        if value is None:
            warns.append(f"{name}: the optimum is not finite ({par.value}); the fit diverged")
        pars[name] = ParamReport(
            name=name,
            value=value,
            stderr=None if ab else stderr,
            fixed=not par.vary and not par.expr,
            expr=par.expr,
            at_bound=ab,
            init=finite_or_none(par.init_value) if par.vary else None,
            min=finite_or_none(par.min),
            max=finite_or_none(par.max),
        )
        if ab:
            warns.append(
                f"{name}: stuck at a bound ({par.value:.6g}); its stderr is not meaningful"
            )
    varied = [n for n, p in res.params.items() if p.vary]
    if not res.success:
        warns.append(f"the optimiser did not converge: {res.message}")
    if not res.errorbars:
        missing = [n for n in varied if pars[n].stderr is None and not pars[n].at_bound]
        warns.append(
            "the covariance could not be estimated (singular or ill-conditioned Jacobian)"
            + (f"; stderr of {', '.join(missing)} not reported" if missing else "")
        )
    else:
        for n in varied:
            p = pars[n]
            if p.stderr is None and not p.at_bound:
                warns.append(f"{n}: stderr could not be estimated")
            elif p.stderr is not None and p.value not in (None, 0.0) and p.stderr > 1e3 * abs(
                p.value
            ):
                warns.append(
                    f"{n}: stderr ({p.stderr:.3g}) is > 1000x its value ({p.value:.3g}): "
                    "not determined by these data"
                )
    correl = {}
    for n in varied:
        c = res.params[n].correl or {}
        row = {k: float(v) for k, v in c.items() if math.isfinite(v) and abs(v) >= 0.1}
        if row:
            correl[n] = row
    notes = []
    pairs = []
    for a, row in correl.items():
        for b, r in row.items():
            if abs(r) >= CORREL_NOTE and varied.index(a) < varied.index(b):
                pairs.append(f"{a}-{b} {r:+.3f}")
    if pairs:
        notes.append(
            f"strongly correlated (|r| >= {CORREL_NOTE}): {', '.join(pairs)}; the linear stderr can "
            "understate the uncertainty, profile intervals (--conf) are safer"
        )
    chisqr = float(res.chisqr)
    if not math.isfinite(chisqr):
        raise FitError(f"{law_name or model.name}: chi-square is not finite after the fit")
    rep = FitReport(
        law=law_name or model.name,
        model=law_name or model.name,
        params=pars,
        formula=formula,
        correl=correl,
        chisqr=chisqr,
        redchi=finite_or_none(res.redchi),
        aic=finite_or_none(res.aic),
        bic=finite_or_none(res.bic),
        ndata=int(res.ndata),
        nvarys=int(res.nvarys),
        warnings=warns,
        notes=notes,
        success=bool(res.success),
        message=str(res.message),
        nfev=int(res.nfev),
        weighted=sigma is not None,
        absolute_sigma=bool(absolute_sigma),
        _func=_model_func(model),
    )
    rep._result = res  # lmfit ModelResult, for conf_interval and experts
    # constant-model comparison: does the model explain more than noise?
    cval, cerr, cchi = _constant_fit(y, sigma, absolute_sigma)
    F, p = f_test(cchi, 1, chisqr, rep.nvarys, rep.ndata)
    caic, cbic = _aic_bic(cchi, rep.ndata, 1)
    rep.constant_test = {
        "eta_const": cval,
        "eta_const_stderr": cerr,
        "chisqr_const": cchi,
        "F": F,
        "p_value": p,
        "delta_aic": None if rep.aic is None else caic - rep.aic,
    }
    return rep


def _model_func(model):
    xname = model.independent_vars[0]

    def f(x, **values):
        with np.errstate(all="ignore"):
            return model.eval(**{xname: x}, **values)

    return f


#: names a tie expression may call (besides the law's parameters)
_EXPR_FUNCS = frozenset(
    "exp log log10 sqrt abs sin cos tan arcsin arccos arctan sinh cosh tanh "
    "minimum maximum".split()
)
_EXPR_CONSTS = frozenset({"pi", "e"})


#: bounds on a tie expression: characters and nesting depth (a real tie is
#: a few parameters and numbers; these keep the parser and evaluator bounded)
MAX_EXPR_CHARS = 500
MAX_EXPR_DEPTH = 30


def check_expression(expr: str, names: Collection[str], what: str) -> ast.Expression:
    """Refuse anything in a tie expression but arithmetic on parameter names,
    numbers and a few math functions, before lmfit's asteval evaluates it.
    Returns the parsed tree (for :func:`expression_value`)."""
    if len(expr) > MAX_EXPR_CHARS:
        raise InputError(f"{what[:60]}...: the expression has {len(expr)} characters; at most "
                         f"{MAX_EXPR_CHARS} are accepted")
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError) as exc:
        msg = getattr(exc, "msg", None) or "nested too deeply"
        raise InputError(f"{what}: not a valid expression ({msg})") from None
    if _depth(tree.body) > MAX_EXPR_DEPTH:
        raise InputError(f"{what}: nested more than {MAX_EXPR_DEPTH} levels deep; simplify it")
    ok_nodes = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Load,
                ast.Call, ast.operator, ast.unaryop)
    for node in ast.walk(tree):
        if not isinstance(node, ok_nodes):
            raise InputError(f"{what}: '{type(node).__name__}' is not allowed; use arithmetic "
                             f"on {', '.join(names)}, numbers and {', '.join(sorted(_EXPR_FUNCS))}")
        if isinstance(node, ast.Constant) and not isinstance(node.value, (int, float)):
            raise InputError(f"{what}: only numbers may appear as constants, got {node.value!r}")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in _EXPR_FUNCS or node.keywords:
                fn = getattr(node.func, "id", type(node.func).__name__)
                raise InputError(f"{what}: function '{fn}' is not allowed; allowed: "
                                 f"{', '.join(sorted(_EXPR_FUNCS))}")
        if isinstance(node, ast.Name) and node.id not in names and node.id not in _EXPR_FUNCS \
                and node.id not in _EXPR_CONSTS:
            raise InputError(f"{what}: unknown name '{node.id}'; the parameters are {', '.join(names)}")
    return tree


def _depth(node, level=1):
    """Nesting depth of an expression tree (iterative: no recursion limit)."""
    deepest, todo = level, [(node, level)]
    while todo:
        n, k = todo.pop()
        deepest = max(deepest, k)
        if k <= MAX_EXPR_DEPTH + 1:
            todo.extend((c, k + 1) for c in ast.iter_child_nodes(n))
    return deepest


_FLOAT_FUNCS = {"exp": math.exp, "log": math.log, "log10": math.log10, "sqrt": math.sqrt,
                "abs": abs, "sin": math.sin, "cos": math.cos, "tan": math.tan, "arcsin": math.asin,
                "arccos": math.acos, "arctan": math.atan, "sinh": math.sinh, "cosh": math.cosh,
                "tanh": math.tanh, "minimum": min, "maximum": max}


def expression_value(tree: ast.Expression, values: Mapping[str, float], what: str) -> float:
    """The value of a checked tie expression (``check_expression``) in
    Python floats, at the parameter ``values`` ({name: float}).

    Every number is taken as a float, so ``2**10000`` overflows at once
    instead of building a 10000-bit integer; an overflow or a value outside
    a function's domain raises InputError naming the expression.
    """
    import operator as op

    bin_ops = {ast.Add: op.add, ast.Sub: op.sub, ast.Mult: op.mul, ast.Div: op.truediv,
               ast.Pow: op.pow, ast.Mod: op.mod, ast.FloorDiv: op.floordiv}
    un_ops = {ast.USub: op.neg, ast.UAdd: op.pos}
    consts = {"pi": math.pi, "e": math.e}

    def ev(n):
        if isinstance(n, ast.Constant):
            return float(n.value)
        if isinstance(n, ast.Name):
            return float(values[n.id]) if n.id in values else consts[n.id]
        if isinstance(n, ast.BinOp) and type(n.op) in bin_ops:
            return bin_ops[type(n.op)](ev(n.left), ev(n.right))
        if isinstance(n, ast.UnaryOp) and type(n.op) in un_ops:
            return un_ops[type(n.op)](ev(n.operand))
        if isinstance(n, ast.Call):
            return _FLOAT_FUNCS[n.func.id](*[ev(a) for a in n.args])
        raise InputError(f"{what}: '{type(n).__name__}' is not allowed in a tie expression")

    try:
        v = ev(tree.body)
    except OverflowError:
        raise InputError(f"{what}: overflows (exceeds 1.8e308) at the start values; "
                         "use a smaller exponent or constant") from None
    except (ZeroDivisionError, ValueError, TypeError) as exc:
        raise InputError(f"{what}: cannot be evaluated at the start values ({exc})") from None
    if isinstance(v, complex) or not math.isfinite(v):
        raise InputError(f"{what}: evaluates to {v} at the start values")
    return v


def _apply_constraints(params, law, init, fix, tie):
    names = list(params)
    for kind, d in (("init", init), ("fix", fix), ("tie", tie)):
        for k in (d or {}):
            if k not in params:
                raise InputError(
                    f"--{kind} {k}: law '{law}' has no parameter '{k}'; "
                    f"its parameters are {', '.join(names)}"
                )
    both = set(fix or {}) & set(tie or {})
    if both:
        raise InputError(f"parameter {sorted(both)[0]} is both fixed and tied; choose one")
    for k, v in (init or {}).items():
        params[k].set(value=_as_float(v, f"--init {k}"))
    for k, v in (fix or {}).items():
        params[k].set(value=_as_float(v, f"--fix {k}"), vary=False)
    for k, expr in (tie or {}).items():
        if not isinstance(expr, str) or not expr.strip():
            raise InputError(f"--tie {k}=EXPR: the expression is empty")
        tree = check_expression(expr, [n for n in names if n != k], f"--tie {k}={expr}")
        expression_value(tree, {n: params[n].value for n in names if n != k}, f"--tie {k}={expr}")
        try:
            with np.errstate(all="ignore"), _warnings.catch_warnings():
                _warnings.simplefilter("ignore", RuntimeWarning)
                params[k].set(expr=expr)
                params.update_constraints()
                val = params[k].value
        except (NameError, SyntaxError, ValueError, TypeError, KeyError, ZeroDivisionError) as exc:
            raise InputError(
                f"--tie {k}={expr}: not a valid expression of the parameters "
                f"{', '.join(n for n in names if n != k)} ({type(exc).__name__}: {exc})"
            ) from None
        if not np.isfinite(val):
            raise InputError(f"--tie {k}={expr}: evaluates to {val} at the start values")
    # lmfit records asteval errors instead of raising; surface them
    errs = getattr(params._asteval, "error", None)
    if errs:
        msg = errs[0].get_error() if hasattr(errs[0], "get_error") else errs[0]
        raise InputError(f"--tie: expression error: {msg}")
    return params


def _as_float(v, what):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{what}={v!r}: expected a number") from None
    if not math.isfinite(f):
        raise InputError(f"{what}={v!r}: expected a finite number")
    return f


def fit_law(
    x: ArrayLike,
    y: ArrayLike,
    sigma: ArrayLike | float | None = None,
    law: str = "mehta",
    fix: Mapping[str, float] | None = None,
    tie: Mapping[str, str] | None = None,
    conf_interval: bool = False,
    init: Mapping[str, float] | None = None,
    absolute_sigma: bool = False,
    label: str | None = None,
) -> FitReport:
    """Fit a compaction law to one series eta(n).

    Parameters
    ----------
    x : array_like, shape (N,)
        Cycle numbers n (any unit; tau comes out in the same unit).
    y : array_like, shape (N,)
        eta(n) (or any response).
    sigma : array_like, shape (N,), or float, optional
        One-sigma errors of y (> 0); weights 1/sigma.
    law : {"mehta", "kww", "nowak"}
        See :mod:`ftlab.fit.laws` for the formulas.
    fix : dict, optional
        {param: value} held fixed.
    tie : dict, optional
        {param: expression} evaluated by lmfit's restricted evaluator
        (asteval), e.g. {"delta_eta": "eta_inf"} for y = b1 (1 - exp(-n/tau)).
    conf_interval : bool
        Also compute lmfit's profile-likelihood confidence intervals (1 and 2 sigma).
    init : dict, optional
        Start values overriding the automatic guess.
    absolute_sigma : bool
        Treat sigma as absolute (covariance not rescaled by redchi).

    Returns
    -------
    FitReport
        With ``identifiable`` False (and the constant model reported) when
        delta_eta is within noise of zero; see the module docstring.
    """
    if law not in LAWS:
        raise InputError(f"unknown law '{law}'; choose one of {', '.join(LAWS)}")
    model = LAWS[law]
    x, y, sigma = validate(x, y, sigma, source=label or "data")
    if model.needs_nonnegative_x and x.min() < 0:
        i = int(np.argmin(x))
        raise InputError(
            f"{label or 'data'}: law '{law}' needs n >= 0; got {x[i]} at index {i}"
        )
    params = model.guess(y, n=x, sigma=sigma)
    params = _apply_constraints(params, law, init, fix, tie)
    nvary = sum(1 for p in params.values() if p.vary)
    if y.size <= nvary:
        raise InputError(
            f"{label or 'data'}: {y.size} points for {nvary} free parameters of law '{law}'; "
            f"need at least {nvary + 1}"
        )
    scales = model.scales(x, y)
    rep = fit_model(
        model, x, y, sigma, params, absolute_sigma, scales, law_name=law, formula=model.formula
    )
    # A constrained fit started from the free guess may stop in a poorer
    # valley; restart from the best of a few tau values if that helps.
    if (fix or tie) and not init and "tau" in params and params["tau"].vary:
        rep = _restart_tau(rep, model, x, y, sigma, params, absolute_sigma, scales, law)
    rep.label = label
    tau = rep.params.get("tau")
    if tau is not None and tau.value and x.min() > 20 * tau.value and "delta_eta" in rep.params:
        rep.warnings.append(
            f"delta_eta is eta_inf - eta(n = 0), and n = 0 lies {x.min() / tau.value:.0f} tau before "
            "the first point, so it is extrapolated far; subtract the first n from the x column "
            "for a meaningful amplitude"
        )
    if sigma is not None and sigma.max() > 100 * sigma.min():
        i = int(np.argmin(sigma))
        rep.notes.append(
            f"sigma spans a factor {sigma.max() / sigma.min():.3g} (smallest {sigma[i]:.3g} at index {i}, "
            f"n = {x[i]:g}): the fit is pinned to the few points with the smallest sigma"
        )
    if law in ("mehta", "kww") and tau is not None and tau.value and not tau.fixed and np.ptp(x) < tau.value:
        rep.notes.append(
            f"the series spans {np.ptp(x) / tau.value:.2g} tau only: eta_inf is an extrapolation "
            "beyond the data"
        )
    rep = _judge_identifiability(rep, model, y, sigma, absolute_sigma)
    if conf_interval:
        _add_ci(rep)
    return rep


def _restart_tau(rep, model, x, y, sigma, params, absolute_sigma, scales, law):
    best = rep
    tau0 = params["tau"].value
    for factor in (0.1, 0.3, 3.0, 10.0):
        p = params.copy()
        p["tau"].set(value=tau0 * factor)
        try:
            r = fit_model(model, x, y, sigma, p, absolute_sigma, scales, law, model.formula)
        except FitError:
            continue
        if r.success and r.chisqr < best.chisqr * (1 - 1e-9):
            best = r
    return best


def _judge_identifiability(rep, model, y, sigma, absolute_sigma):
    ct = rep.constant_test
    shape = [p for p in getattr(model, "shape_params", ()) if p in rep.params]
    if not shape:
        return rep
    reasons = []
    p = ct.get("p_value")
    if p is not None and p >= P_IDENTIFIABLE:
        reasons.append(f"the F-test against a constant gives p = {p:.3g} >= {P_IDENTIFIABLE}")
    d = rep.params.get("delta_eta")
    if reasons and d is not None and not d.fixed and d.value is not None and d.stderr is not None:
        reasons.append(f"delta_eta = {d.value:.3g} ± {d.stderr:.3g}")
    if not reasons:
        # the law beats a constant, but are its shape parameters determined?
        vague = []
        for name in shape:
            q = rep.params[name]
            if q.fixed or q.expr:
                continue
            if q.value is None or q.stderr is None or q.stderr > abs(q.value):
                vague.append(name)
        if vague:
            rep.identifiable = False
            rep.warnings = [w for w in rep.warnings
                            if not any(w.startswith(f"{v}: stderr (") for v in vague)]
            rep.warnings.insert(
                0,
                f"{', '.join(vague)}: not identifiable: stderr missing or larger than the value "
                "(parameters degenerate on these data); the curve is usable, these numbers are not",
            )
        return rep
    free = rep
    free.warnings = list(free.warnings)
    mean, err = ct["eta_const"], ct["eta_const_stderr"]
    pars = {}
    for name, pr in rep.params.items():
        if name == "eta_inf":
            pars[name] = ParamReport(name, finite_or_none(mean), finite_or_none(err))
        elif name == "delta_eta":
            pars[name] = ParamReport(name, 0.0, None, fixed=True)
        else:
            pars[name] = ParamReport(name, None, None)
    names = ", ".join(shape)
    warn = (
        f"{names}: cannot be determined: delta_eta is within noise of zero ("
        + "; ".join(reasons)
        + "); reporting the constant model eta_inf = weighted mean "
        f"{mean:.6g}"
    )
    aic, bic = _aic_bic(ct["chisqr_const"], rep.ndata, 1)
    nfree = rep.ndata - 1
    out = FitReport(
        law=rep.law,
        model="constant",
        params=pars,
        formula=rep.formula,
        chisqr=ct["chisqr_const"],
        redchi=finite_or_none(ct["chisqr_const"] / nfree) if nfree > 0 else None,
        aic=finite_or_none(aic),
        bic=finite_or_none(bic),
        ndata=rep.ndata,
        nvarys=1,
        identifiable=False,
        warnings=[warn] + [w for w in rep.warnings],
        success=rep.success,
        message=rep.message,
        nfev=rep.nfev,
        weighted=rep.weighted,
        absolute_sigma=rep.absolute_sigma,
        constant_test=ct,
        free_fit=free,
        label=rep.label,
        _func=rep._func,
    )
    out._result = getattr(rep, "_result", None)
    return out


def _add_ci(rep):
    res = getattr(rep, "_result", None)
    if not rep.identifiable or res is None:
        rep.warnings.append("confidence intervals skipped: the law is not identifiable")
        return
    if not res.errorbars:
        rep.warnings.append("confidence intervals skipped: no covariance to start from")
        return
    try:
        with np.errstate(all="ignore"), _warnings.catch_warnings():
            _warnings.simplefilter("ignore")
            # conf_interval re-optimises with leastsq using the fit's keywords;
            # those of the polishing pass (jac=...) are least_squares-only
            res.kws = dict(FIT_KWS)
            ci = res.conf_interval(sigmas=(1, 2))
    except (ValueError, RuntimeError, lmfit.minimizer.MinimizerException, ArithmeticError) as exc:
        rep.warnings.append(f"confidence intervals failed: {type(exc).__name__}: {exc}")
        return
    labels = {-2: "-2s", -1: "-1s", 0: "best", 1: "+1s", 2: "+2s"}
    out = {}
    for name, rows in ci.items():
        d = {}
        for k, (prob, val) in enumerate(rows):
            d[labels[k - len(rows) // 2]] = finite_or_none(val)
        out[name] = d
        if any(v is None for v in d.values()):
            rep.warnings.append(f"{name}: a confidence limit could not be found (unbounded)")
    rep.ci = out


def compare_laws(
    x: ArrayLike,
    y: ArrayLike,
    sigma: ArrayLike | float | None = None,
    laws: Iterable[str] | None = None,
    absolute_sigma: bool = False,
    label: str | None = None,
    fix: Mapping[str, float] | None = None,
    tie: Mapping[str, str] | None = None,
) -> list[FitReport]:
    """Fit several laws to one series and rank them by AIC (ties by BIC).

    Returns
    -------
    list[FitReport]
        Best first.  Each report's ``constant_test`` holds its comparison to
        the constant model; ``aic``/``bic`` are on the same data, so
        differences between reports are meaningful.
    """
    laws = list(laws or LAWS)
    reps = []
    for law in laws:
        f = {k: v for k, v in (fix or {}).items() if k in LAWS[law].param_names}
        t = {k: v for k, v in (tie or {}).items() if k in LAWS[law].param_names}
        reps.append(
            fit_law(x, y, sigma, law=law, fix=f, tie=t, absolute_sigma=absolute_sigma, label=label)
        )
    inf = float("inf")
    reps.sort(key=lambda r: (inf if r.aic is None else r.aic, inf if r.bic is None else r.bic))
    return reps
