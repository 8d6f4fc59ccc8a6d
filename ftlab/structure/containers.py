"""Containers a packing lives in: a cylindrical tube, or a periodic box.

Both are the one container type, `ftlab.containers.Container`; these two
functions keep the structure's names and arguments. Lengths are in the
packing's own units (the file's units); nothing here converts them.
"""
from __future__ import annotations

from ftlab.containers import Container


def Cylinder(radius: float, z_bottom: float = 0.0, z_top: float | None = None,
             center=(0.0, 0.0)) -> Container:
    """A vertical tube: the disc of ``radius`` about ``center`` (x, y),
    from ``z_bottom`` (a flat floor) up to ``z_top``.

    Parameters
    ----------
    radius : float
        Inner radius of the tube, length units (> 0).
    z_bottom : float
        Height of the flat floor (``Container.bottom``).
    z_top : float or None
        Height of a lid (``Container.lid``). ``None`` (the usual case for a
        pile) means an open top: see ``voronoi_cells(top=...)`` for how the
        top layer is treated.
    center : (float, float)
        Axis position (x, y).

    Returns
    -------
    Container
        ``Container.cylinder(radius, bottom=z_bottom, lid=z_top, center=center)``.
    """
    return Container.cylinder(radius, bottom=z_bottom, lid=z_top, center=center)


def PeriodicBox(lo, hi, periodic=(True, True, True)) -> Container:
    """A box from corner ``lo`` to corner ``hi``, periodic along the axes
    flagged in ``periodic`` (default all three) and closed by flat walls on the
    others (e.g. ``periodic=(True, True, False)``: a floor and a lid in z).
    Returns ``Container.box(lo, hi, periodic)``."""
    return Container.box(lo, hi, periodic=periodic)
