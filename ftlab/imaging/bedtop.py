"""The bed top as defined (the mean over the tube's whole inner width of each
column's topmost bead row), from a read of the bed's edge in every column.

The detector's per-frame ``grain_row_px`` (``measure_interfaces``; in a
series ``grain_row_kept_px``, ``grain_row_px`` there following ``grain_top_px``
where the series has it: :mod:`ftlab.imaging.process`) is the mean over the
columns the detector reads by default:
the inner width less ``wall_margin_px`` (3 px) at each wall, where the
wall's blurred inner edge spoils the bed's. On a 3-D bed those wall columns
are not like the others: a line of sight next to the wall crosses only a
thin chord of the bed and meets a wall-layer grain low on its side, so they
hold up to a few bead diameters of depth, which changes from one view to
the next (which wall grain happens to sit where the line of sight grazes
the wall): a table of their mean depth (this module's first version) was
off by 0.5 px at 30 px beads for that reason alone.

``grain_top_px`` therefore reads them: :func:`ftlab.imaging.interfaces.measure_interfaces`
runs the bed's edge search a second time over every inner column (no wall
margin), its hot-pixel median and smoothing along the columns only, so that
no column borrows its neighbours' edges across (the default 3x3 filters
do), and :func:`whole_width_mean` averages the rows it finds over every
inner column (a column without an edge takes its nearest neighbour's on its
side). That mean still reads above the truth: the darkening derivative's
peak lies above a top grain's thin dark rim, the optics' blur fills the
notches between top grains, and next to the wall it spreads the darkness of
the grains further in into the outermost columns. :func:`top_bias`, the
mean of that offset over renders with known truth, tabulated against the
bead diameter in px and the optical blur (:mod:`ftlab.imaging._bedtop_table`;
the blur as :func:`ftlab.imaging.tube.track_tube` reads it at the wall edge),
is subtracted. What it cannot remove is how deep the outermost columns
happen to be in a given view: 0.10-0.20 px (sd) from one view to the next.

The table comes from `benchmarks/imaging/bedtop_calibration.py` (which says
which renders and the command): the DEM-settled pile of tests/data/camera
(equal glass beads, a tube 8 bead diameters across) seen from azimuths
other than the one the tests use. It is for rough 3-D tops: on the
renderer's one-layer 2-D bed (no wall layer, its top grains backed by
others) the same read is biased less (the table then reads +0.15-0.5 px
low at 16-30 px beads), and ``measure_interfaces`` refuses a top smoother
than ``MIN_ROUGHNESS_D`` bead diameters (``grain_roughness_px`` / bead
px): NaN, ``grain_top_flag`` = ``smooth_top``.
"""
from __future__ import annotations

import math

import numpy as np

from ftlab.imaging import _bedtop_table as T


def top_bias(bead_px: float, blur_px: float | None) -> float:
    """:func:`whole_width_mean` minus the true mean (px, + downwards), interpolated in log(bead px)
    and the blur (clamped to the table's ends); with no blur, the mean over the table's blurs."""
    lb = np.log(np.asarray(T.BEAD_PX))
    e = np.asarray(T.BIAS_PX)
    x = float(np.clip(math.log(bead_px), lb[0], lb[-1]))
    per_blur = np.array([np.interp(x, lb, e[:, j]) for j in range(e.shape[1])])
    if blur_px is None or not math.isfinite(blur_px):
        return float(per_blur.mean())
    return float(np.interp(blur_px, np.asarray(T.BLUR_PX), per_blur))


def inner_columns(il: float, ir: float) -> np.ndarray:
    """The integer columns strictly inside the inner edges ``il`` < x < ``ir`` (the definition's)."""
    allc = np.arange(int(math.floor(il)) + 1, int(math.ceil(ir)))
    return allc[(allc > il) & (allc < ir)]


def whole_width_mean(il: float, ir: float, cols, rows) -> float:
    """Mean over every inner column (:func:`inner_columns`) of its edge row (px).

    Parameters
    ----------
    il, ir : float
        Inner wall edges (columns, px) at the bed's row.
    cols, rows : arrays
        The columns the read found an edge in and their rows; a column without one takes the row of the
        nearest column with one on its side of the axis.
    """
    allc = inner_columns(il, ir)
    cols, rows = np.asarray(cols), np.asarray(rows, float)
    if allc.size == 0 or cols.size == 0:
        return float("nan")
    row = np.full(allc.size, np.nan)
    i = np.searchsorted(allc, cols)
    ok = (i < allc.size) & (allc[np.minimum(i, allc.size - 1)] == cols)
    row[i[ok]] = rows[ok]
    have = np.flatnonzero(np.isfinite(row))
    if have.size == 0:
        return float("nan")
    mid = 0.5 * (il + ir)
    for j in np.flatnonzero(~np.isfinite(row)):
        same = have[(allc[have] < mid) == (allc[j] < mid)]
        pool = same if same.size else have
        row[j] = row[pool[np.argmin(np.abs(pool - j))]]
    return float(row.mean())
