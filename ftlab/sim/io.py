"""Snapshots (.npz, restartable) and text exports that OVITO / ParaView read."""
from __future__ import annotations

import io as _io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from ftlab.errors import InputError, NumericalError
from ftlab.provenance import atomic_write_bytes, atomic_write_text
from ftlab.sim.state import ARRAY_FIELDS, SCALAR_FIELDS, State

FORMAT = "ftlab-snapshot-1"


def save_snapshot(path: str | os.PathLike, state: State, extra: dict | None = None) -> None:
    """Write ``state`` (and JSON-able ``extra`` metadata, or extra arrays
    under keys ``extra_<name>``) atomically to an ``.npz`` file.

    Raises NumericalError rather than write non-finite positions/velocities.
    """
    for name in ("pos", "vel", "omega"):
        a = getattr(state, name)
        if not np.isfinite(a).all():
            raise NumericalError(f"{path}: refusing to write a snapshot with non-finite {name} "
                                 "(the run went unstable; lower time.dt)")
    arrays = {k: getattr(state, k) for k in ARRAY_FIELDS}
    meta = {k: getattr(state, k) for k in SCALAR_FIELDS}
    meta["format"] = FORMAT
    jextra = {}
    for k, v in (extra or {}).items():
        if isinstance(v, np.ndarray):
            arrays["extra_" + k] = v
        else:
            jextra[k] = v
    meta["extra"] = jextra
    arrays["meta_json"] = np.array(json.dumps(meta, default=_jdefault))
    buf = _io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _jdefault(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def load_snapshot(path: str | os.PathLike) -> tuple[State, dict]:
    """Read a snapshot written by `save_snapshot`. Returns (state, extra);
    extra holds the JSON metadata and any ``extra_*`` arrays (prefix removed).
    Never unpickles (``allow_pickle=False``)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: snapshot not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:  # a truncated .npz: BadZipFile
        raise InputError(f"{path}: not an ftlab snapshot (.npz): {exc}") from None
    if "meta_json" not in data:
        raise InputError(f"{path}: not an ftlab snapshot: key 'meta_json' missing")
    meta = json.loads(str(data.pop("meta_json")))
    if meta.get("format") != FORMAT:
        raise InputError(f"{path}: snapshot format {meta.get('format')!r}, expected {FORMAT!r}")
    missing = [k for k in ARRAY_FIELDS if k not in data]
    if missing:
        raise InputError(f"{path}: snapshot lacks arrays {missing}")
    kw = {k: data[k] for k in ARRAY_FIELDS}
    kw.update({k: meta[k] for k in SCALAR_FIELDS})
    extra = dict(meta.get("extra", {}))
    extra.update({k[6:]: v for k, v in data.items() if k.startswith("extra_")})
    return State(**kw), extra


#: extended XYZ species of each particle kind (0 grain, 1 void)
SPECIES = ("G", "V")


def _species(kind):
    return [SPECIES[k] if 0 <= k < len(SPECIES) else f"K{k}" for k in kind]


def write_xyz(path: str | os.PathLike, state: State, *, fmt: str = "lammps") -> None:
    """Text export of positions, radii, kinds, velocities (lengths in m).

    ``fmt="lammps"``: a LAMMPS text dump (``ITEM: ATOMS id type x y z radius
    vx vy vz``; type = kind + 1), read by OVITO, ParaView and `ftlab voronoi`.
    ``fmt="xyz"``: extended XYZ with
    ``Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3:id:I:1:kind:I:1``
    (species G = grain, V = void), read back by :func:`read_state`.
    """
    from ftlab.dump import dump_text, xyz_text

    s = state
    if fmt == "lammps":
        text = dump_text(s.id, s.kind + 1, s.pos, s.radius, vel=s.vel, timestep=s.step)
    elif fmt == "xyz":
        text = xyz_text(_species(s.kind), s.pos, s.radius, ids=s.id, kinds=s.kind, vel=s.vel,
                        comment={"Time": float(s.time), "Step": int(s.step)})
    else:
        raise InputError(f"write_xyz: fmt {fmt!r}, expected 'lammps' or 'xyz'")
    atomic_write_text(path, text)


def read_state(path: str | os.PathLike, *, density: float = 2500.0, frame: int | None = None) -> State:
    """A State from any particle file ftlab reads: an ftlab snapshot
    (``.npz``), a LAMMPS/LIGGGHTS text dump (plain or gzipped, one frame or
    several) or an extended XYZ file (ftlab's export).

    Parameters
    ----------
    path : str or Path
        Lengths in m (SI), velocities in m/s, angular velocities in rad/s.
    density : float
        Grain density (kg/m^3) for files without a ``mass`` column.
    frame : int, optional
        Frame of a multi-frame file (0-based, negative from the end);
        default the last, with a warning when there are several.

    Returns
    -------
    State
        Particles in id order; kind from a ``kind`` column or the XYZ
        species (V = void), else 0 (grains); velocities and angular
        velocities where the file has ``vx vy vz`` / ``omegax omegay
        omegaz``, else zero; contact histories empty (a dump has none);
        ``step`` 0.

    Raises
    ------
    InputError
        An unreadable file, missing columns, duplicate ids, a frame out of range.
    """
    from ftlab.dump import read_frame

    p = Path(path)
    if p.suffix.lower() == ".npz":
        return load_snapshot(p)[0]
    fr = read_frame(p, frame)
    if fr.n == 0:
        raise InputError(f"{p}: frame {fr.index} holds no atoms")
    order = np.argsort(fr.ids(), kind="stable")
    pos, rad = fr.positions()[order], fr.radii()[order]
    if not (rad > 0).all():
        raise InputError(f"{p}: every radius must be > 0 (m); found {rad.min():g}")
    if fr.has("kind"):
        kind = fr.col("kind").astype(np.int64)[order]
    elif fr.species is not None:
        kind = (fr.species == SPECIES[1]).astype(np.int64)[order]
    else:
        kind = 0
    vel, om = fr.vectors(("vx", "vy", "vz")), fr.vectors(("omegax", "omegay", "omegaz"))
    st = State.spheres(pos, rad, density, kind=kind, vel=None if vel is None else vel[order],
                       omega=None if om is None else om[order])
    if fr.has("mass"):
        st.mass[:] = fr.col("mass")[order]
        st.inertia[:] = 0.4 * st.mass * rad**2
    st.id[:] = fr.ids()[order]
    return st  # step 0: a dump's timestep counts another program's steps


def read_pile(path: str | os.PathLike, scene) -> State:
    """The grains of a starting pile (``freeze_thaw.pile``): an ftlab snapshot,
    a LAMMPS/LIGGGHTS dump or an extended XYZ file (:func:`read_state`),
    grains only (kind 0), masses from the scene's grain density where the
    file has none.

    Raises
    ------
    InputError
        The file's grain radii are not the scene's (``grains.diameter`` / 2,
        within 5 %): a dump in other length units, or the wrong pile.
    """
    st = read_state(path, density=scene.grains.density)
    st = st.select(st.kind == 0)
    if st.n == 0:
        raise InputError(f"{path}: no grains (kind 0) in the pile")
    r = float(np.median(st.radius))
    want = 0.5 * scene.grains.diameter
    if abs(r / want - 1.0) > 0.05:
        raise InputError(f"{path}: the pile's median grain radius is {r:.6g} m, the scene's is {want:.6g} m "
                         "(grains.diameter / 2); convert the file to metres or set grains.diameter")
    return st
