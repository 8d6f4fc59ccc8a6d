"""``ftlab export``: snapshots and runs as files OVITO and ParaView open.

A snapshot (ftlab ``.npz``, a dump, an extended XYZ file) becomes one file;
a run folder (``RUN/snapshots/cycle_NNN.npz``) one file per cycle,
``OUT/cycle_NNN.<ext>``, a numbered series both viewers load as an
animation. ``--with-voids`` exports the frozen states instead
(``RUN/snapshots/frozen_NNN.npz``: grains and voids at full dilation, written
when the scene sets ``freeze_thaw.write_frozen = true``) as
``OUT/frozen_NNN.<ext>``. Formats (lengths in m):

* ``lammps``: LAMMPS text dump ``ITEM: ATOMS id type x y z radius vx vy vz
  kind`` (type = kind + 1: 1 grain, 2 void);
* ``xyz``: extended XYZ, ``species`` G/V, ``radius``, ``velo``, ``id``, ``kind``;
* ``vtk``: legacy VTK unstructured grid of vertices with ``radius``, ``id``,
  ``kind``, ``velocity`` (ParaView: Glyph, sphere, scale by radius).
"""
from __future__ import annotations

import re
from pathlib import Path

FORMATS = {"lammps": ".dump", "xyz": ".xyz", "vtk": ".vtk"}

__all__ = ["export_particles", "parse_cycles", "FORMATS", "register"]


def parse_cycles(spec: str | None, available: list[int]) -> list[int]:
    """Cycles named by ``spec`` among ``available``.

    ``spec``: ``None``/``"all"``, ``"last"``, or a comma list of numbers and
    ranges (``"0,5,10-20"``, ranges inclusive).

    Raises
    ------
    InputError
        A malformed spec, or a cycle the run does not have.
    """
    from ftlab.errors import InputError

    if not available:
        return []
    if spec is None or spec.strip() == "all":
        return sorted(available)
    if spec.strip() == "last":
        return [max(available)]
    want = set()
    for part in spec.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not m:
            raise InputError(f"--cycles {spec!r}: expected 'all', 'last' or numbers and ranges such as 0,5,10-20")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) else a
        if b < a:
            raise InputError(f"--cycles {spec!r}: range {a}-{b} runs backwards")
        want.update(range(a, b + 1))
    missing = sorted(want - set(available))
    if missing:
        raise InputError(f"--cycles {spec!r}: cycle {missing[0]} is not in the run; "
                         f"it has {_ranges(sorted(available))}")
    return sorted(want)


def _ranges(v: list[int]) -> str:
    out, i = [], 0
    while i < len(v):
        j = i
        while j + 1 < len(v) and v[j + 1] == v[j] + 1:
            j += 1
        out.append(str(v[i]) if i == j else f"{v[i]}-{v[j]}")
        i = j + 1
    return ",".join(out)


def _text(state, fmt: str, title: str) -> str:
    from ftlab.dump import dump_text, vtk_text, xyz_text
    from ftlab.sim.io import _species

    s = state
    if fmt == "lammps":
        return dump_text(s.id, s.kind + 1, s.pos, s.radius, vel=s.vel, timestep=s.step, extra={"kind": s.kind})
    if fmt == "xyz":
        return xyz_text(_species(s.kind), s.pos, s.radius, ids=s.id, kinds=s.kind, vel=s.vel,
                        comment={"Time": float(s.time), "Step": int(s.step)})
    return vtk_text(s.pos, point_data={"radius": s.radius, "id": s.id.astype("int64"),
                                       "kind": s.kind.astype("int64"), "velocity": s.vel}, title=title)


def _write(path: Path, text: str) -> None:
    from ftlab.errors import InputError
    from ftlab.provenance import atomic_write_text

    if path.exists() and path.read_text(errors="replace") != text:
        raise InputError(f"{path}: exists and holds something else; choose another --out")
    atomic_write_text(path, text)


def _snapshots(run: Path, prefix: str) -> dict[int, Path]:
    found = {}
    for p in (run / "snapshots").glob(f"{prefix}_*.npz"):
        m = re.fullmatch(rf"{prefix}_(\d+)\.npz", p.name)
        if m:
            found[int(m.group(1))] = p
    return found


def export_particles(source, out, *, fmt: str = "lammps", cycles: str | None = None, with_voids: bool = False,
           frame: int | None = None) -> list[Path]:
    """Write a snapshot or a run's cycles in a format other tools read.

    Parameters
    ----------
    source : str or Path
        A run folder (``RUN/snapshots/cycle_NNN.npz``), or one snapshot:
        ftlab ``.npz``, LAMMPS/LIGGGHTS dump (``.gz`` too), extended XYZ.
    out : str or Path
        Output folder (created); nothing is written elsewhere.
    fmt : {"lammps", "xyz", "vtk"}
    cycles : str, optional
        For a run: ``"all"`` (default), ``"last"``, or ``"0,5,10-20"``.
    with_voids : bool
        Export the frozen states (grains and voids at full dilation) of a
        run, ``RUN/snapshots/frozen_NNN.npz``; for one snapshot, keep its
        voids (kind 1). Without it only grains (kind 0) are exported.
    frame : int, optional
        Frame of a multi-frame dump or XYZ source.

    Returns
    -------
    list of Path
        The files written, in cycle order.

    Raises
    ------
    InputError
        Unknown format, a missing source or cycle, a run without frozen
        states for ``with_voids`` (the message names the scene key), an
        existing different file under ``out``.
    """
    from ftlab.errors import InputError
    from ftlab.sim.io import load_snapshot, read_state

    if fmt not in FORMATS:
        raise InputError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    src, out = Path(source), Path(out)
    ext = FORMATS[fmt]
    jobs = []  # (state, file name, title)
    if src.is_dir():
        prefix = "frozen" if with_voids else "cycle"
        snaps = _snapshots(src, prefix)
        if not snaps:
            if with_voids and _snapshots(src, "cycle"):
                raise InputError(f"{src}: no frozen states (snapshots/frozen_NNN.npz); run the scene with "
                                 "freeze_thaw.write_frozen = true to write them")
            raise InputError(f"{src}: not a run folder (no snapshots/{prefix}_NNN.npz); "
                             "pass a run folder or a snapshot file")
        for c in parse_cycles(cycles, sorted(snaps)):
            st, _ = load_snapshot(snaps[c])
            jobs.append((st, f"{prefix}_{c:03d}{ext}", f"ftlab {src.name} {prefix} {c}"))
    elif src.is_file():
        if cycles is not None:
            raise InputError(f"--cycles applies to a run folder; {src} is one snapshot")
        st = read_state(src, frame=frame)
        if with_voids and not (st.kind == 1).any():
            raise InputError(f"{src}: holds no voids (kind 1); the frozen states of a run are "
                             "RUN/snapshots/frozen_NNN.npz (scene key freeze_thaw.write_frozen = true)")
        name = src.name[:-3] if src.name.lower().endswith(".gz") else src.name
        jobs.append((st, Path(name).stem + ext, f"ftlab {src.name}"))
    else:
        raise InputError(f"{src}: not found; expected a run folder or a snapshot file")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for st, name, title in jobs:
        if not with_voids:
            st = st.select(st.kind == 0)
        _write(out / name, _text(st, fmt, title))
        written.append(out / name)
    return written


# ----------------------------------------------------------------- CLI
def register(subparsers) -> None:
    """Add ``ftlab export`` to the ``ftlab`` command."""
    from ftlab.clihelp import HelpFormatter

    p = subparsers.add_parser(
        "export", help="snapshots and runs as LAMMPS dumps, extended XYZ or VTK (OVITO, ParaView)",
        description="Write an ftlab snapshot (or dump, or XYZ) or every cycle of a run folder as files "
        "OVITO and ParaView open: OUT/cycle_NNN.EXT per cycle (OUT/frozen_NNN.EXT with --with-voids), "
        "OUT/NAME.EXT for one snapshot. Lengths in m.",
        formatter_class=HelpFormatter)
    p.add_argument("source", metavar="SNAPSHOT|RUN", help="a run folder (RUN/snapshots/) or one snapshot file")
    p.add_argument("--format", dest="fmt", choices=tuple(FORMATS), default="lammps", help="output format")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--cycles", default=None, metavar="SPEC",
                   help="cycles of a run: all, last, or e.g. 0,5,10-20 (ranges inclusive; default: all)")
    p.add_argument("--with-voids", action="store_true",
                   help="export the frozen states (grains and voids at full dilation), written by a run "
                   "whose scene sets freeze_thaw.write_frozen = true")
    p.add_argument("--frame", type=int, default=None, metavar="K",
                   help="frame of a multi-frame dump/XYZ source, 0-based, negative from the end (default: last)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import sys

    files = export_particles(args.source, args.out, fmt=args.fmt, cycles=args.cycles, with_voids=args.with_voids,
                   frame=args.frame)
    print(f"ftlab export: wrote {len(files)} file(s) under {args.out}", file=sys.stderr)
    return 0
