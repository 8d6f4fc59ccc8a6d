"""Imaging: back-lit tube frames -> interface rows -> heights -> eta(n).

Data flow (one module per step):

* :mod:`ftlab.imaging.io` reads frames (PNG/TIFF 8/16-bit, grey or colour,
  or a video), frame times and the temperature log;
* :mod:`ftlab.imaging.tube` finds the tube (walls, axis, inner columns) and
  the calibration;
* :mod:`ftlab.imaging.interfaces` locates the bed top and the meniscus in one
  frame, with quality flags; :mod:`ftlab.imaging.beadsize` reads the bead
  diameter from the bed's texture and :mod:`ftlab.imaging.bedtop` the bed top
  over the whole inner width from it (``grain_top_px``);
* :mod:`ftlab.imaging.process` runs a series -> the ``heights.csv`` table
  (``grain_row_px``: ``grain_top_px`` where the series has it, no jumps);
* :mod:`ftlab.imaging.cycles` segments freeze-thaw cycles -> ``eta.csv``;
* :mod:`ftlab.imaging.synth` renders synthetic frames with exact truth;
* :mod:`ftlab.imaging.plots` draws Fig. 2 (bottom) and interface overlays.
"""
from __future__ import annotations

from importlib import import_module

#: public name -> module; loaded on first use (PEP 562), the real functions
#: with their own signatures and docstrings
_WHERE = {
    "process_frames": "ftlab.imaging.process",
    "cycles_from_heights": "ftlab.imaging.cycles",
    "render_series": "ftlab.imaging.synth",
}

__all__ = list(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        value = getattr(import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ftlab.imaging' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
