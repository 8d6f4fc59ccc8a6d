"""User text in matplotlib figures: shown as typed, never parsed as mathtext.

Matplotlib reads text between two ``$`` as mathtext, so a label such as
``run $\\foo$`` (a legend label, a file name used as a title) fails at draw
time with a parse error.  Every piece of user text that goes into a figure
passes through :func:`literal`; ftlab's own labels keep their mathtext.
"""
from __future__ import annotations


def literal(text):
    """``text`` with each ``$`` escaped (``\\$``), so that matplotlib draws
    it as typed; None stays None."""
    if text is None:
        return None
    return str(text).replace("$", r"\$")
