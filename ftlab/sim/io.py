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


def write_xyz(path: str | os.PathLike, state: State, *, fmt: str = "lammps") -> None:
    """Text export of positions, radii, kinds, velocities.

    ``fmt="lammps"``: a LAMMPS text dump (``ITEM: ATOMS id type x y z radius
    vx vy vz``; type = kind + 1), read by OVITO, ParaView and `ftlab voronoi`.
    ``fmt="xyz"``: extended XYZ with ``Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3``.
    Lengths in m.
    """
    s = state
    lo = s.pos.min(axis=0) - s.radius.max() if s.n else np.zeros(3)
    hi = s.pos.max(axis=0) + s.radius.max() if s.n else np.ones(3)
    cols = np.column_stack([s.pos, s.radius, s.vel])
    if fmt == "lammps":
        out = [f"ITEM: TIMESTEP\n{s.step}\nITEM: NUMBER OF ATOMS\n{s.n}\nITEM: BOX BOUNDS ff ff ff\n"]
        out += [f"{lo[c]:.10g} {hi[c]:.10g}\n" for c in range(3)]
        out.append("ITEM: ATOMS id type x y z radius vx vy vz\n")
        out += [f"{i} {k + 1} " + " ".join(f"{v:.10g}" for v in row) + "\n"
                for i, k, row in zip(s.id, s.kind, cols)]
    elif fmt == "xyz":
        L = hi - lo
        out = [f"{s.n}\n", f'Lattice="{L[0]:.10g} 0 0 0 {L[1]:.10g} 0 0 0 {L[2]:.10g}" '
               f'Origin="{lo[0]:.10g} {lo[1]:.10g} {lo[2]:.10g}" '
               f"Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3 Time={s.time:.10g}\n"]
        names = ("G", "V", "K2", "K3")
        out += [f"{names[k] if k < 4 else 'K' + str(k)} " + " ".join(f"{v:.10g}" for v in row) + "\n"
                for k, row in zip(s.kind, cols)]
    else:
        raise InputError(f"write_xyz: fmt {fmt!r}, expected 'lammps' or 'xyz'")
    atomic_write_text(path, "".join(out))
