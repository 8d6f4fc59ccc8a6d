"""Imaging: back-lit tube frames -> interface rows -> heights -> eta(n).

Data flow (one module per step):

* :mod:`ftlab.imaging.io` reads frames (PNG/TIFF 8/16-bit, grey or colour,
  or a video), frame times and the temperature log;
* :mod:`ftlab.imaging.tube` finds the tube (walls, axis, inner columns) and
  the calibration;
* :mod:`ftlab.imaging.interfaces` locates the bed top and the meniscus in one
  frame, with quality flags;
* :mod:`ftlab.imaging.process` runs a series -> the ``heights.csv`` table;
* :mod:`ftlab.imaging.cycles` segments freeze-thaw cycles -> ``eta.csv``;
* :mod:`ftlab.imaging.synth` renders synthetic frames with exact truth;
* :mod:`ftlab.imaging.plots` draws Fig. 2 (bottom) and interface overlays.
"""
from __future__ import annotations

__all__ = ["process_frames", "cycles_from_heights"]


def process_frames(frames, **kw):
    """See :func:`ftlab.imaging.process.process_frames`."""
    from ftlab.imaging.process import process_frames as f

    return f(frames, **kw)


def cycles_from_heights(heights_df, **kw):
    """See :func:`ftlab.imaging.cycles.cycles_from_heights`."""
    from ftlab.imaging.cycles import cycles_from_heights as f

    return f(heights_df, **kw)
