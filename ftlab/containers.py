"""The container a packing lives in: a vertical tube, a box, or free space.

One frozen type for the three stages that need it: the scene's
``[container]`` table (`ftlab.sim.scene`), the DEM engine's walls
(`ftlab.sim.params.Params`: `Container.planes`, `Container.cyl_r`,
`Container.box_array`) and the Voronoi cells (`ftlab.structure.voronoi_cells`:
the axis, floor, lid or box corners; `Container.volume`). Lengths are in the
caller's units (SI in the engine, the file's units in ``ftlab.structure``);
nothing here converts them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ftlab.errors import InputError

#: the fields each kind uses; the others must keep their defaults
USES = {"cylinder": ("radius", "center", "bottom", "lid"),
        "box": ("lo", "hi", "periodic", "bottom", "lid"),
        "none": ()}


def _floats(value, n, name, what):
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        out = ()
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise InputError(f"container: {name} must be {what} of finite numbers, got {value!r}")
    return out


def _height(value, name):
    if value is None:
        return None
    h = float(value)
    if not math.isfinite(h):
        raise InputError(f"container: {name} must be a finite height or None, got {value!r}")
    return h


@dataclass(frozen=True)
class Container:
    """Where the particles live.

    ``kind="cylinder"``: a vertical tube of inner ``radius`` about the axis
    through ``center`` (x, y), with a flat floor at z = ``bottom`` and a
    flat lid at z = ``lid`` (None: open). ``kind="box"``: the box from corner
    ``lo`` to corner ``hi``, periodic along the axes flagged in ``periodic``
    and closed by flat walls on the others (for z, ``bottom`` / ``lid``
    replace the faces at lo_z / hi_z when given). ``kind="none"``: free space.
    Build one with `Container.cylinder`, `Container.box` or `Container.free`;
    a field the kind does not use must keep its default.

    The DEM engine takes the tube's axis at the origin and the box from the
    origin, and refuses any other (`ftlab.sim.params.Params`).
    """

    kind: str
    radius: float = 0.0
    center: tuple[float, float] = (0.0, 0.0)
    bottom: float | None = None
    lid: float | None = None
    lo: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hi: tuple[float, float, float] = (0.0, 0.0, 0.0)
    periodic: tuple[bool, bool, bool] = (False, False, False)

    def __post_init__(self):
        if self.kind not in USES:
            raise InputError(f"container: kind {self.kind!r}, expected 'cylinder', 'box' or 'none'")
        for f in fields(self):
            if f.name != "kind" and f.name not in USES[self.kind] and getattr(self, f.name) != f.default:
                raise InputError(f"container: {f.name} does not apply to kind {self.kind!r}; leave it out")
        put = object.__setattr__
        if self.kind == "cylinder":
            r = float(self.radius)
            if not (math.isfinite(r) and r > 0):
                raise InputError(f"container: radius must be a positive finite length, got {self.radius!r}")
            put(self, "radius", r)
            put(self, "center", _floats(self.center, 2, "center", "(x, y)"))
        if self.kind == "box":
            lo = _floats(self.lo, 3, "lo", "a 3-vector")
            hi = _floats(self.hi, 3, "hi", "a 3-vector")
            if not all(h > low for low, h in zip(lo, hi)):
                raise InputError(f"container: need hi > lo on every axis, got lo={lo}, hi={hi}")
            per = tuple(bool(p) for p in self.periodic)
            if len(per) != 3:
                raise InputError(f"container: periodic must be 3 flags, got {self.periodic!r}")
            put(self, "lo", lo)
            put(self, "hi", hi)
            put(self, "periodic", per)
        put(self, "bottom", _height(self.bottom, "bottom"))
        put(self, "lid", _height(self.lid, "lid"))
        if self.bottom is not None and self.lid is not None and not self.lid > self.bottom:
            raise InputError(f"container: lid ({self.lid}) must be above bottom ({self.bottom})")

    @classmethod
    def cylinder(cls, radius: float, bottom: float | None = 0.0, lid: float | None = None,
                 center=(0.0, 0.0)) -> "Container":
        """A vertical tube of ``radius`` about ``center``, floor at ``bottom``, lid at ``lid`` (None: open)."""
        return cls("cylinder", radius=radius, center=center, bottom=bottom, lid=lid)

    @classmethod
    def box(cls, lo, hi, periodic=(True, True, True), bottom: float | None = None,
            lid: float | None = None) -> "Container":
        """The box [lo, hi], periodic along the flagged axes, flat walls on the others."""
        return cls("box", lo=lo, hi=hi, periodic=periodic, bottom=bottom, lid=lid)

    @classmethod
    def free(cls) -> "Container":
        """No walls at all."""
        return cls("none")

    def __repr__(self) -> str:
        args = ", ".join(f"{name}={getattr(self, name)!r}" for name in USES[self.kind])
        return f"Container.{'free' if self.kind == 'none' else self.kind}({args})"

    # -------- the engine's view: walls as planes, the tube's radius, the box --------
    def planes(self) -> np.ndarray:
        """(P, 4) inward unit normals and offsets: inside is n.x >= c."""
        pl = []
        if self.kind == "cylinder":
            if self.bottom is not None:
                pl.append((0, 0, 1, self.bottom))
            if self.lid is not None:
                pl.append((0, 0, -1, -self.lid))
        elif self.kind == "box":
            for c in range(3):
                if self.periodic[c]:
                    continue
                lo, hi = self.lo[c], self.hi[c]
                if c == 2:
                    lo = self.bottom if self.bottom is not None else lo
                    hi = self.lid if self.lid is not None else hi
                n = [0.0, 0.0, 0.0]
                n[c] = 1.0
                pl.append((*n, lo))
                n = [0.0, 0.0, 0.0]
                n[c] = -1.0
                pl.append((*n, -hi))
        return np.array(pl, np.float64).reshape(-1, 4)

    @property
    def n_walls(self) -> int:
        """Wall history slots: planes, then the cylinder (always one slot)."""
        return len(self.planes()) + 1

    @property
    def cyl_r(self) -> float:
        """The tube's radius for the wall kernel (0: no tube)."""
        return self.radius if self.kind == "cylinder" else 0.0

    def box_array(self) -> np.ndarray:
        """(3,) box side lengths for the kernels (zeros: not a box)."""
        return self.lengths if self.kind == "box" else np.zeros(3)

    def periodic_array(self) -> np.ndarray:
        """(3,) int64 periodic flags for the kernels (zeros: not a box)."""
        return np.asarray(self.periodic if self.kind == "box" else (0, 0, 0), np.int64)

    # -------- the structure's view --------
    @property
    def lengths(self) -> np.ndarray:
        """(3,) box side lengths hi - lo."""
        return np.asarray(self.hi, np.float64) - np.asarray(self.lo, np.float64)

    def volume(self, z_top: float | None = None) -> float:
        """Cylinder: pi R^2 (top - bottom), top = ``z_top`` or else the lid.
        Box: the product of its lengths (``z_top`` given: hi_z replaced by it)."""
        if self.kind == "box":
            L = self.lengths
            if z_top is not None:
                L[2] = z_top - self.lo[2]
            return float(np.prod(L))
        if self.kind != "cylinder":
            raise InputError("container: free space has no volume")
        zt = self.lid if z_top is None else z_top
        if zt is None or self.bottom is None:
            raise InputError("container: the tube is open (no lid or no floor); give z_top and a bottom")
        return float(np.pi * self.radius**2 * (zt - self.bottom))
