"""`ftlab sim ...` subcommands (light module: argparse only at import).

Exit status (``docs/sim.md``, "Exit status"): 0 when the work finished,
capped settles included (a warning on stderr, ``static = 0`` in the tables,
the list in ``manifest.json``); 1 for a capped settle under ``--strict``;
2 for bad input (``ftlab.cli.main``).
"""
from __future__ import annotations

import argparse
import sys

STRICT_HELP = ("exit with status 1 when a settle hit its cap (prep.max_time, "
               "freeze_thaw.settle_max_steps); without it that is a warning and exit 0")


RUN_DESCRIPTION = """\
Run the freeze-thaw protocol of SCENE: the initial pile (cycle 0; poured with
the scene's [prep], or read from freeze_thaw.pile: an ftlab snapshot, a
LAMMPS/LIGGGHTS dump or extended XYZ), then freeze_thaw.cycles cycles.

writes, under RUN:
  cycles.csv              one row per cycle: eta_bulk, eta_height, eta_core,
                          sigma_v, rise_mm, static, steps, cpu_s, ...
  scene.toml              the scene fully resolved (every default written out)
  manifest.json           versions, seed, steps, wall_s, cpu_s, threads, host
  snapshots/cycle_NNN.npz the settled pile after each cycle (restartable)
  snapshots/frozen_NNN.npz  grains + voids at full dilation, when the scene
                          sets freeze_thaw.write_frozen = true
  voronoi/cells_NNN.csv   the Voronoi cells (freeze_thaw.write_cells)
  pile/                   the pour, when the scene names no pile
View them in OVITO/ParaView with `ftlab export RUN --format lammps|xyz|vtk`.

threads: freeze_thaw.threads in the scene (0 = numba's default, all cores),
or NUMBA_NUM_THREADS=N in the environment; results are bit-identical for one
build and thread count.
"""


def register(subparsers) -> None:
    """Add ``ftlab sim pile`` and ``ftlab sim run`` to the ``ftlab`` command."""
    from ftlab.clihelp import HelpFormatter

    p = subparsers.add_parser("sim", help="DEM simulation: piles, freeze-thaw runs", formatter_class=HelpFormatter)
    sub = p.add_subparsers(dest="sim_command", metavar="SIMCOMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    pile = sub.add_parser("pile", help="prepare a static pile: grains rained in until static",
                          formatter_class=HelpFormatter,
                          description="Pour the scene's grains into its container and let them settle "
                          "(the scene's [prep]). Writes RUN/pile.npz (snapshot), RUN/pile.dump (LAMMPS "
                          "text dump, when [output] dump), RUN/scene.toml, RUN/manifest.json.")
    pile.add_argument("scene", metavar="SCENE", help="scene TOML file")
    pile.add_argument("--out", required=True, metavar="RUN", help="output folder")
    pile.add_argument("--resume", action="store_true", help="continue a killed run in RUN")
    pile.add_argument("--quiet", action="store_true", help="no progress bar")
    pile.add_argument("--strict", action="store_true", help=STRICT_HELP)
    pile.set_defaults(func=_pile)

    run = sub.add_parser("run", help="run a freeze-thaw protocol scene", description=RUN_DESCRIPTION,
                         formatter_class=HelpFormatter)
    run.add_argument("scene", metavar="SCENE", help="scene TOML file")
    run.add_argument("--out", required=True, metavar="RUN", help="output folder")
    run.add_argument("--resume", action="store_true", help="continue a killed run in RUN")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--strict", action="store_true", help=STRICT_HELP)
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets",
                     help="change one scene key (TABLE.KEY=VALUE, VALUE a TOML literal, e.g. "
                          "--set freeze_thaw.dilation=1.10); repeatable, as the sweeps' overrides")
    run.set_defaults(func=_run)


def _note_fresh(args) -> None:
    from pathlib import Path

    out = Path(args.out)
    if args.resume and (not out.exists() or (out.is_dir() and not any(out.iterdir()))):
        print(f"ftlab: note: --resume: {out} holds no run yet; starting a fresh one", file=sys.stderr)


def _pile(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from ftlab.outputs import check_out_dir
    from ftlab.sim.pile import make_pile
    from ftlab.sim.runfolder import check_run_folder, run_lock
    from ftlab.sim.scene import check_pourable, load_scene

    scene = load_scene(args.scene)
    check_pourable(scene)
    out = check_out_dir(args.out, f"--out {args.out}")
    if not (out / "manifest.json").exists():  # a finished pile is make_pile's to return
        if check_run_folder(out, scene.to_toml(), args.resume) == "new" and (out / "scene.toml").exists():
            (out / "scene.toml").unlink()  # left by a failed start: the corrected scene starts here
    _note_fresh(args)
    out.mkdir(parents=True, exist_ok=True)
    with run_lock(Path(out)):
        st = make_pile(scene, out_dir=out, resume=args.resume, quiet=args.quiet)
    info = getattr(st, "extra_pile", {})
    if not args.quiet:
        keys = ("static", "ke_per_grain_mgd", "H_top_over_d", "eta_height", "eta_slab", "eta_core",
                "contacts_per_grain", "overlap_max_over_d", "wall_s")
        print(json.dumps({k: info[k] for k in keys if k in info}, indent=1))
    static = info.get("static", True)
    if not static and args.quiet:  # make_pile prints this warning itself unless quiet
        print(f"ftlab: warning: {out}: pile not static at prep.max_time (KE per grain "
              f"{info.get('ke_per_grain_mgd', float('nan')):.3g} m g d); raise prep.max_time",
              file=sys.stderr)
    return 1 if (args.strict and not static) else 0


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ftlab.sim.freeze_thaw import run_protocol
    from ftlab.sim.overrides import parse_sets
    from ftlab.sim.runfolder import read_cycle_rows
    from ftlab.sim.runstatus import exit_status, run_status, warning_lines

    sets = parse_sets(args.sets)
    pile = sets.get("freeze_thaw.pile")
    if isinstance(pile, str) and pile and not Path(pile).is_absolute():
        sets["freeze_thaw.pile"] = str(Path(pile).resolve())  # a path typed here: from the cwd
    _note_fresh(args)
    run_protocol(args.scene, args.out, resume=args.resume, quiet=args.quiet, overrides=sets)
    status = run_status(args.out)
    for line in warning_lines(status, read_cycle_rows(Path(args.out) / "cycles.csv"), args.out):
        print(line, file=sys.stderr)
    return exit_status(status, args.strict)
