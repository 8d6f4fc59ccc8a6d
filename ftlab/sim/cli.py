"""`ftlab sim ...` subcommands (light module: argparse only at import)."""
from __future__ import annotations

import argparse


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
    pile.set_defaults(func=_pile)

    run = sub.add_parser("run", help="run a freeze-thaw protocol scene", description=RUN_DESCRIPTION,
                         formatter_class=HelpFormatter)
    run.add_argument("scene", metavar="SCENE", help="scene TOML file")
    run.add_argument("--out", required=True, metavar="RUN", help="output folder")
    run.add_argument("--resume", action="store_true", help="continue a killed run in RUN")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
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
    from ftlab.sim.freeze_thaw import run_protocol

    res = run_protocol(args.scene, args.out, resume=args.resume, quiet=args.quiet)
    return int(res) if isinstance(res, int) else 0
