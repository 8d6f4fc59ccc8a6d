"""Figures of fits: data with error bars, fitted curve(s), residuals.

Uses matplotlib's object API (no pyplot state), so it works headless.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal, Union

import numpy as np
from numpy.typing import ArrayLike

from ftlab.mpltext import literal

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ftlab.fit.global_fit import GlobalFitReport
    from ftlab.fit.report import FitReport

#: one plotted series: (x, y) or (x, y, sigma|None)
XY = Union[tuple[ArrayLike, ArrayLike], tuple[ArrayLike, ArrayLike, "ArrayLike | None"]]

_COLORS = ("C0", "C3", "C2", "C1", "C4", "C5")


def _new_figure(residuals: bool = True) -> tuple[Figure, Axes, Axes | None]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 5.2) if residuals else (6.4, 4.2), layout="constrained")
    if residuals:
        gs = fig.add_gridspec(2, 1, height_ratios=(3, 1))
        ax = fig.add_subplot(gs[0])
        axr = fig.add_subplot(gs[1], sharex=ax)
        return fig, ax, axr
    return fig, fig.add_subplot(), None


_SYMBOL = {"eta_inf": r"$\eta_\infty$", "delta_eta": r"$\Delta\eta$", "tau": r"$\tau$",
           "beta": r"$\beta$", "B": "$B$"}


def _undetermined(rep: FitReport) -> list[str]:
    out = []
    for k, p in rep.params.items():
        if p.value is None or (not p.fixed and not p.expr and
                               (p.stderr is None or p.stderr > abs(p.value))):
            out.append(k)
    return out


def _label(rep: FitReport) -> str:
    if rep.model == "constant":
        p = rep.params["eta_inf"]
        return (f"{rep.law}: not identifiable, constant "
                + r"$\eta_\infty$" + f" = {_pm(p.value, p.stderr)}")
    bad = set(_undetermined(rep)) if not rep.identifiable else set()
    bits = [f"{_SYMBOL.get(k, k)}={_pm(p.value, p.stderr)}"
            for k, p in rep.params.items() if p.value is not None and k not in bad]
    aic = "" if rep.aic is None else f" (AIC {rep.aic:.1f})"
    tail = f"{', '.join(_SYMBOL.get(k, k) for k in sorted(bad))} undetermined" if bad else ""
    return f"{rep.law}{aic}: " + "; ".join(t for t in (", ".join(bits), tail) if t)


def _pm(v: float | None, s: float | None) -> str:
    if s is None or not s > 0:
        return f"{v:.4g}"
    digits = min(max(0, 1 - int(np.floor(np.log10(s)))), 8)
    return f"{v:.{digits}f}±{s:.{digits}f}"


def _legend_loc(rep: FitReport) -> Literal["best", "lower right", "upper right"]:
    d = rep.params.get("delta_eta")
    if d is None or d.value is None or d.value == 0:
        return "best"
    return "lower right" if d.value > 0 else "upper right"


def plot_fit(
    report: FitReport | list[FitReport] | tuple[FitReport, ...],
    x: ArrayLike,
    y: ArrayLike,
    sigma: ArrayLike | None = None,
    ax: Axes | None = None,
    xlabel: str = "cycle n",
    ylabel: str = r"packing fraction $\eta$",
    title: str | None = None,
) -> Axes:
    """Plot data, fitted curve(s) and, when ax is None, a residual panel.

    Parameters
    ----------
    report : FitReport or list of FitReport
        One fit, or several (e.g. from :func:`compare_laws`, best first):
        each gets a curve; residuals are those of the first.
    x, y : array_like, shape (N,)
    sigma : array_like, shape (N,), optional
        Error bars (and residuals in units of sigma).
    ax : matplotlib Axes, optional
        Draw into it (no residual panel); default: a new figure with a
        residual panel below.

    Returns
    -------
    matplotlib.axes.Axes
        The main axes (``ax.figure`` is the figure to save).
    """
    reps = list(report) if isinstance(report, (list, tuple)) else [report]
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    axr = None
    if ax is None:
        _, ax, axr = _new_figure(residuals=True)
    if sigma is not None:
        ax.errorbar(x, y, yerr=sigma, fmt="o", ms=4, color="k", ecolor="0.5", capsize=2,
                    label="data", zorder=3)
    else:
        ax.plot(x, y, "o", ms=4, color="k", label="data", zorder=3)
    xs = np.linspace(x.min(), x.max(), 400)
    for i, rep in enumerate(reps):
        ls = "-" if i == 0 else ("--", ":", "-.")[(i - 1) % 3]
        ax.plot(xs, rep.eval(xs), ls, color=_COLORS[i % len(_COLORS)], lw=2 if i == 0 else 1.5,
                label=_label(rep))
    ax.set_ylabel(ylabel)
    ax.legend(fontsize="x-small", loc=_legend_loc(reps[0]), frameon=True, framealpha=0.85)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(literal(title), fontsize="medium")
    if axr is not None:
        r = y - reps[0].eval(x)
        if sigma is not None:
            r = r / np.asarray(sigma, float)
            axr.set_ylabel(r"residual / $\sigma$")
        else:
            axr.set_ylabel("residual")
        axr.axhline(0, color="0.4", lw=1)
        axr.plot(x, r, "o", ms=4, color=_COLORS[0])
        axr.set_xlabel(xlabel)
        axr.grid(alpha=0.3)
        ax.tick_params(labelbottom=False)
    else:
        ax.set_xlabel(xlabel)
    return ax


def plot_global(
    report: GlobalFitReport,
    data: Sequence[XY],
    ax: Axes | None = None,
    xlabel: str = "cycle n",
    ylabel: str = r"packing fraction $\eta$",
) -> Axes:
    """Plot a :class:`GlobalFitReport`: every series with its global-fit curve,
    and the shared eta_inf (when shared) as a band of ±1 stderr.

    ``data`` is the list of (x, y, sigma|None) given to :func:`fit_global`.
    Returns the Axes.
    """
    if ax is None:
        _, ax, _ = _new_figure(residuals=False)
    allx = np.concatenate([np.asarray(d[0], float) for d in data])
    xs = np.linspace(allx.min(), allx.max(), 400)
    for i, (d, lab) in enumerate(zip(data, report.labels)):
        x, y, s = d[0], d[1], (d[2] if len(d) > 2 else None)
        c = _COLORS[i % len(_COLORS)]
        if s is not None:
            ax.errorbar(x, y, yerr=s, fmt="o", ms=4, color=c, ecolor=c, alpha=0.8, capsize=2, label=literal(lab))
        else:
            ax.plot(x, y, "o", ms=4, color=c, label=literal(lab))
        ax.plot(xs, report.eval(i, xs), "-", color=c, lw=1.5)
    if "eta_inf" in report.shared:
        p = report.shared["eta_inf"]
        if p.value is not None:  # None: the shared optimum is not finite (see the report's warnings)
            ax.axhline(p.value, color="k", lw=1, ls="--", label=r"shared $\eta_\infty$ = " + f"{p.value:.4f}")
            if p.stderr:
                ax.axhspan(p.value - p.stderr, p.value + p.stderr, color="k", alpha=0.08)
    ax.set_title(literal(report.comparison["verdict"]), fontsize="x-small", wrap=True)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize="x-small", frameon=False)
    ax.grid(alpha=0.3)
    return ax


def plot_many(
    reports: Sequence[FitReport],
    data: Sequence[XY],
    labels: Sequence[str],
    ax: Axes | None = None,
    xlabel: str = "cycle n",
    ylabel: str = r"packing fraction $\eta$",
) -> Axes:
    """Several series, each with its own (separate) fit, on one Axes.

    ``reports[i]`` is the FitReport of ``data[i] = (x, y, sigma|None)``.
    Returns the Axes.
    """
    if ax is None:
        _, ax, _ = _new_figure(residuals=False)
    for i, (rep, d, lab) in enumerate(zip(reports, data, labels)):
        x, y, s = np.asarray(d[0], float), np.asarray(d[1], float), d[2] if len(d) > 2 else None
        c = _COLORS[i % len(_COLORS)]
        if s is not None:
            ax.errorbar(x, y, yerr=s, fmt="o", ms=4, color=c, ecolor=c, alpha=0.8, capsize=2)
        else:
            ax.plot(x, y, "o", ms=4, color=c)
        xs = np.linspace(x.min(), x.max(), 400)
        ax.plot(xs, rep.eval(xs), "-", color=c, lw=1.5, label=f"{literal(lab)} — {_label(rep)}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize="x-small", frameon=False)
    ax.grid(alpha=0.3)
    return ax
