"""The report's figures: saved as PNG and PDF, embedded as base64 PNG.

Each figure composes the plotting functions of the stage that owns the
quantity (``ftlab.imaging.plots``, ``ftlab.structure``); this module only
lays them out and names the files. One colour per start everywhere
(``START_COLORS``), one marker per side (``SIDE_MARKERS``: squares filled for
the experiment, open circles for the simulation, open triangles for the
virtual camera), integer cycle ticks and a unit on every axis ("–" for a
dimensionless quantity).
"""
from __future__ import annotations

import base64
import io
from pathlib import Path

import numpy as np

from ftlab.mpltext import literal
from ftlab.provenance import atomic_write_bytes

START_COLORS = {"loose": "#1f77b4", "dense": "#d62728", "near BRLP": "#2ca02c"}
SIDE_MARKERS = {"experiment": "s", "simulation": "o", "camera": "^"}
CYCLE_LABEL = "freeze–thaw cycle n (cycles)"
ETA_LABEL = "packing fraction η (–)"
DPI = 130


def color_of(start: str) -> str:
    """The colour of a start (loose, dense, near BRLP), the same in every figure."""
    return START_COLORS.get(start, "#7f7f7f")


def integer_cycles(ax) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def new_figure(w: float = 6.4, h: float = 4.0):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(w, h), constrained_layout=True)
    return fig, ax


def save(fig, figdir: Path, name: str) -> str:
    """Write ``figdir/name.png`` and ``.pdf``; return the PNG as base64 text."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    png = buf.getvalue()
    atomic_write_bytes(figdir / f"{name}.png", png)
    buf = io.BytesIO()
    # a fixed creation date keeps the PDF identical for identical inputs
    fig.savefig(buf, format="pdf", metadata={"CreationDate": None, "Creator": "ftlab"})
    atomic_write_bytes(figdir / f"{name}.pdf", buf.getvalue())
    plt.close(fig)
    return base64.b64encode(png).decode("ascii")



def eta_by_start(panels: dict, title: str, *, eta_brlp: float = 0.60):
    """eta(n) per start on shared axes: experiment and simulation side by side
    (the paper's Fig. 3, one panel per start).

    ``panels``: start -> list of dicts with ``label``, ``side``
    ("experiment" | "simulation" | "camera"), ``n``, ``eta``, ``sigma``
    (array or None), ``band`` ((lo, hi) arrays or None: an ensemble's 95 %
    interval of the mean) and ``fit`` (an ``ftlab.fit`` report or None).
    """
    import matplotlib.pyplot as plt

    starts = list(panels)
    fig, axes = plt.subplots(1, len(starts), figsize=(4.6 * len(starts) + 0.6, 4.2), sharex=True, sharey=True,
                             constrained_layout=True, squeeze=False)
    for ax, start in zip(axes[0], starts):
        color = color_of(start)
        for s in panels[start]:
            filled = s["side"] == "experiment"
            if s.get("band") is not None:
                lo, hi = s["band"]
                ax.fill_between(s["n"], lo, hi, color=color, alpha=0.18, lw=0,
                                label=literal(f"{s['label']}: 95 % interval of the mean"))
            ax.errorbar(s["n"], s["eta"], yerr=s["sigma"], fmt=SIDE_MARKERS.get(s["side"], "D"), ms=4.5,
                        color=color, mfc=color if filled else "white", capsize=2, lw=0.8, label=literal(s["label"]))
            if s.get("fit") is not None:
                x = np.linspace(float(np.min(s["n"])), float(np.max(s["n"])), 300)
                ax.plot(x, s["fit"].eval(x), "-" if filled else "--", color=color, lw=1.2)
        ax.axhline(eta_brlp, color="0.6", ls=":", lw=1)
        ax.text(0.99, eta_brlp, "η_BRLP", transform=ax.get_yaxis_transform(), va="bottom", ha="right",
                fontsize=7, color="0.4")
        ax.set_title(literal(f"{start} start"), fontsize=10, color=color)
        ax.set_xlabel(CYCLE_LABEL)
        ax.set_ylabel(ETA_LABEL)
        integer_cycles(ax)
        ax.legend(fontsize=6.5, frameon=False, loc="best")
    fig.suptitle(literal(title), fontsize=10)
    return fig


def collapse(series: list[dict]):
    """(eta - eta_inf)/delta_eta against n/tau: every series that follows the
    Mehta law falls on -exp(-x), whatever its eta_inf, delta_eta and tau.

    ``series``: dicts with ``label``, ``start``, ``side``, ``n``, ``eta``,
    ``eta_inf``, ``delta_eta``, ``tau`` (the series' own fit).
    """
    fig, ax = new_figure(6.4, 4.2)
    xmax = 1.0
    for s in series:
        x = np.asarray(s["n"], float) / s["tau"]
        y = (np.asarray(s["eta"], float) - s["eta_inf"]) / s["delta_eta"]
        filled = s["side"] == "experiment"
        ax.plot(x, y, SIDE_MARKERS.get(s["side"], "D"), ms=4.5, color=color_of(s["start"]),
                mfc=color_of(s["start"]) if filled else "white", label=literal(s["label"]))
        xmax = max(xmax, float(np.max(x)))
    xs = np.linspace(0, xmax, 300)
    ax.plot(xs, -np.exp(-xs), "k-", lw=1.2, label="Mehta law −exp(−n/τ) (the paper's four fits lie on it)")
    ax.axhline(0.0, color="0.6", ls=":", lw=1)
    ax.set_xlabel("n / τ (–)")
    ax.set_ylabel("(η − η∞) / Δη (–)")
    ax.legend(fontsize=7, frameon=False, loc="lower right")
    return fig


def camera_vs_truth(rows: list[dict]):
    """Pixel-eta (the virtual camera through the imaging chain) against the
    true eta of the packing it filmed, per cycle; below, their difference.

    ``rows``: dicts with ``label``, ``start``, ``n``, ``eta_pixel``,
    ``eta_pixel_err``, ``n_true``, ``eta_true``.
    """
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True, constrained_layout=True,
                                 gridspec_kw={"height_ratios": [2, 1]})
    for r in rows:
        c = color_of(r["start"])
        a1.plot(r["n_true"], r["eta_true"], "-", color=c, lw=1.2, label=f"{r['label']}: η_height of the packing (one view)")
        a1.errorbar(r["n"], r["eta_pixel"], yerr=r["eta_pixel_err"], fmt="^", ms=4.5, mfc="white", color=c,
                    capsize=2, lw=0.8, label=f"{r['label']}: pixel-η (frames → heights → η)")
        true_at = np.interp(r["n"], r["n_true"], r["eta_true"])
        a2.errorbar(r["n"], np.asarray(r["eta_pixel"]) - true_at, yerr=r["eta_pixel_err"],
                    fmt="^", ms=4.5, mfc="white", color=c, capsize=2, lw=0.8)
    a2.axhline(0.0, color="0.5", lw=0.8)
    a1.set_ylabel(ETA_LABEL)
    a2.set_ylabel("pixel-η − η (–)")
    a2.set_xlabel(CYCLE_LABEL)
    integer_cycles(a2)
    a1.legend(fontsize=7, frameon=False)
    return fig


def ks_vs_cycle(tracks: list[tuple]):
    """KS distance of each cycle's reduced Voronoi-volume PDF to the k-Gamma.

    ``tracks``: (cycle array, ks array, label, start)."""
    fig, ax = new_figure(6.4, 3.4)
    for n, ks, label, start in tracks:
        ax.plot(n, ks, "o-", ms=4, lw=0.8, mfc="white", color=color_of(start), label=label)
    ax.set_xlabel(CYCLE_LABEL)
    ax.set_ylabel("KS distance to the k-Gamma (–)")
    integer_cycles(ax)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, frameon=False)
    return fig


def one_cycle(plots, heights_df, cycle, log=None):
    """Temperature, water and grain heights against time (Fig. 2, bottom).

    ``log``: the temperature log (``time_s``, ``T_pile_C``); when given, the
    temperature is drawn from every row of it over the cycle's time span, not
    only at the frame times, with the 0 °C line labelled."""
    fig, ax = new_figure(6.4, 4.2)
    df = heights_df
    if log is not None:
        df = df.drop(columns=[c for c in ("T_pile_C", "T_air_C") if c in df.columns])
    plots.plot_time_series(df, cycle=cycle, ax=ax)
    if log is not None:
        rows = df if cycle is None or "cycle" not in df.columns else df[df["cycle"] == cycle]
        t = rows["time_s"].to_numpy(float)
        span = float(np.nanmax(t) - np.nanmin(t)) if t.size else 0.0
        scale = 3600.0 if span > 7200 else 60.0
        lt = log["time_s"].to_numpy(float)
        m = (lt >= np.nanmin(t)) & (lt <= np.nanmax(t)) if t.size else np.ones(lt.size, bool)
        ax2 = ax.twinx()
        ax2.plot(lt[m] / scale, log["T_pile_C"].to_numpy(float)[m], "-", color="tab:red", lw=1,
                 label="T pile (log, every row)")
        ax2.axhline(0.0, color="tab:red", lw=0.5, ls=":")
        ax2.text(0.99, 0.0, "0 °C", transform=ax2.get_yaxis_transform(), ha="right", va="bottom", fontsize=7,
                 color="tab:red")
        ax2.set_ylabel("temperature in the pile (°C)")
        ax2.legend(loc="upper right", fontsize=8)
    return fig


def frame_overlay(plots, frames: list, rows: list, titles: list[str], tube=None):
    """Frames with their detected interfaces, side by side (Fig. 2, top); the
    legend beside the frames, not over the beads."""
    import matplotlib.pyplot as plt

    h, w = frames[0].shape[:2]
    k = len(frames)
    fig, axes = plt.subplots(1, k, figsize=(3.6 * k + 1.6, 3.6 * h / max(w, 1) + 0.8), constrained_layout=True,
                             squeeze=False)
    for ax, fr, row, t in zip(axes[0], frames, rows, titles):
        plots.plot_overlay(fr, row, ax=ax, tube=tube)
        ax.set_title(literal(t), fontsize=9)
        ax.set_xlabel("image column (px)")
        ax.set_ylabel("image row (px, downwards)")
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    handles, labels = axes[0][-1].get_legend_handles_labels()
    if handles:
        axes[0][-1].legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig


def voronoi_pdfs(structure, cells: list, labels: list[str], colors=None):
    """Normalised Voronoi volume PDFs with the Gamma curve (Fig. 5)."""
    fig, ax = new_figure()
    structure.plot_pdf(cells, labels=[literal(x) for x in labels], ax=ax, colors=colors)
    return fig


def sigma_vs_eta(structure, tracks: list[tuple], colors=None):
    """sigma_v (d^3) against eta_bulk along each run, arrows in cycle order (Fig. 6)."""
    fig, ax = new_figure()
    tracks = [(*t[:2], literal(t[2])) if len(t) == 3 else t for t in tracks]
    structure.plot_sigma_eta(tracks, ax=ax, arrows=True, unit="d³", colors=colors)
    return fig


def global_fit(report, data: list, starts: list[str], side: str):
    """The Mehta law fitted to all starts of one side with one shared eta_inf
    (an ``ftlab.fit`` global report), in the report's colours; title: the test."""
    fig, ax = new_figure()
    allx = np.concatenate([np.asarray(d[0], float) for d in data])
    xs = np.linspace(allx.min(), allx.max(), 400)
    filled = side == "experiment"
    for i, (d, lab, st) in enumerate(zip(data, report.labels, starts)):
        c = color_of(st)
        ax.errorbar(d[0], d[1], yerr=d[2] if len(d) > 2 else None, fmt=SIDE_MARKERS.get(side, "D"), ms=4.5,
                    color=c, mfc=c if filled else "white", capsize=2, lw=0.8, label=lab)
        ax.plot(xs, report.eval(i, xs), "-", color=c, lw=1.2)
    p = report.shared.get("eta_inf")
    if p is not None and p.value is not None:
        ax.axhline(p.value, color="k", lw=1, ls="--", label=f"shared η∞ = {p.value:.4f}")
        if p.stderr:
            ax.axhspan(p.value - p.stderr, p.value + p.stderr, color="k", alpha=0.08)
    ax.set_title(str(report.comparison.get("verdict", "")), fontsize=8, wrap=True)
    ax.set_xlabel(CYCLE_LABEL)
    ax.set_ylabel(ETA_LABEL)
    integer_cycles(ax)
    ax.legend(fontsize=7, frameon=False)
    return fig
