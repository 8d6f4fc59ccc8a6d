"""Reading packings: ftlab snapshots, LAMMPS/LIGGGHTS text dumps, CSV and npz.

Lengths stay in the file's units. Reading never executes anything from the
file (``np.load(allow_pickle=False)``, no eval).
"""
from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftlab.errors import InputError
from ftlab.containers import Container


@dataclass(frozen=True)
class Packing:
    """Grains of one packing and the container they are in.

    ``ids (N,)``, ``positions (N, 3)``, ``radii (N,)`` in the file's length
    units; ``container`` the tube or box (`ftlab.containers.Container`); ``source`` the path;
    ``box`` the file's box bounds ((lo, hi) per axis) when it has one.
    """

    ids: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    container: Container
    source: str = ""
    box: tuple | None = None


def _crop(ids, pos, rad, z_range, path):
    if z_range is None:
        return ids, pos, rad
    z0, z1 = float(z_range[0]), float(z_range[1])
    if not z1 > z0:
        raise InputError(f"{path}: z_range ({z0}, {z1}) must have Z1 > Z0")
    keep = (pos[:, 2] >= z0) & (pos[:, 2] <= z1)
    if not keep.any():
        raise InputError(f"{path}: no grain has its centre in z_range ({z0}, {z1}); "
                         f"centres span z = {pos[:, 2].min():.6g} .. {pos[:, 2].max():.6g}")
    return ids[keep], pos[keep], rad[keep]


def read_packing(path, *, cylinder_radius: float | None = None, z_range=None, z_bottom: float | None = None,
                 z_top: float | None = None, center=None, periodic: bool = False, types=None,
                 frame: int | None = None) -> Packing:
    """Read a packing and build its container.

    Parameters
    ----------
    path : str or Path
        ``.npz``: an ftlab simulation snapshot (arrays ``pos (N,3)``,
        ``radius (N,)``, optional ``kind`` (only kind 0, grains, is kept),
        optional ``id``/``ids``, optional scalar ``cylinder_radius`` or the
        container in the snapshot metadata, else the ``[container]`` table of
        the run's ``scene.toml`` beside the snapshot or one folder up, as
        ``ftlab sim run`` lays out RUN/scene.toml and RUN/snapshots/) or a plain npz with ``pos`` or
        ``positions`` and ``radius``/``radii``/``diameter``.
        ``.csv``: columns x, y, z and radius (or diameter), optional id.
        ``.xyz``/``.extxyz``: extended XYZ. In ftlab's exports (dump or XYZ
        with a ``kind`` column) voids, kind 1, are dropped. Anything else: a LAMMPS/LIGGGHTS text dump, plain or
        gzipped (``ITEM: ATOMS ...`` with x y z (or xu yu zu, xs ys zs) and
        radius or diameter in any column order), one frame or several.
    cylinder_radius : float, optional
        Tube radius; overrides what the file says. Needed for a dump or CSV
        (a dump's box is not a tube) unless ``periodic``.
    z_range : (Z0, Z1), optional
        Keep only grains whose centre is in [Z0, Z1]. The tube's bottom then
        defaults to Z0 and its top to Z1 (a cut, treated as a closed plane).
    z_bottom, z_top : float, optional
        Floor and lid heights; default: the file's (snapshot), else the lowest
        grain bottom min(z - r) and an open top.
    frame : int, optional
        Frame of a multi-frame dump or XYZ file (0-based, negative from the
        end); default the last, with a warning when there are several.
    center : (x, y), optional
        Tube axis; default: the snapshot's, the middle of a dump's x-y box, or (0, 0).
    periodic : bool
        Use the file's box as the container (dumps only), periodic along the axes
        its bounds mark ``pp`` (all three when none is) with flat walls on the
        others. A dump with some ``pp`` axis and no ``cylinder_radius`` is
        treated so without asking.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    meta = {}
    box = None
    suffix = path.suffix.lower()
    if suffix == ".npz":
        ids, pos, rad, meta = _read_npz(path)
        if "cylinder_radius" not in meta:
            meta.update(_scene_container(path))
    elif suffix == ".csv":
        ids, pos, rad, typ = _read_csv(path)
        ids, pos, rad = _keep_types(ids, pos, rad, typ, types, path)
    else:
        ids, pos, rad, box, pbc, typ = _read_dump(path, frame)
        ids, pos, rad = _keep_types(ids, pos, rad, typ, types, path)
        if cylinder_radius is None and any(pbc):
            periodic = True
    ids, pos, rad = _crop(ids, pos, rad, z_range, path)
    if pos.shape[0] == 0:
        raise InputError(f"{path}: no grains in the file")
    if periodic:
        if box is None:
            raise InputError(f"{path}: periodic needs a box; only LAMMPS dumps carry one")
        flags = pbc if any(pbc) else (True, True, True)
        cont = Container.box(tuple(b[0] for b in box), tuple(b[1] for b in box), periodic=flags)
        return Packing(ids, pos, rad, cont, str(path), box)
    R = cylinder_radius if cylinder_radius is not None else meta.get("cylinder_radius")
    if R is None:
        raise InputError(f"{path}: the file does not give the tube radius; pass --cylinder-radius R "
                         f"(in the file's length units; grain radius here {np.median(rad):.4g})")
    if center is None:
        if meta.get("center") is not None:
            center = meta["center"]
        elif box is not None:
            center = (0.5 * (box[0][0] + box[0][1]), 0.5 * (box[1][0] + box[1][1]))
        else:
            center = (0.0, 0.0)
    if z_bottom is None:
        if z_range is not None:
            z_bottom = float(z_range[0])
        elif meta.get("z_bottom") is not None:
            z_bottom = float(meta["z_bottom"])
        else:
            z_bottom = float(np.min(pos[:, 2] - rad))
    if z_top is None:
        if z_range is not None:
            z_top = float(z_range[1])
        elif meta.get("z_top") is not None:
            z_top = float(meta["z_top"])
    cont = Container.cylinder(float(R), bottom=z_bottom, lid=z_top, center=tuple(center))
    return Packing(ids, pos, rad, cont, str(path), box)


def _keep_types(ids, pos, rad, typ, types, path):
    if types is None:
        return ids, pos, rad
    if typ is None:
        raise InputError(f"{path}: types {list(types)} asked for, but the file has no 'type' column")
    keep = np.isin(typ, np.asarray(list(types)))
    if not keep.any():
        raise InputError(f"{path}: no atom of type(s) {list(types)}; types found: {sorted(set(typ.tolist()))}")
    return ids[keep], pos[keep], rad[keep]


def _scene_container(path: Path) -> dict:
    """Tube of an ftlab run from RUN/scene.toml ([container] kind, diameter, bottom, lid_height)."""
    import tomllib
    for cand in (path.parent / "scene.toml", path.parent.parent / "scene.toml"):
        if not cand.is_file():
            continue
        try:
            with open(cand, "rb") as f:
                c = tomllib.load(f).get("container", {})
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f"{cand}: unreadable scene beside the snapshot ({exc})") from None
        if c.get("kind", "cylinder") != "cylinder" or not c.get("diameter"):
            return {}
        out = {"cylinder_radius": 0.5 * float(c["diameter"]), "scene": str(cand)}
        if c.get("bottom", True):
            out["z_bottom"] = 0.0
        if float(c.get("lid_height", 0.0) or 0.0) > 0:
            out["z_top"] = float(c["lid_height"])
        return out
    return {}


def _npz_get(z, names):
    for n in names:
        if n in z:
            return z[n]
    return None


def _read_npz(path):
    try:
        with np.load(path, allow_pickle=False) as f:
            z = {k: f[k] for k in f.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:  # truncated: BadZipFile
        raise InputError(f"{path}: not a readable .npz ({exc})") from None
    pos = _npz_get(z, ("pos", "positions"))
    if pos is None:
        raise InputError(f"{path}: no positions: expected an array 'pos' (N, 3); arrays found: {', '.join(sorted(z))}")
    pos = np.asarray(pos, float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InputError(f"{path}: array 'pos' has shape {pos.shape}, expected (N, 3)")
    rad = _npz_get(z, ("radius", "radii"))
    if rad is None:
        dia = _npz_get(z, ("diameter", "diameters"))
        if dia is None:
            raise InputError(f"{path}: no grain size: expected an array 'radius' (N,) or 'diameter'; "
                             f"arrays found: {', '.join(sorted(z))}")
        rad = 0.5 * np.asarray(dia, float)
    rad = np.asarray(rad, float)
    if rad.ndim > 1 or rad.size not in (1, pos.shape[0]):
        raise InputError(f"{path}: {rad.size} grain sizes for {pos.shape[0]} positions; expected one per grain")
    rad = np.broadcast_to(rad.reshape(-1), (pos.shape[0],)).copy()
    ids = _npz_get(z, ("id", "ids"))
    ids = np.arange(pos.shape[0]) if ids is None else np.asarray(ids).astype(np.int64)
    meta = {}
    if "meta_json" in z:
        try:
            m = json.loads(str(z["meta_json"]))
        except ValueError:
            m = {}
        extra = m.get("extra", {}) if isinstance(m, dict) else {}
        for src in (m, extra):
            if not isinstance(src, dict):
                continue
            c = src.get("container")
            if isinstance(c, dict) and c.get("kind", "cylinder") == "cylinder" and c.get("radius"):
                meta["cylinder_radius"] = float(c["radius"])
                if c.get("bottom") is not None:
                    meta["z_bottom"] = float(c["bottom"])
                if c.get("lid") is not None:
                    meta["z_top"] = float(c["lid"])
            if src.get("cylinder_radius") is not None:
                meta["cylinder_radius"] = float(src["cylinder_radius"])
    for k in ("cylinder_radius", "z_bottom", "z_top"):
        if k in z and np.ndim(z[k]) == 0:
            meta[k] = float(z[k])
    for k in ("extra_cylinder_radius",):
        if k in z and np.ndim(z[k]) == 0:
            meta["cylinder_radius"] = float(z[k])
    kind = _npz_get(z, ("kind",))
    if kind is not None:
        keep = np.asarray(kind) == 0
        pos, rad, ids = pos[keep], rad[keep], ids[keep]
    return ids, np.ascontiguousarray(pos), rad, meta


def _read_csv(path):
    import pandas as pd
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise InputError(f"{path}: not a readable CSV ({first})") from None
    cols = {c.strip().lower(): c for c in df.columns}
    miss = [c for c in ("x", "y", "z") if c not in cols]
    if miss:
        raise InputError(f"{path}: column(s) {', '.join(miss)} missing; columns found: {', '.join(map(str, df.columns))}")

    def num(name, integer=False):
        return _csv_numbers(df[cols[name]], path, cols[name], integer)

    pos = np.column_stack([num("x"), num("y"), num("z")]) if len(df) else np.zeros((0, 3))
    if "radius" in cols:
        rad = num("radius")
    elif "diameter" in cols:
        rad = 0.5 * num("diameter")
    else:
        raise InputError(f"{path}: column 'radius' (or 'diameter') missing; columns found: "
                         f"{', '.join(map(str, df.columns))}")
    ids = num("id", True) if "id" in cols else np.arange(len(df))
    typ = num("type", True) if "type" in cols else None
    if "kind" in cols:
        keep = num("kind", True) == 0
        ids, pos, rad = ids[keep], pos[keep], rad[keep]
        typ = None if typ is None else typ[keep]
    return ids, np.ascontiguousarray(pos), rad, typ


def _csv_numbers(col, path, name, integer):
    """A CSV column of strings as finite floats (or integers), naming the
    line of the first cell that is not one (the header is line 1)."""
    out = np.empty(len(col), dtype=np.int64 if integer else np.float64)
    for i, cell in enumerate(col.tolist()):
        text = str(cell).strip()
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"{path}: column '{name}' line {i + 2}: {text!r} is not a number") from None
        if not np.isfinite(v) or (integer and v != int(v)):
            raise InputError(f"{path}: column '{name}' line {i + 2}: {text!r}; expected a finite "
                             f"{'integer' if integer else 'number'}")
        out[i] = int(v) if integer else v
    return out


def _read_dump(path, frame=None):
    """One frame of a LAMMPS/LIGGGHTS dump or an extended XYZ file, rows sorted by id."""
    from ftlab.dump import read_frame

    fr = read_frame(path, frame)
    ids, pos, rad = fr.ids(), fr.positions(), fr.radii()
    typ = fr.col("type").astype(np.int64) if fr.has("type") else None
    if fr.has("kind"):  # ftlab's exports: kind 0 = grain, 1 = void (dropped, as from a snapshot)
        keep = fr.col("kind") == 0
        ids, pos, rad = ids[keep], pos[keep], rad[keep]
        typ = None if typ is None else typ[keep]
    order = np.argsort(ids, kind="stable")
    return (ids[order], np.ascontiguousarray(pos[order]), rad[order], fr.box, fr.pbc,
            None if typ is None else typ[order])
