"""The bed top as defined (the mean over the tube's whole inner width of each
column's topmost bead row), from the detector's ``grain_row_px``.

``grain_row_px`` is the mean over the columns the detector reads: the inner
width less ``wall_margin_px`` at each wall, where the wall's edge spoils the
bed's. Two biases part it from the definition, both predictable from the
bead size in px, the blur and the tube's inner edges:

* the edge term: where a column's edge is found (the darkening derivative's
  peak) against its geometric top; a top grain's dark rim is thin and its
  centre bright, so the peak reads above the rim, and the blur fills the
  notches between top grains (reads above them too);
* the wall term: the columns left unread next to each wall see the bed's top
  lower (a line of sight there crosses only a thin chord of the bed: it meets
  a wall-layer grain low on its side), by WALL_DEPTH_D bead diameters at
  WALL_S_D diameters from the inner wall edge.

:func:`top_correction` adds both; its tables (:mod:`ftlab.imaging._bedtop_table`)
come from renders with known truth (`benchmarks/imaging/bedtop_calibration.py`,
which says which renders and the command), for the detector's default
options, a back-lit bed of equal glass beads, and a tube 8 bead diameters
across (the wall term's depths are those of that tube's wall layer).
"""
from __future__ import annotations

import math

import numpy as np

from ftlab.imaging import _bedtop_table as T


def edge_term(bead_px: float, blur_px: float | None) -> float:
    """``grain_row_px`` minus the kept columns' true mean (px), interpolated in
    log(bead px) and blur (clamped to the tables' ends); with no blur, the mean
    over the table's blurs."""
    lb = np.log(np.asarray(T.BEAD_PX))
    e = np.asarray(T.EDGE_PX)
    x = float(np.clip(math.log(bead_px), lb[0], lb[-1]))
    per_blur = np.array([np.interp(x, lb, e[:, j]) for j in range(e.shape[1])])
    if blur_px is None or not math.isfinite(blur_px):
        return float(per_blur.mean())
    return float(np.interp(blur_px, np.asarray(T.BLUR_PX), per_blur))


def wall_term(bead_px: float, n_all: int, wall_s_px) -> float:
    """(Sum over the unread wall columns of their depth below the kept columns' mean) / n_all, px;
    ``wall_s_px``: each unread column's distance from its inner wall edge (px)."""
    s = np.asarray(wall_s_px, float) / bead_px
    depth = np.interp(s, np.asarray(T.WALL_S_D), np.asarray(T.WALL_DEPTH_D)) * bead_px
    return float(depth.sum()) / max(int(n_all), 1)


def top_correction(bead_px: float, blur_px: float | None, n_all: int, n_kept: int, wall_s_px) -> float:
    """What to add to ``grain_row_px`` for the bed top over the whole inner width (px, + downwards)."""
    del n_kept  # the kept columns are n_all less the wall columns given
    return wall_term(bead_px, n_all, wall_s_px) - edge_term(bead_px, blur_px)


def inner_columns(il: float, ir: float, margin: float):
    """The integer columns strictly inside the inner edges (the definition's), those the detector reads
    (more than ``margin`` inside each), and each unread column's distance from its wall (px)."""
    allc = np.arange(int(math.floor(il)) + 1, int(math.ceil(ir)))
    allc = allc[(allc > il) & (allc < ir)]
    x0, x1 = int(math.floor(il + margin)) + 1, int(math.ceil(ir - margin))
    kept = allc[(allc >= x0) & (allc < x1)]
    wall = allc[(allc < x0) | (allc >= x1)]
    return allc, kept, np.minimum(wall - il, ir - wall)
