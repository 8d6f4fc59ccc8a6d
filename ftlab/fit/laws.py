"""Compaction laws as lmfit models, each with a data-driven ``guess()``.

Every law has the asymptote ``eta_inf`` and the amplitude ``delta_eta``
(eta(0) = eta_inf - delta_eta; delta_eta > 0 is compaction, < 0 decompaction),
so that experiment and simulation tables fit with the same names:

* ``mehta``  (Barker & Mehta 1993):  eta(n) = eta_inf - delta_eta * exp(-n / tau)
* ``kww``    (stretched exponential, Kohlrausch-Williams-Watts):
  eta(n) = eta_inf - delta_eta * exp(-(n / tau)**beta)
* ``nowak``  (Nowak et al., Phys. Rev. E 57, 1971 (1998), inverse logarithm):
  eta(n) = eta_inf - delta_eta / (1 + B * ln(1 + n / tau))

The guesses use the fact that each law is *linear* in (eta_inf, delta_eta)
once its shape parameters (tau; tau, beta; tau, B) are fixed: a log-spaced
grid of shape parameters is scanned, the two linear parameters are solved
exactly (weighted least squares) at every grid point, and the grid point
with the least chi-square is the start.  That makes the start independent of
the data's scale (n from 1 to thousands, y from 1e-3 to 1e3) and of the sign
of delta_eta, without any hand-set default.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
import lmfit
from numpy.typing import ArrayLike

# exp() arguments are clipped to +-_EXP_CLIP so that the model never overflows
# or underflows (exp(-700) ~ 1e-304 is still a normal float64).
_EXP_CLIP = 700.0
_TINY = 1e-300
#: the start-value grid scan uses at most this many points of a long series
_GUESS_MAX_POINTS = 2000


def _safe_exp(z: ArrayLike) -> np.ndarray:
    return np.exp(np.clip(z, -_EXP_CLIP, _EXP_CLIP))


def mehta(n: ArrayLike, eta_inf: float = 0.6, delta_eta: float = 0.02, tau: float = 1.0) -> np.ndarray:
    """Barker-Mehta law eta(n) = eta_inf - delta_eta * exp(-n / tau).

    Parameters
    ----------
    n : array_like
        Cycle number (any unit of "time"; tau has the same unit).
    eta_inf : float
        Asymptotic value (n -> infinity).
    delta_eta : float
        eta_inf - eta(0); positive for compaction, negative for decompaction.
    tau : float
        Characteristic number of cycles (> 0).

    References
    ----------
    Barker, G. C. & Mehta, A., Phys. Rev. E 47, 184 (1993); Ludewig et al.,
    "Toward Bernal random loose packing through freeze-thaw cycling".
    """
    n = np.asarray(n, dtype=float)
    tau = max(float(tau), _TINY)
    with np.errstate(under="ignore"):
        return eta_inf - delta_eta * _safe_exp(-n / tau)


def kww(
    n: ArrayLike, eta_inf: float = 0.6, delta_eta: float = 0.02, tau: float = 1.0, beta: float = 1.0
) -> np.ndarray:
    """Stretched exponential eta(n) = eta_inf - delta_eta * exp(-(n/tau)**beta).

    ``n >= 0``; beta = 1 is the Mehta law, beta < 1 stretched, beta > 1
    compressed.  Reference: Kohlrausch (1854); Williams & Watts (1970).
    """
    n = np.asarray(n, dtype=float)
    tau = max(float(tau), _TINY)
    beta = max(float(beta), _TINY)
    with np.errstate(under="ignore"):
        z = np.power(np.clip(n / tau, 0.0, 1e300), beta)
        return eta_inf - delta_eta * _safe_exp(-np.minimum(z, _EXP_CLIP))


def nowak(
    n: ArrayLike, eta_inf: float = 0.6, delta_eta: float = 0.02, B: float = 1.0, tau: float = 1.0
) -> np.ndarray:
    """Inverse-logarithmic law eta(n) = eta_inf - delta_eta / (1 + B*ln(1 + n/tau)).

    ``n >= 0``, ``B >= 0``, ``tau > 0``.  Reference: Nowak, Knight, Ben-Naim,
    Jaeger & Nagel, Phys. Rev. E 57, 1971 (1998), eq. (1).
    """
    n = np.asarray(n, dtype=float)
    tau = max(float(tau), _TINY)
    with np.errstate(under="ignore"):
        return eta_inf - delta_eta / (1.0 + B * np.log1p(np.clip(n / tau, 0.0, 1e300)))


# --- guesses -----------------------------------------------------------------


def _weights(y: np.ndarray, sigma: ArrayLike | None) -> np.ndarray:
    if sigma is None:
        return np.ones_like(y, dtype=float)
    return 1.0 / np.asarray(sigma, dtype=float)


def _tau_grid(n: ArrayLike, num: int = 160) -> np.ndarray:
    """Log-spaced tau candidates from a fraction of the finest spacing of n to
    far beyond its span (where the law is indistinguishable from a line)."""
    u = np.unique(np.asarray(n, dtype=float))
    span = u[-1] - u[0]
    d = np.diff(u)
    dmin = d[d > 0].min() if np.any(d > 0) else span
    lo = max(dmin / 5.0, span * 1e-6)
    return np.geomspace(lo, 100.0 * span, num)


def _linear_profile(
    basis: np.ndarray, y: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted least squares of y ~ a - b * basis for many bases at once.

    basis: shape (K, N); returns a (K,), b (K,), chi2 (K,)."""
    W = w**2
    S = W.sum()
    Sy = (W * y).sum()
    Sg = basis @ W
    Sgg = (basis**2) @ W
    Sgy = basis @ (W * y)
    det = S * Sgg - Sg**2
    ok = det > 1e-12 * np.maximum(S * Sgg, _TINY)
    det = np.where(ok, det, 1.0)
    a = (Sgg * Sy - Sg * Sgy) / det
    c = (S * Sgy - Sg * Sy) / det  # y ~ a + c*g, so b = -c
    r = y[None, :] - a[:, None] - c[:, None] * basis
    chi2 = (W[None, :] * r**2).sum(axis=1)
    chi2 = np.where(ok, chi2, np.inf)
    return a, -c, chi2


def _best(a: np.ndarray, b: np.ndarray, chi2: np.ndarray) -> tuple[int, float, float]:
    k = int(np.argmin(chi2))
    return k, float(a[k]), float(b[k])


def guess_mehta(y: ArrayLike, n: ArrayLike, sigma: ArrayLike | None = None) -> dict[str, float]:
    """Start values for the Mehta law: scan tau, solve eta_inf and delta_eta."""
    y = np.asarray(y, float)
    n = np.asarray(n, float)
    w = _weights(y, sigma)
    taus = _tau_grid(n)
    n0 = n.min()
    # exp(-(n - n0)/tau) is well scaled; delta_eta at n = 0 is b * exp(n0/tau).
    with np.errstate(under="ignore"):
        g = _safe_exp(-(n[None, :] - n0) / taus[:, None])
    a, b, chi2 = _linear_profile(g, y, w)
    k, a0, b0 = _best(a, b, chi2)
    tau0 = float(taus[k])
    return {"eta_inf": a0, "delta_eta": b0 * float(_safe_exp(n0 / tau0)), "tau": tau0}


def guess_kww(y: ArrayLike, n: ArrayLike, sigma: ArrayLike | None = None) -> dict[str, float]:
    """Start values for KWW: scan (tau, beta), solve eta_inf and delta_eta."""
    y = np.asarray(y, float)
    n = np.asarray(n, float)
    w = _weights(y, sigma)
    taus = _tau_grid(n, num=100)
    betas = np.geomspace(0.25, 4.0, 13)
    T, Bt = np.meshgrid(taus, betas, indexing="ij")
    T, Bt = T.ravel(), Bt.ravel()
    with np.errstate(under="ignore"):
        z = np.power(np.clip(n[None, :] / T[:, None], 0.0, 1e300), Bt[:, None])
        g = _safe_exp(-np.minimum(z, _EXP_CLIP))
    a, b, chi2 = _linear_profile(g, y, w)
    k, a0, b0 = _best(a, b, chi2)
    return {"eta_inf": a0, "delta_eta": b0, "tau": float(T[k]), "beta": float(Bt[k])}


def guess_nowak(y: ArrayLike, n: ArrayLike, sigma: ArrayLike | None = None) -> dict[str, float]:
    """Start values for Nowak's law: scan (B, tau), solve eta_inf and delta_eta."""
    y = np.asarray(y, float)
    n = np.asarray(n, float)
    w = _weights(y, sigma)
    taus = _tau_grid(n, num=60)
    Bs = np.geomspace(1e-2, 1e3, 31)
    T, Bg = np.meshgrid(taus, Bs, indexing="ij")
    T, Bg = T.ravel(), Bg.ravel()
    g = 1.0 / (1.0 + Bg[:, None] * np.log1p(np.clip(n[None, :] / T[:, None], 0.0, 1e300)))
    a, b, chi2 = _linear_profile(g, y, w)
    k, a0, b0 = _best(a, b, chi2)
    return {"eta_inf": a0, "delta_eta": b0, "B": float(Bg[k]), "tau": float(T[k])}


# --- lmfit models --------------------------------------------------------------


class _Law(lmfit.Model):
    """An lmfit Model with the law's bounds and a grid-profile guess."""

    _func: ClassVar[Callable[..., np.ndarray] | None] = None
    _guess: ClassVar[Callable[..., dict[str, float]] | None] = None
    _hints: ClassVar[dict[str, dict[str, float]]] = {}
    #: parameters that only mean something when delta_eta != 0
    shape_params: tuple[str, ...] = ()
    #: x must be >= 0 (power or logarithm of n / tau)
    needs_nonnegative_x: bool = False
    formula: str = ""

    def __init__(self, **kws: Any) -> None:
        kws.setdefault("independent_vars", ["n"])
        super().__init__(type(self)._func, **kws)
        for name, hint in self._hints.items():
            self.set_param_hint(name, **hint)

    def guess(
        self, data: ArrayLike, n: ArrayLike | None = None, sigma: ArrayLike | None = None, **kws: Any
    ) -> lmfit.Parameters:
        """Parameters with data-driven start values (see module docstring).

        Parameters
        ----------
        data : array_like, shape (N,)
            The measured y (e.g. eta).
        n : array_like, shape (N,)
            The independent variable (cycle number).
        sigma : array_like, shape (N,), optional
            One-sigma uncertainties of data; weights are 1/sigma.
        """
        if n is None:
            raise TypeError("guess() needs the independent variable n")
        data = np.asarray(data, float)
        n = np.asarray(n, float)
        if data.size > _GUESS_MAX_POINTS:
            # the grid scan costs (grid size x N): guess from an evenly spread subset
            order = np.argsort(n, kind="stable")
            idx = order[np.linspace(0, data.size - 1, _GUESS_MAX_POINTS).astype(int)]
            data, n = data[idx], n[idx]
            sigma = None if sigma is None else np.asarray(sigma, float)[idx]
        guess = type(self)._guess
        if guess is None:
            raise TypeError(f"{type(self).__name__} has no guess function (_guess)")
        with np.errstate(under="ignore"):  # underflow to 0 is harmless here
            start = guess(data, n, sigma)
        params = self.make_params()
        for name, value in start.items():
            params[name].set(value=value)
        return lmfit.models.update_param_vals(params, self.prefix, **kws)

    def scales(self, n: ArrayLike, y: ArrayLike) -> dict[str, float]:
        """Typical magnitude of each parameter (to judge 'at a bound')."""
        n = np.asarray(n, float)
        y = np.asarray(y, float)
        ys = max(float(np.ptp(y)), float(np.abs(y).max()), _TINY)
        xs = max(float(np.ptp(n)), float(np.abs(n).max()), _TINY)
        out = {}
        for name in self.param_names:
            out[name] = xs if name == "tau" else (ys if name in ("eta_inf", "delta_eta") else 1.0)
        return out


def _static(f: Callable[..., Any]) -> staticmethod:
    return staticmethod(f)


class MehtaModel(_Law):
    __doc__ = "Barker-Mehta law: " + (mehta.__doc__ or "")
    _func = _static(mehta)
    _guess = _static(guess_mehta)
    _hints = {"tau": {"min": 0.0}}
    shape_params = ("tau",)
    formula = "eta_inf - delta_eta*exp(-n/tau)"


class KWWModel(_Law):
    __doc__ = "Stretched exponential: " + (kww.__doc__ or "")
    _func = _static(kww)
    _guess = _static(guess_kww)
    _hints = {"tau": {"min": 0.0}, "beta": {"min": 0.05, "max": 10.0}}
    shape_params = ("tau", "beta")
    needs_nonnegative_x = True
    formula = "eta_inf - delta_eta*exp(-(n/tau)**beta)"


class NowakModel(_Law):
    __doc__ = "Inverse-logarithmic law: " + (nowak.__doc__ or "")
    _func = _static(nowak)
    _guess = _static(guess_nowak)
    _hints = {"tau": {"min": 0.0}, "B": {"min": 0.0}}
    shape_params = ("B", "tau")
    needs_nonnegative_x = True
    formula = "eta_inf - delta_eta/(1 + B*ln(1 + n/tau))"


#: name -> lmfit Model of each compaction law (independent variable ``n``)
LAWS: dict[str, _Law] = {
    "mehta": MehtaModel(name="mehta"),
    "kww": KWWModel(name="kww"),
    "nowak": NowakModel(name="nowak"),
}
