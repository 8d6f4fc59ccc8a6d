"""`ftlab voronoi`: the Voronoi cells of a packing and their bulk statistics.

Light module: only argparse at import time; the work is imported in the handler.
"""
from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "voronoi",
        help="Voronoi cell volumes of a packing (ftlab snapshot, LAMMPS/LIGGGHTS dump, CSV, npz)",
        description="Voronoi cells of every grain, clipped by the tube (wall, bottom, top), the bulk "
                    "statistics mu_v, sigma_v, eta = V_grain/mu_v, the Aste-Di Matteo k and the KS distance "
                    "to the k-Gamma. Writes cells.csv and a summary JSON beside it. Lengths in the file's units.")
    p.add_argument("snapshot", metavar="SNAPSHOT", help="packing file: .npz snapshot, LAMMPS/LIGGGHTS dump, .csv")
    p.add_argument("--out", required=True, metavar="CELLS.csv", help="cells table to write (a .summary.json goes beside it)")
    p.add_argument("--cylinder-radius", type=float, metavar="R", help="tube radius (needed unless the file gives it)")
    p.add_argument("--z-range", type=float, nargs=2, metavar=("Z0", "Z1"),
                   help="keep grains with centres in [Z0, Z1]; the tube is cut (closed) at both planes")
    p.add_argument("--z-bottom", type=float, metavar="Z", help="floor height (default: the file's, else min(z - r))")
    p.add_argument("--bulk-margin", type=float, default=2.0, metavar="M",
                   help="bulk grains are M grain diameters from wall, bottom and top (default 2)")
    p.add_argument("--periodic", action="store_true", help="the file's box is periodic (dumps only)")
    p.add_argument("--engine", choices=("qhull", "clip", "voro++"), default="qhull", help="tessellation route")
    p.add_argument("--wall", choices=("prism", "tangent"), default="prism",
                   help="curved wall: exact M-gon prism (default) or voro++'s tangent plane")
    p.add_argument("--v-min", default=None, metavar="V",
                   help="V_min of k: 'dodecahedron' (default, 0.6938 d^3), 'fcc' (0.7071 d^3) or a volume")
    p.add_argument("--json", action="store_true", help="print the bulk summary as JSON")
    p.add_argument("--plot", metavar="FIG.png", help="also draw the volume PDF with the k-Gamma curve")
    p.add_argument("--force", action="store_true", help="overwrite outputs of a different run")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from ftlab.errors import InputError
    from ftlab.provenance import atomic_write_text, sha256, versions, write_json
    from ftlab.structure.io import read_packing
    from ftlab.structure.pipeline import analyze

    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise InputError(f"--out {out}: expected a .csv file name")
    if out.parent and not out.parent.is_dir():
        raise InputError(f"--out {out}: folder {out.parent} does not exist")
    summary_path = out.with_suffix(".summary.json")
    v_min = args.v_min
    if v_min is not None and v_min not in ("dodecahedron", "fcc"):
        try:
            v_min = float(v_min)
        except ValueError:
            raise InputError(f"--v-min {args.v_min!r}: expected 'dodecahedron', 'fcc' or a number") from None
    pk = read_packing(args.snapshot, cylinder_radius=args.cylinder_radius, z_range=args.z_range,
                      z_bottom=args.z_bottom, periodic=args.periodic)
    cells, summary = analyze(pk.positions, pk.radii, pk.container, ids=pk.ids, bulk_margin=args.bulk_margin,
                             engine=args.engine, wall=args.wall, v_min=v_min)
    src = str(Path(args.snapshot).resolve())
    record = {"summary": summary, "input": {"path": src, "sha256": sha256(args.snapshot)},
              "options": {"cylinder_radius": args.cylinder_radius, "z_range": args.z_range,
                          "z_bottom": args.z_bottom, "bulk_margin": args.bulk_margin, "engine": args.engine,
                          "wall": args.wall, "v_min": args.v_min, "periodic": args.periodic},
              "cells_csv": out.name, "versions": versions()}
    if summary_path.exists() and not args.force:
        try:
            old = json.loads(summary_path.read_text())
        except ValueError:
            old = {}
        if old.get("input", {}).get("sha256") != record["input"]["sha256"] or old.get("options") != record["options"]:
            raise InputError(f"{summary_path}: exists from a different run (input or options differ); "
                             f"choose another --out or pass --force")
    atomic_write_text(out, cells.to_csv(index=False, float_format="%.10g"))
    write_json(summary_path, record)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from ftlab.structure.plot import plot_pdf
        ax = plot_pdf([cells], labels=[Path(args.snapshot).name], v_min=v_min)
        ax.set_title(f"eta = {summary['eta']:.4f}, sigma_v = {summary['sigma_v']:.3g}, k = {summary['k']:.2f}",
                     fontsize=9)
        ax.figure.tight_layout()
        ax.figure.savefig(args.plot, dpi=130)
        plt.close(ax.figure)
    if args.json:
        print(json.dumps(summary, indent=2))
    return 0
