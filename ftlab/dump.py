"""Particle text formats other tools read and write: LAMMPS/LIGGGHTS dumps
(multi-frame, gzipped), extended XYZ, legacy VTK.

One reader per format, returning a :class:`Frame` (named columns, the box);
``ftlab.structure.io`` (packings) and ``ftlab.sim.io`` (states) build on it.
Writers take plain arrays. Lengths are in the file's units throughout.
Reading never executes anything from the file.
"""
from __future__ import annotations

import gzip
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftlab.errors import InputError

__all__ = ["Frame", "read_dump", "read_xyz", "read_frame", "dump_text", "xyz_text", "vtk_text"]


@dataclass(frozen=True)
class Frame:
    """One frame of a particle file.

    Attributes
    ----------
    columns : tuple of str
        Per-atom column names (``id``, ``type``, ``x``, ``y``, ``z``,
        ``radius``, ``vx``, ...; extended XYZ properties are named the same
        way: ``pos`` -> x y z, ``velo`` -> vx vy vz).
    data : ndarray (N, len(columns)) float64
        The numeric columns, rows in file order.
    box : ((xlo, xhi), (ylo, yhi), (zlo, zhi)) or None
        The file's box bounds (a dump's, or an extended XYZ orthogonal lattice).
    pbc : (bool, bool, bool)
        Periodic axes (``pp`` in a dump's BOX BOUNDS line).
    timestep : int
        The dump's timestep (extended XYZ: the ``Step`` key, else the frame index).
    index, n_frames : int
        Which frame of the file this is (0-based) and how many there are.
    species : ndarray (N,) of str or None
        Extended XYZ species names.
    source : str
        The path read.
    """

    columns: tuple
    data: np.ndarray
    box: tuple | None
    pbc: tuple
    timestep: int
    index: int
    n_frames: int
    species: np.ndarray | None = None
    source: str = ""

    @property
    def n(self) -> int:
        """Number of atoms."""
        return int(self.data.shape[0])

    def has(self, *names: str) -> bool:
        """Whether every column in ``names`` is present."""
        return all(c in self.columns for c in names)

    def col(self, name: str) -> np.ndarray:
        """Column ``name`` (N,), or InputError listing the columns found."""
        if name not in self.columns:
            raise InputError(f"{self.source}: frame {self.index}: no column '{name}'; "
                             f"columns found: {' '.join(self.columns)}")
        return self.data[:, self.columns.index(name)]

    def positions(self) -> np.ndarray:
        """(N, 3) centres: x y z, unwrapped xu yu zu, or scaled xs ys zs mapped into the box."""
        for names in (("x", "y", "z"), ("xu", "yu", "zu"), ("xs", "ys", "zs")):
            if self.has(*names):
                pos = np.column_stack([self.col(c) for c in names])
                if names[0] == "xs":
                    if self.box is None:
                        raise InputError(f"{self.source}: scaled coordinates (xs ys zs) need the box bounds")
                    lo = np.array([b[0] for b in self.box])
                    hi = np.array([b[1] for b in self.box])
                    pos = lo + pos * (hi - lo)
                return np.ascontiguousarray(pos)
        raise InputError(f"{self.source}: no x y z columns; columns found: {' '.join(self.columns)}")

    def radii(self) -> np.ndarray:
        """(N,) radii, from ``radius`` or half of ``diameter``."""
        if self.has("radius"):
            return self.col("radius").copy()
        if self.has("diameter"):
            return 0.5 * self.col("diameter")
        raise InputError(f"{self.source}: no 'radius' or 'diameter' column; columns found: {' '.join(self.columns)}")

    def ids(self) -> np.ndarray:
        """(N,) int64 atom ids (``id`` column, else 0..N-1 in file order)."""
        return self.col("id").astype(np.int64) if self.has("id") else np.arange(self.n, dtype=np.int64)

    def vectors(self, names) -> np.ndarray | None:
        """(N, 3) of three columns (e.g. ``("vx", "vy", "vz")``), or None if absent."""
        return np.column_stack([self.col(c) for c in names]) if self.has(*names) else None


# ----------------------------------------------------------------- reading
def _lines(path: Path) -> list[str]:
    """All lines of a text file, gunzipped when it is gzip (by content, not name)."""
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    with open(path, "rb") as f:
        gz = f.read(2) == b"\x1f\x8b"
    try:
        if gz:
            with gzip.open(path, "rt", errors="replace") as f:
                return f.read().splitlines()
        with open(path, "r", errors="replace") as f:
            return f.read().splitlines()
    except (OSError, EOFError) as exc:  # truncated gzip: EOFError
        raise InputError(f"{path}: unreadable{' gzip' if gz else ''} file ({exc})") from None


def _pick(starts: list[int], frame: int | None, path: Path, what: str) -> int:
    n = len(starts)
    if frame is None:
        if n > 1:
            warnings.warn(f"{path}: {n} frames; reading the last one (choose another with --frame K, "
                          f"0-based, negative from the end)", UserWarning, stacklevel=3)
        return n - 1
    k = int(frame)
    if not -n <= k < n:
        raise InputError(f"{path}: --frame {frame}: the {what} has {n} frame(s) (0..{n - 1}, or -1 for the last)")
    return k % n


def _check_ids(ids: np.ndarray, path: Path, k: int) -> None:
    uniq, counts = np.unique(ids, return_counts=True)
    if len(uniq) < len(ids):
        dup = uniq[counts > 1]
        raise InputError(f"{path}: frame {k}: atom id {int(dup[0])} appears {int(counts[counts > 1][0])} times "
                         f"({len(dup)} duplicated id(s) among {len(ids)} atoms); each atom needs its own id "
                         f"(a dump of several frames needs an 'ITEM: TIMESTEP' line before each)")


def read_dump(path, frame: int | None = None) -> Frame:
    """Read one frame of a LAMMPS/LIGGGHTS text dump (``dump custom``/``atom``).

    Parameters
    ----------
    path : str or Path
        The dump; gzipped (``.dump.gz``) or plain, several frames or one.
    frame : int, optional
        0-based frame index, negative from the end. Default: the last frame,
        with a warning when the file holds several.

    Returns
    -------
    Frame
        Its columns as named by the ``ITEM: ATOMS`` line, in file order.

    Raises
    ------
    InputError
        Not a dump, a truncated frame, a frame index out of range, duplicate
        atom ids within the frame.
    """
    path = Path(path)
    lines = _lines(path)
    starts = [i for i, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP")]
    if not starts:
        raise InputError(f"{path}: not a LAMMPS/LIGGGHTS text dump (no 'ITEM: TIMESTEP' line)")
    k = _pick(starts, frame, path, "dump")
    end = starts[k + 1] if k + 1 < len(starts) else len(lines)
    body = lines[starts[k]:end]
    try:
        timestep = int(body[1].split()[0])
    except (IndexError, ValueError):
        raise InputError(f"{path}: frame {k}: bad line after 'ITEM: TIMESTEP'") from None
    n = header = at = None
    box, pbc = None, (False, False, False)
    for i, ln in enumerate(body):
        if ln.startswith("ITEM: NUMBER OF ATOMS"):
            try:
                n = int(body[i + 1].split()[0])
            except (IndexError, ValueError):
                raise InputError(f"{path}: frame {k}: bad 'ITEM: NUMBER OF ATOMS' line") from None
        elif ln.startswith("ITEM: BOX BOUNDS"):
            flags = ln.split()[3:]
            try:
                box = tuple(tuple(float(v) for v in body[i + 1 + c].split()[:2]) for c in range(3))
            except (IndexError, ValueError):
                raise InputError(f"{path}: frame {k}: bad box bounds under 'ITEM: BOX BOUNDS'") from None
            flags = [f for f in flags if f not in ("xy", "xz", "yz", "abc", "origin")]
            if len(flags) >= 3:
                pbc = tuple(fl == "pp" for fl in flags[-3:])
        elif ln.startswith("ITEM: ATOMS"):
            header, at = tuple(ln.split()[2:]), i + 1
            break
    if header is None or n is None:
        raise InputError(f"{path}: frame {k} lacks 'ITEM: NUMBER OF ATOMS' or 'ITEM: ATOMS' lines")
    rows = body[at:at + n]
    if len(rows) < n:
        raise InputError(f"{path}: frame {k}: {len(rows)} atom lines, the frame says {n} (truncated file?)")
    try:
        data = np.loadtxt(rows, ndmin=2) if n else np.zeros((0, len(header)))
    except ValueError as exc:
        raise InputError(f"{path}: frame {k}: unreadable atom line ({exc})") from None
    if data.shape[1] < len(header):
        raise InputError(f"{path}: frame {k}: atom lines have {data.shape[1]} values, "
                         f"'ITEM: ATOMS' names {len(header)} columns")
    fr = Frame(header, data[:, :len(header)], box, pbc, timestep, k, len(starts), source=str(path))
    _check_ids(fr.ids(), path, k)
    return fr


_KV = re.compile(r'(\w+)=("[^"]*"|\S+)')
#: extended XYZ property -> column names
_XYZ_NAMES = {"pos": ("x", "y", "z"), "velo": ("vx", "vy", "vz"), "omega": ("omegax", "omegay", "omegaz")}


def read_xyz(path, frame: int | None = None) -> Frame:
    """Read one frame of an extended XYZ file (ftlab's export, OVITO's, ASE's).

    The comment line's ``Properties=name:type:count:...`` names the columns
    (``pos`` -> x y z, ``velo`` -> vx vy vz, ``radius``, ``id``, ...; species
    ``S`` columns are kept as strings in ``Frame.species``); an orthogonal
    ``Lattice`` with ``Origin`` gives the box. Plain XYZ (no Properties):
    ``species x y z``. Multi-frame files: ``frame`` as in :func:`read_dump`.

    Raises
    ------
    InputError
        A bad count line, a truncated frame, an unknown property type,
        a frame index out of range, duplicate ids.
    """
    path = Path(path)
    lines = _lines(path)
    starts, i = [], 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        try:
            n = int(lines[i].split()[0])
        except ValueError:
            raise InputError(f"{path}: line {i + 1}: expected the atom count of an XYZ frame, "
                             f"got {lines[i][:40]!r}") from None
        starts.append(i)
        i += n + 2
    if not starts:
        raise InputError(f"{path}: empty XYZ file")
    k = _pick(starts, frame, path, "XYZ file")
    s = starts[k]
    n = int(lines[s].split()[0])
    kv = {m.group(1): m.group(2).strip('"') for m in _KV.finditer(lines[s + 1] if s + 1 < len(lines) else "")}
    rows = [ln.split() for ln in lines[s + 2:s + 2 + n]]
    if len(rows) < n:
        raise InputError(f"{path}: frame {k}: {len(rows)} atom lines, the count line says {n}")
    props = kv.get("Properties", "species:S:1:pos:R:3").split(":")
    if len(props) % 3:
        raise InputError(f"{path}: frame {k}: Properties={kv['Properties']!r} is not name:type:count triples")
    cols, numeric, species, c = [], [], None, 0
    for name, typ, cnt in zip(props[0::3], props[1::3], props[2::3]):
        cnt = int(cnt)
        if typ == "S":
            if name == "species":
                species = np.array([r[c] for r in rows])
        elif typ in ("R", "I", "L"):
            names = _XYZ_NAMES.get(name, (name,) if cnt == 1 else tuple(f"{name}{j}" for j in range(cnt)))
            cols += list(names)
            numeric += list(range(c, c + cnt))
        else:
            raise InputError(f"{path}: frame {k}: property '{name}' has type {typ!r}; expected R, I, L or S")
        c += cnt
    try:
        data = np.array([[float(r[j]) for j in numeric] for r in rows], float).reshape(n, len(numeric))
    except (ValueError, IndexError) as exc:
        raise InputError(f"{path}: frame {k}: unreadable atom line ({exc})") from None
    box = None
    if "Lattice" in kv:
        L = np.array(kv["Lattice"].split(), float).reshape(3, 3)
        o = np.array(kv.get("Origin", "0 0 0").split(), float)
        if np.allclose(L, np.diag(np.diag(L))):
            box = tuple((float(o[a]), float(o[a] + L[a, a])) for a in range(3))
    pbc = tuple(v == "T" for v in kv.get("pbc", "F F F").split()[:3]) if "pbc" in kv else (False,) * 3
    step = int(float(kv.get("Step", k)))
    fr = Frame(tuple(cols), data, box, pbc, step, k, len(starts), species, str(path))
    if fr.has("id"):
        _check_ids(fr.ids(), path, k)
    return fr


def read_frame(path, frame: int | None = None) -> Frame:
    """:func:`read_xyz` for ``.xyz``/``.extxyz`` (gzipped too), else :func:`read_dump`."""
    name = Path(path).name.lower()
    if name.endswith((".xyz", ".extxyz", ".xyz.gz", ".extxyz.gz")):
        return read_xyz(path, frame)
    return read_dump(path, frame)


# ----------------------------------------------------------------- writing
def _box(pos, radius):
    if len(pos):
        return pos.min(axis=0) - radius.max(), pos.max(axis=0) + radius.max()
    return np.zeros(3), np.ones(3)


def _num(a) -> np.ndarray:
    return np.asarray(a, float).reshape(len(a), -1)


def dump_text(ids, types, pos, radius, *, vel=None, timestep: int = 0, box=None, extra=None) -> str:
    """One frame of a LAMMPS text dump (``ITEM: ATOMS id type x y z radius
    [vx vy vz] [extra...]``), as OVITO, ParaView and :func:`read_dump` read it.

    Parameters
    ----------
    ids, types : (N,) int
    pos : (N, 3) float, radius : (N,) float
        Lengths in the units wanted in the file (ftlab: m).
    vel : (N, 3) float, optional
    timestep : int
    box : ((lo, hi),) * 3, optional
        Default: the particles' bounding box grown by the largest radius (``ff``).
    extra : dict name -> (N,) array, optional
        More per-atom columns.
    """
    pos, radius = np.asarray(pos, float), np.asarray(radius, float)
    lo, hi = _box(pos, radius) if box is None else (np.array([b[0] for b in box]), np.array([b[1] for b in box]))
    names = ["x", "y", "z", "radius"] + (["vx", "vy", "vz"] if vel is not None else []) + list(extra or {})
    cols = [pos, _num(radius)] + ([_num(vel)] if vel is not None else []) + [_num(v) for v in (extra or {}).values()]
    vals = np.hstack(cols) if len(pos) else np.zeros((0, len(names)))
    out = [f"ITEM: TIMESTEP\n{int(timestep)}\nITEM: NUMBER OF ATOMS\n{len(pos)}\nITEM: BOX BOUNDS ff ff ff\n"]
    out += [f"{lo[c]:.10g} {hi[c]:.10g}\n" for c in range(3)]
    out.append("ITEM: ATOMS id type " + " ".join(names) + "\n")
    out += [f"{int(i)} {int(t)} " + " ".join(f"{v:.10g}" for v in row) + "\n" for i, t, row in zip(ids, types, vals)]
    return "".join(out)


def xyz_text(species, pos, radius, *, ids=None, kinds=None, vel=None, comment: dict | None = None) -> str:
    """One frame of extended XYZ (``Properties=species:S:1:pos:R:3:radius:R:1
    [:velo:R:3][:id:I:1][:kind:I:1]``, ``Lattice``/``Origin`` = the bounding
    box), as OVITO and :func:`read_xyz` read it. ``comment``: more
    ``key=value`` pairs (e.g. ``Time``, ``Step``)."""
    pos, radius = np.asarray(pos, float), np.asarray(radius, float)
    lo, hi = _box(pos, radius)
    L = hi - lo
    props = "species:S:1:pos:R:3:radius:R:1" + (":velo:R:3" if vel is not None else "") + \
        (":id:I:1" if ids is not None else "") + (":kind:I:1" if kinds is not None else "")
    head = (f'Lattice="{L[0]:.10g} 0 0 0 {L[1]:.10g} 0 0 0 {L[2]:.10g}" '
            f'Origin="{lo[0]:.10g} {lo[1]:.10g} {lo[2]:.10g}" Properties={props}')
    for key, v in (comment or {}).items():
        head += f" {key}={v:.10g}" if isinstance(v, float) else f" {key}={v}"
    vals = [pos, _num(radius)] + ([_num(vel)] if vel is not None else [])
    vals = np.hstack(vals) if len(pos) else np.zeros((0, 4))
    ints = [np.asarray(a, np.int64) for a in (ids, kinds) if a is not None]
    tail = ["".join(f" {int(v)}" for v in row) for row in zip(*ints)] if ints else [""] * len(pos)
    out = [f"{len(pos)}\n{head}\n"]
    out += [f"{s} " + " ".join(f"{v:.10g}" for v in row) + t + "\n" for s, row, t in zip(species, vals, tail)]
    return "".join(out)


def vtk_text(pos, *, point_data: dict, title: str = "ftlab particles") -> str:
    """A legacy ASCII VTK unstructured grid of vertices, one per particle,
    with per-point arrays (ParaView: Glyph filter, sphere, scale by ``radius``;
    meshio and pyvista read it).

    Parameters
    ----------
    pos : (N, 3) float
    point_data : dict name -> (N,) or (N, 3) array
        Scalars (integer arrays are written as ``int``, others ``double``) or vectors.
    """
    pos = np.asarray(pos, float)
    n = len(pos)
    out = ["# vtk DataFile Version 3.0\n", title.replace("\n", " ")[:255] + "\n", "ASCII\n",
           "DATASET UNSTRUCTURED_GRID\n", f"POINTS {n} double\n"]
    out += [f"{p[0]:.10g} {p[1]:.10g} {p[2]:.10g}\n" for p in pos]
    out.append(f"CELLS {n} {2 * n}\n")
    out += [f"1 {i}\n" for i in range(n)]
    out.append(f"CELL_TYPES {n}\n" + "1\n" * n)  # VTK_VERTEX
    out.append(f"POINT_DATA {n}\n")
    for name, a in point_data.items():
        a = np.asarray(a)
        if a.ndim == 2:
            out.append(f"VECTORS {name} double\n")
            out += [f"{v[0]:.10g} {v[1]:.10g} {v[2]:.10g}\n" for v in a]
        else:
            integer = np.issubdtype(a.dtype, np.integer)
            out.append(f"SCALARS {name} {'int' if integer else 'double'} 1\nLOOKUP_TABLE default\n")
            out += [f"{int(v)}\n" if integer else f"{v:.10g}\n" for v in a]
    return "".join(out)

