"""``ftlab report`` and ``ftlab demo``. Light: argparse only at import."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="comparison report: eta(n) fits, one cycle, Voronoi structure, provenance -> DIR/report.html",
        description="Write DIR/report.html (self-contained), DIR/figures/*.png|pdf and DIR/tables/*.csv "
        "from experiment tables (heights.csv or eta.csv) and simulation RUN folders. Sections whose "
        "input is missing are left out with a note.",
    )
    p.add_argument("--experiment", nargs="+", action="extend", default=[], metavar="CSV",
                   help="heights.csv (ftlab images process) or eta.csv (ftlab images cycles), one per series")
    p.add_argument("--temperature", nargs="+", action="extend", default=[], metavar="LOG.csv",
                   help="temperature log (time_s, T_pile_C) per experiment, in the order of --experiment")
    p.add_argument("--heights", nargs="+", action="extend", default=[], metavar="CSV",
                   help="heights.csv per experiment given as eta.csv (for the one-cycle figure)")
    p.add_argument("--frames", nargs="+", action="extend", default=[], metavar="DIR",
                   help="frames folder per experiment (for the frame with its interfaces)")
    p.add_argument("--eta0", nargs="+", action="extend", default=[], type=float, metavar="X",
                   help="initial packing fraction per experiment given as heights.csv")
    p.add_argument("--grain-mass-g", nargs="+", action="extend", default=[], type=float, metavar="M",
                   help="grain mass per experiment given as heights.csv (instead of --eta0)")
    p.add_argument("--h0-mm", nargs="+", action="extend", default=[], type=float, metavar="H",
                   help="absolute initial bed height per experiment given as heights.csv (mm)")
    p.add_argument("--label", nargs="+", action="extend", default=[], metavar="TEXT",
                   help="legend label per experiment (default: its initial packing)")
    p.add_argument("--simulation", nargs="+", action="extend", default=[], metavar="RUN",
                   help="RUN folder of `ftlab sim run`, or an ensemble folder of `ftlab ensemble` (one series "
                        "per scene, with bands), one per argument")
    p.add_argument("--sim-label", nargs="+", action="extend", default=[], metavar="TEXT",
                   help="legend label per simulation run (default: its initial packing)")
    p.add_argument("--sim-camera", nargs="+", action="extend", default=[], metavar="FRAMES",
                   help="per simulation: frames folder of `ftlab images render-run RUN`, measured with the two "
                        "commands of its camera.json (pixel-eta against the packing's eta)")
    p.add_argument("--sim-eta", choices=("eta_height", "eta_bulk"), default="eta_height",
                   help="the simulation's packing fraction set beside the experiment (default: eta_height, the "
                        "experiment's bed-height definition; the other is shown as a second view)")
    p.add_argument("--cycle", type=int, default=None, help="cycle shown in the one-cycle figure")
    p.add_argument("--paper-reference", action="store_true",
                   help="add the paper's fitted values as a reference column")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--force", action="store_true", help="replace a report of other inputs in DIR")
    p.set_defaults(func=_report)

    d = sub.add_parser(
        "demo",
        help="the main job: sample frames -> heights -> eta(n) -> fits; quick simulations -> Voronoi; report",
        description="Run the whole chain on the shipped sample data (loose and dense frame series rendered "
        "from the paper's fits) and the quick simulation scenes, and write DIR/report/report.html. "
        "Run again with the same DIR to reuse its finished stages.",
    )
    d.add_argument("--out", required=True, metavar="DIR", help="output folder")
    d.add_argument("--quick", action="store_true",
                   help="fewer frames per cycle and fewer simulated cycles (a few minutes)")
    d.add_argument("--quiet", action="store_true", help="no progress output")
    d.set_defaults(func=_demo)


def _per_series(values, n, flag, what):
    from ftlab.errors import InputError

    if values and len(values) != n:
        raise InputError(f"{flag}: {len(values)} value(s) for {n} {what}; give one per series, in order")
    return list(values) + [None] * (n - len(values)) if not values else list(values)


def _report(args) -> int:
    from pathlib import Path

    from ftlab.report.build import ExperimentInput, SimulationInput, build_report

    n = len(args.experiment)
    opts = {k: _per_series(getattr(args, k.replace("-", "_")), n, f"--{k}", "--experiment")
            for k in ("temperature", "heights", "frames", "eta0", "grain-mass-g", "h0-mm", "label")}
    exps = [ExperimentInput(Path(p), label=opts["label"][i],
                            temperature=Path(opts["temperature"][i]) if opts["temperature"][i] else None,
                            heights=Path(opts["heights"][i]) if opts["heights"][i] else None,
                            frames=Path(opts["frames"][i]) if opts["frames"][i] else None,
                            eta0=opts["eta0"][i], grain_mass_g=opts["grain-mass-g"][i],
                            h0_mm=opts["h0-mm"][i])
            for i, p in enumerate(args.experiment)]
    labels = _per_series(args.sim_label, len(args.simulation), "--sim-label", "--simulation")
    cams = _per_series(args.sim_camera, len(args.simulation), "--sim-camera", "--simulation")
    sims = [SimulationInput(Path(p), label=labels[i], eta_col=args.sim_eta,
                            camera=Path(cams[i]) if cams[i] else None)
            for i, p in enumerate(args.simulation)]
    res = build_report(exps, sims, args.out, paper_reference=args.paper_reference, cycle=args.cycle,
                       force=args.force)
    print(res["html"])
    for note in res["notes"]:
        print(f"note: {note}")
    return 0


def _demo(args) -> int:
    from ftlab.report.demo import run_demo

    res = run_demo(args.out, quick=args.quick, quiet=args.quiet)
    print(res["html"])
    return 0
