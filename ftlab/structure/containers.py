"""Containers a packing lives in: a cylindrical tube, or a periodic box.

Lengths are in the packing's own units (the file's units); nothing here
converts them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftlab.errors import InputError


@dataclass(frozen=True)
class Cylinder:
    """A vertical tube: the disc of ``radius`` about ``center`` (x, y),
    from ``z_bottom`` (a flat floor) up to ``z_top``.

    Parameters
    ----------
    radius : float
        Inner radius of the tube, length units (> 0).
    z_bottom : float
        Height of the flat floor.
    z_top : float or None
        Height of a lid. ``None`` (the usual case for a pile) means an open top:
        see ``voronoi_cells(top=...)`` for how the top layer is treated.
    center : (float, float)
        Axis position (x, y).
    """

    radius: float
    z_bottom: float = 0.0
    z_top: float | None = None
    center: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        r = float(self.radius)
        if not np.isfinite(r) or r <= 0:
            raise InputError(f"Cylinder: radius must be a positive finite length, got {self.radius!r}")
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "z_bottom", float(self.z_bottom))
        if self.z_top is not None:
            zt = float(self.z_top)
            if not zt > self.z_bottom:
                raise InputError(f"Cylinder: z_top ({zt}) must be above z_bottom ({self.z_bottom})")
            object.__setattr__(self, "z_top", zt)
        c = tuple(float(v) for v in self.center)
        if len(c) != 2:
            raise InputError(f"Cylinder: center must be (x, y), got {self.center!r}")
        object.__setattr__(self, "center", c)

    def volume(self, z_top: float | None = None) -> float:
        """pi R^2 (z_top - z_bottom), with the lid ``z_top`` (or the given one)."""
        zt = self.z_top if z_top is None else z_top
        if zt is None:
            raise InputError("Cylinder.volume: the tube has an open top; give z_top")
        return float(np.pi * self.radius**2 * (zt - self.z_bottom))


@dataclass(frozen=True)
class PeriodicBox:
    """A box from corner ``lo`` to corner ``hi``, periodic along the axes
    flagged in ``periodic`` (default all three) and closed by flat walls on the
    others (e.g. ``periodic=(True, True, False)``: a floor and a lid in z)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    periodic: tuple[bool, bool, bool] = (True, True, True)

    def __post_init__(self):
        lo = np.asarray(self.lo, dtype=float).reshape(-1)
        hi = np.asarray(self.hi, dtype=float).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise InputError(f"PeriodicBox: lo and hi must be 3-vectors, got {self.lo!r}, {self.hi!r}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise InputError(f"PeriodicBox: need finite hi > lo on every axis, got lo={lo}, hi={hi}")
        object.__setattr__(self, "lo", tuple(lo.tolist()))
        object.__setattr__(self, "hi", tuple(hi.tolist()))
        per = tuple(bool(p) for p in self.periodic)
        if len(per) != 3:
            raise InputError(f"PeriodicBox: periodic must be 3 flags, got {self.periodic!r}")
        object.__setattr__(self, "periodic", per)

    @property
    def lengths(self) -> np.ndarray:
        return np.asarray(self.hi) - np.asarray(self.lo)

    def volume(self) -> float:
        return float(np.prod(self.lengths))
