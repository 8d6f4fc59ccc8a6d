"""`ftlab sim ...` subcommands (light module: argparse only at import)."""
from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser("sim", help="DEM simulation: piles, freeze-thaw runs")
    sub = p.add_subparsers(dest="sim_command", metavar="SIMCOMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    pile = sub.add_parser("pile", help="prepare a static pile: grains rained in until static")
    pile.add_argument("scene", metavar="SCENE", help="scene TOML file")
    pile.add_argument("--out", required=True, metavar="RUN", help="output folder")
    pile.add_argument("--resume", action="store_true", help="continue a killed run in RUN")
    pile.add_argument("--quiet", action="store_true", help="no progress bar")
    pile.set_defaults(func=_pile)

    run = sub.add_parser("run", help="run a freeze-thaw protocol scene")
    run.add_argument("scene", metavar="SCENE", help="scene TOML file")
    run.add_argument("--out", required=True, metavar="RUN", help="output folder")
    run.add_argument("--resume", action="store_true", help="continue a killed run in RUN")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets",
                     help="change one scene key (TABLE.KEY=VALUE, VALUE a TOML literal, e.g. "
                          "--set freeze_thaw.dilation=1.10); repeatable, as the sweeps' overrides")
    run.set_defaults(func=_run)


def _pile(args: argparse.Namespace) -> int:
    import json

    from ftlab.sim.pile import make_pile

    st = make_pile(args.scene, out_dir=args.out, resume=args.resume, quiet=args.quiet)
    info = getattr(st, "extra_pile", {})
    if not args.quiet:
        keys = ("static", "ke_per_grain_mgd", "H_top_over_d", "eta_height", "eta_slab", "eta_core",
                "contacts_per_grain", "overlap_max_over_d", "wall_s")
        print(json.dumps({k: info[k] for k in keys if k in info}, indent=1))
    return 0 if info.get("static", True) else 1


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ftlab.sim.freeze_thaw import run_protocol
    from ftlab.sim.overrides import parse_sets

    sets = parse_sets(args.sets)
    pile = sets.get("freeze_thaw.pile")
    if isinstance(pile, str) and pile and not Path(pile).is_absolute():
        sets["freeze_thaw.pile"] = str(Path(pile).resolve())  # a path typed here: from the cwd
    res = run_protocol(args.scene, args.out, resume=args.resume, quiet=args.quiet, overrides=sets)
    return int(res) if isinstance(res, int) else 0
