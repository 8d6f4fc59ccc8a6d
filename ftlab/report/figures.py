"""The report's figures: saved as PNG and PDF, embedded as base64 PNG.

Each figure composes the plotting functions of the stage that owns the
quantity (``ftlab.imaging.plots``, ``ftlab.structure``); this module only
lays them out, names the files and keeps the paper's symbol convention
(squares: loose start, circles: dense start, triangles: start near eta_BRLP).
"""
from __future__ import annotations

import base64
import io
from pathlib import Path

import numpy as np

from ftlab.mpltext import literal
from ftlab.provenance import atomic_write_bytes

MARKERS = {"loose": "s", "dense": "o", "near BRLP": "^"}
DPI = 130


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


def eta_vs_cycle(series: list[dict], title: str):
    """eta(n) with the Mehta fit of every series (the paper's Fig. 3).

    ``series``: dicts with ``label``, ``start``, ``n``, ``eta``, ``sigma``
    (array or None) and ``fit`` (an ``ftlab.fit`` report or None).
    """
    fig, ax = new_figure()
    for i, s in enumerate(series):
        color = f"C{i}"
        ax.errorbar(s["n"], s["eta"], yerr=s["sigma"], fmt=MARKERS.get(s["start"], "D"), ms=5,
                    mfc="none", color=color, capsize=2, lw=0.8, label=literal(s["label"]))
        if s["fit"] is not None:
            x = np.linspace(float(np.min(s["n"])), float(np.max(s["n"])), 300)
            ax.plot(x, s["fit"].eval(x), "-", color=color, lw=1.3)
        if s.get("global_curve") is not None:
            ax.plot(*s["global_curve"], "--", color=color, lw=1.0, alpha=0.8)
    ax.axhline(0.60, color="0.6", ls=":", lw=1)
    ax.text(ax.get_xlim()[1], 0.60, " η_BRLP", va="center", ha="left", fontsize=8, color="0.4",
            clip_on=False)
    ax.set_xlabel("freeze–thaw cycle n")
    ax.set_ylabel("packing fraction η")
    ax.set_title(literal(title), fontsize=10)
    ax.legend(fontsize=8, frameon=False)
    return fig


def one_cycle(plots, heights_df, cycle):
    """Temperature, water and grain heights against time (Fig. 2, bottom)."""
    fig, ax = new_figure(6.4, 4.2)
    plots.plot_time_series(heights_df, cycle=cycle, ax=ax)
    return fig


def frame_overlay(plots, frames: list, rows: list, titles: list[str], tube=None):
    """Frames with their detected interfaces, side by side (Fig. 2, top)."""
    import matplotlib.pyplot as plt

    h, w = frames[0].shape[:2]
    k = len(frames)
    fig, axes = plt.subplots(1, k, figsize=(3.6 * k, 3.6 * h / max(w, 1) + 0.6), constrained_layout=True,
                             squeeze=False)
    for ax, fr, row, t in zip(axes[0], frames, rows, titles):
        plots.plot_overlay(fr, row, ax=ax, tube=tube)
        ax.set_title(literal(t), fontsize=9)
    return fig


def voronoi_pdfs(structure, cells: list, labels: list[str]):
    """Normalised Voronoi volume PDFs with the Gamma curve (Fig. 5)."""
    fig, ax = new_figure()
    structure.plot_pdf(cells, labels=[literal(x) for x in labels], ax=ax)
    return fig


def sigma_vs_eta(structure, tracks: list[tuple]):
    """sigma_v against eta along each run (Fig. 6)."""
    fig, ax = new_figure()
    structure.plot_sigma_eta([(*t[:2], literal(t[2])) if len(t) == 3 else t for t in tracks], ax=ax)
    return fig
