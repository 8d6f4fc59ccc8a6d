"""`ftlab sweep SWEEP.toml --out DIR [--workers N | --scheduler ADDRESS]`."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``ftlab sweep`` to the ``ftlab`` command."""
    from ftlab.clihelp import HelpFormatter

    p = sub.add_parser(
        "sweep", formatter_class=HelpFormatter,
        help="run a parameter sweep (grids, lists, seeds) locally or on a Dask cluster",
        description="Run every point of a sweep (a base scene plus overrides and seeds). "
        "Finished runs are skipped, interrupted ones resume from their checkpoints, a failed "
        "run is recorded with its error and the sweep goes on. Results gather into "
        "DIR/results.csv (one row per run) and DIR/cycles.csv (one row per run and cycle).",
    )
    p.add_argument("sweep", help="sweep TOML file (see docs/sweeps.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    g.add_argument("--scheduler", default=None,
                   help="address of a dask.distributed scheduler, e.g. tcp://host:8786 (needs ftlab[cluster]; "
                   "default: local processes)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and exit")
    p.add_argument("--parquet", action="store_true", help="also write results.parquet (needs pyarrow)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from ftlab.sweep.sweep import expand, load_sweep, run_sweep

    spec = load_sweep(args.sweep)
    if args.dry_run:
        for point in expand(spec):
            print(point.name, point.overrides)
        return 0
    table = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                      quiet=args.quiet, parquet=args.parquet)
    n_fail = int((table["status"] == "failed").sum()) if len(table) else 0
    print(f"{len(table)} runs, {n_fail} failed; results in {args.out}/results.csv")
    return 1 if n_fail else 0
