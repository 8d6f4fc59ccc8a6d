"""`ftlab voronoi`: the Voronoi cells of a packing and their bulk statistics.

Light module: only argparse at import time; the work is imported in the handler.
"""
from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add ``ftlab voronoi`` and ``ftlab homogeneity`` to the ``ftlab`` command."""
    from ftlab.clihelp import HelpFormatter

    _register_homogeneity(subparsers)

    p = subparsers.add_parser(
        "voronoi", formatter_class=HelpFormatter,
        help="Voronoi cell volumes of a packing (ftlab snapshot, LAMMPS/LIGGGHTS dump, CSV, npz)",
        description="Voronoi cells of every grain, clipped by the tube (wall, bottom, top), the bulk "
                    "statistics mu_v, sigma_v, eta = V_grain/mu_v, the Aste-Di Matteo k and the KS distance "
                    "to the k-Gamma. Writes cells.csv and a summary JSON beside it. Lengths in the file's units.")
    p.add_argument("snapshot", metavar="SNAPSHOT", nargs="+",
                   help="packing file(s): .npz snapshot, LAMMPS/LIGGGHTS dump, .csv; several (e.g. the cycles "
                        "of a run) go into one table with a 'snapshot' column and onto one set of plots")
    p.add_argument("--out", required=True, metavar="CELLS.csv", help="cells table to write, its folder created (a .summary.json goes beside it)")
    p.add_argument("--cylinder-radius", type=float, metavar="R", help="tube radius (needed unless the file gives it)")
    p.add_argument("--z-range", type=float, nargs=2, metavar=("Z0", "Z1"),
                   help="keep grains with centres in [Z0, Z1]; the tube is cut (closed) at both planes")
    p.add_argument("--z-bottom", type=float, metavar="Z", help="floor height (default: the file's, else min(z - r))")
    p.add_argument("--bulk-margin", type=float, default=None, metavar="M",
                   help="bulk grains are M grain diameters from wall, bottom and top (default: the run's "
                        "freeze_thaw.bulk_margin when SNAPSHOT lies in RUN/snapshots/ beside RUN/scene.toml, "
                        "as cycles.csv used; else 2)")
    p.add_argument("--frame", type=int, default=None, metavar="K",
                   help="frame of a multi-frame dump or XYZ file, 0-based, negative from the end "
                   "(default: the last, with a warning when there are several)")
    p.add_argument("--periodic", action="store_true", help="the file's box is periodic (dumps only)")
    p.add_argument("--types", type=int, nargs="+", metavar="T",
                   help="dumps: keep only atoms of these types (an ftlab export has voids as type 2)")
    p.add_argument("--engine", choices=("qhull", "clip", "voro++"), default="qhull", help="tessellation route")
    p.add_argument("--wall", choices=("prism", "tangent"), default="prism",
                   help="curved wall: exact M-gon prism (default) or voro++'s tangent plane")
    p.add_argument("--v-min", default=None, metavar="V",
                   help="V_min of k: 'dodecahedron' (default, 0.6938 d^3), 'fcc' (0.7071 d^3) or a volume")
    p.add_argument("--bulk-only", action="store_true",
                   help="build only the cells that can be bulk (fast; wall cells get volume 0, volume_ok 0)")
    p.add_argument("--json", action="store_true", help="print the bulk summary as JSON")
    p.add_argument("--plot", metavar="FIG.png", help="also draw the volume PDF with the k-Gamma curve (FIG.png, "
                                                       "the paper's Fig. 5) and sigma_v against eta with the Aste "
                                                       "guide (FIG_sigma_eta.png, Fig. 6)")
    p.add_argument("--force", action="store_true", help="overwrite outputs of a different run")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from ftlab.errors import InputError
    from ftlab.outputs import check_out_file
    from ftlab.provenance import atomic_write_text, sha256, versions, write_json
    from ftlab.structure.io import read_packing
    from ftlab.structure.pipeline import analyze

    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise InputError(f"--out {out}: expected a .csv file name")
    if out.parent.exists() and not out.parent.is_dir():
        raise InputError(f"--out {out}: {out.parent} is a file, not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    check_out_file(out, f"--out {out}")  # a read-only folder is refused before the tessellation
    if args.plot:
        check_out_file(args.plot, f"--plot {args.plot}")
    summary_path = out.with_suffix(".summary.json")
    v_min = args.v_min
    if v_min is not None and v_min not in ("dodecahedron", "fcc"):
        try:
            v_min = float(v_min)
        except ValueError:
            raise InputError(f"--v-min {args.v_min!r}: expected 'dodecahedron', 'fcc' or a number") from None
    args.bulk_margin, margin_source = _bulk_margin(args.bulk_margin, Path(args.snapshot[0]))
    tables, entries = [], []
    for n, snap in enumerate(args.snapshot):
        pk = read_packing(snap, cylinder_radius=args.cylinder_radius, z_range=args.z_range,
                          z_bottom=args.z_bottom, periodic=args.periodic, types=args.types,
                          frame=args.frame)
        cells, summary = analyze(pk.positions, pk.radii, pk.container, ids=pk.ids, bulk_margin=args.bulk_margin,
                                 engine=args.engine, wall=args.wall, v_min=v_min,
                                 cells="bulk" if args.bulk_only else "all")
        if len(args.snapshot) > 1:
            cells.insert(0, "snapshot", n)
        tables.append(cells)
        summary["bulk_margin"] = args.bulk_margin
        summary["bulk_margin_source"] = margin_source
        entries.append({"path": str(Path(snap).resolve()), "sha256": sha256(snap), "summary": summary})
    options = {"cylinder_radius": args.cylinder_radius, "z_range": args.z_range, "z_bottom": args.z_bottom,
               "bulk_margin": args.bulk_margin, "engine": args.engine, "wall": args.wall, "v_min": args.v_min,
               "periodic": args.periodic, "bulk_only": args.bulk_only, "types": args.types,
               "frame": args.frame}
    single = len(entries) == 1
    record = {"summary": entries[0]["summary"] if single else [e["summary"] for e in entries],
              "input": ({"path": entries[0]["path"], "sha256": entries[0]["sha256"]} if single
                        else [{"path": e["path"], "sha256": e["sha256"]} for e in entries]),
              "options": options, "cells_csv": out.name, "versions": versions()}
    if summary_path.exists() and not args.force:
        try:
            old = json.loads(summary_path.read_text())
        except ValueError:
            old = {}
        if old.get("input") != record["input"] or old.get("options") != record["options"]:
            raise InputError(f"{summary_path}: exists from a different run (input or options differ); "
                             f"choose another --out or pass --force")
    import pandas as pd
    table = tables[0] if single else pd.concat(tables, ignore_index=True)
    atomic_write_text(out, table.to_csv(index=False, float_format="%.10g"))
    write_json(summary_path, record)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from ftlab.structure.plot import plot_pdf, plot_sigma_eta
        from ftlab.mpltext import literal

        names = [literal(Path(sn).name) for sn in args.snapshot]  # as typed, no mathtext
        ax = plot_pdf(tables, labels=names, v_min=v_min)
        if single:
            s0 = entries[0]["summary"]
            d3 = s0["grain_diameter"] ** 3
            ax.set_title(f"eta = {s0['eta']:.4f}, sigma_v = {s0['sigma_v'] / d3:.4g} d³, k = {s0['k']:.2f}, "
                         f"bulk margin {args.bulk_margin:g} d ({s0['n_bulk']} bulk cells)", fontsize=8)
        ax.figure.tight_layout()
        ax.figure.savefig(args.plot, dpi=130)
        plt.close(ax.figure)
        plot2 = Path(args.plot)
        plot2 = plot2.with_name(plot2.stem + "_sigma_eta" + (plot2.suffix or ".png"))
        sums = [e["summary"] for e in entries]
        d3 = sums[0]["grain_diameter"] ** 3  # sigma_v in d^3, as the paper's Fig. 6
        ax = plot_sigma_eta([([q["eta"] for q in sums], [q["sigma_v"] / d3 for q in sums],
                              f"{len(sums)} snapshot(s), bulk margin {args.bulk_margin:g} d")],
                            grain_diameter=1.0, unit="d³", arrows=len(sums) > 1)
        ax.figure.tight_layout()
        ax.figure.savefig(plot2, dpi=130)
        plt.close(ax.figure)
    if args.json:
        print(json.dumps(record["summary"], indent=2))
    print(f"ftlab voronoi: bulk margin {args.bulk_margin:g} d ({margin_source})", file=__import__("sys").stderr)
    return 0


def _bulk_margin(given, snapshot):
    """The bulk margin (d) and where it comes from: the option, the run's
    scene (a snapshot in RUN/snapshots/ with RUN/scene.toml), or the default 2."""
    import tomllib

    from ftlab.errors import InputError

    if given is not None:
        return float(given), "--bulk-margin"
    scene = snapshot.resolve().parent.parent / "scene.toml"
    if snapshot.parent.name == "snapshots" and scene.is_file():
        try:
            ft = tomllib.loads(scene.read_text()).get("freeze_thaw") or {}
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{scene}: not valid TOML ({exc}); give --bulk-margin M") from None
        if isinstance(ft.get("bulk_margin"), (int, float)):
            return float(ft["bulk_margin"]), f"freeze_thaw.bulk_margin of {scene}"
        from ftlab.sim.freeze_thaw import FreezeThawConfig

        return float(FreezeThawConfig().bulk_margin), f"the freeze-thaw default, {scene} sets none"
    return 2.0, "default"


def _register_homogeneity(subparsers) -> None:
    from ftlab.clihelp import HelpFormatter

    p = subparsers.add_parser(
        "homogeneity", formatter_class=HelpFormatter,
        help="is a run's compaction homogeneous? displacements against depth, a convection roll, wall layering",
        description="Per cycle, the grains' vertical and horizontal displacements against depth in the core "
                    "(r < R/2) and the ring (r > R/2); the roll measure (the core's mean vertical displacement "
                    "minus the ring's over the bulk depths, mean over the cycles with a 95 %% interval: 0 for "
                    "uniform compaction, one sign for a convection roll); the radial solid-fraction profile at "
                    "the first and the last cycle (the wall layer). Writes displacement.csv, roll.csv, radial.csv, "
                    "homogeneity.json (inputs, sampling seed, versions) and homogeneity.png in --out; an "
                    "ensemble's realisations are coloured by scene. Lengths in grain diameters d.")
    p.add_argument("runs", metavar="RUN", nargs="+",
                   help="run folders with snapshots/cycle_NNN.npz (`ftlab sim run`, or an ensemble's "
                        "runs/SCENE/rNNN/out), or an ensemble folder: its realisations with two cycles or more")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the tables and the figure (created)")
    p.add_argument("--tube-radius", type=float, metavar="R", help="tube radius, m (default: each RUN's scene.toml)")
    p.add_argument("--margin", type=float, default=2.0, metavar="D",
                   help="the roll measure leaves out D grain diameters below the top and above the floor")
    p.add_argument("--points", type=int, default=400_000, metavar="N", help="sample points per radial profile")
    p.add_argument("--no-plot", action="store_true", help="tables only")
    p.set_defaults(func=_run_homogeneity)


def _expand(runs):
    """RUN folders as given, an ensemble folder (ensemble.toml) as its realisations that have two cycles or more
    (runs/SCENE/rNNN/out), in scene and realisation order."""
    import sys
    from pathlib import Path

    from ftlab.errors import InputError

    out = []
    for r in runs:
        p = Path(r)
        if (p / "ensemble.toml").is_file():
            found = sorted(p.glob("runs/*/r[0-9][0-9][0-9]/out"))
            ready = [q for q in found if len(list((q / "snapshots").glob("cycle_*.npz"))) >= 2]
            if not ready:
                raise InputError(f"{p}: an ensemble folder with no realisation of two cycles yet")
            if len(ready) < len(found):
                print(f"ftlab: note: {p}: {len(found) - len(ready)} of {len(found)} realisations have fewer than "
                      "two cycles yet; left out", file=sys.stderr)
            out += ready
        else:
            out.append(p)
    return out


def _label(run):
    """An ensemble's runs/SCENE/rNNN/out is 'SCENE/rNNN'; any other folder its name."""
    from pathlib import Path

    run = Path(run).resolve()
    return f"{run.parent.parent.name}/{run.parent.name}" if run.name == "out" else run.name


def _group(label):
    """The colour group of a run in the figure: an ensemble's realisations (label SCENE/rNNN) are grouped by
    their scene, any other run is its own group."""
    return label.split("/")[0] if "/" in label else label


def _run_homogeneity(args: argparse.Namespace) -> int:
    import csv
    from pathlib import Path

    from ftlab.errors import InputError
    from ftlab.structure import homogeneity as H

    if args.points < 1000:
        raise InputError(f"--points {args.points}: expected at least 1000 sample points")
    if not args.margin >= 0:
        raise InputError(f"--margin {args.margin}: expected a depth >= 0 (grain diameters)")
    out = Path(args.out)
    args.runs = _expand(args.runs)
    labels = [_label(r) for r in args.runs]
    if len(set(labels)) < len(labels):
        raise InputError("homogeneity: two RUN folders have the same name ({}); give distinct folders"
                         .format(", ".join(sorted({x for x in labels if labels.count(x) > 1}))))
    disp, rad, rolls = [], [], []
    for run, lab in zip(args.runs, labels):
        snaps = H.snapshots(run)  # a folder without snapshots is named before its scene
        R = H.tube_radius(run, args.tube_radius)
        rows = H.displacement_profile(run, R)
        group = _group(lab)
        disp += [{"run": lab, "group": group, **r} for r in rows]
        ro = H.roll(rows, args.margin)
        rolls.append({"run": lab, "group": group, **{k: v for k, v in ro.items() if k != "per_cycle"}})
        for s in (snaps[0], snaps[-1]):
            rad += [{"run": lab, "group": group, "cycle": int(s.stem.split("_")[1]), **r}
                    for r in H.radial_profile(s, R, n_points=args.points)]
    out.mkdir(parents=True, exist_ok=True)
    for name, rows in (("displacement.csv", disp), ("roll.csv", rolls), ("radial.csv", rad)):
        with open(out / name, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()} for r in rows)
    from ftlab.provenance import versions, write_json

    write_json(out / "homogeneity.json", {"runs": [str(Path(r).resolve()) for r in args.runs], "labels": labels,
                                          "tube_radius_m": args.tube_radius, "margin_d": args.margin,
                                          "points": args.points, "seed": 0, "versions": versions()})
    if not args.no_plot:
        from ftlab.structure.plot import plot_homogeneity

        plot_homogeneity(disp, rad, out / "homogeneity.png")
    print(f"core - ring over the bulk depths (d per cycle), mean [95 %], cycles with the core up; in {out}:")
    for r in rolls:
        print(f"  {r['run']}: {r['core_minus_ring_d']:+.4f} [{r['ci95_lo']:+.4f}, {r['ci95_hi']:+.4f}], "
              f"{r['cycles_core_up']}/{r['cycles']}")
    for (run, cyc), rows in _by(rad).items():
        near = [r["phi"] for r in rows if r["wall_dist_d"] < 0.5]
        core = [r["phi"] for r in rows if r["wall_dist_d"] > 2]
        peak = max((r for r in rows if r["wall_dist_d"] < 1), key=lambda r: r["phi"])
        print(f"  {run} cycle {cyc}: first wall peak phi {peak['phi']:.3f} at {peak['wall_dist_d']:.2f} d; "
              f"within 0.5 d of the wall {sum(near) / max(len(near), 1):.3f}; "
              f"core (r < R - 2 d) {sum(core) / max(len(core), 1):.3f}")
    return 0


def _by(rad):
    g = {}
    for r in rad:
        g.setdefault((r["run"], r["cycle"]), []).append(r)
    return g
