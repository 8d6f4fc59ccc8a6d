"""`ftlab sweep SWEEP.toml --out DIR [--workers N | --scheduler ADDRESS]`."""
from __future__ import annotations

import argparse

DRY_RUN_SHOWN = 20  # points a dry run lists before it summarises the rest


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``ftlab sweep`` to the ``ftlab`` command."""
    from ftlab.clihelp import HelpFormatter
    from ftlab.sweep.pool import DEFAULT_RETRIES

    p = sub.add_parser(
        "sweep", formatter_class=HelpFormatter,
        help="run a parameter sweep (grids, lists, seeds) locally or on a Dask cluster",
        description="Run every point of a sweep (a base scene plus overrides and seeds). "
        "Every point's scene is validated before anything is written. Finished runs are skipped, "
        "interrupted ones resume from their checkpoints, a failed run is recorded with its error "
        "and the sweep goes on; a run whose worker died is retried. Results gather into "
        "DIR/results.csv (one row per run) and DIR/cycles.csv (one row per run and cycle).",
    )
    p.add_argument("sweep", help="sweep TOML file (see docs/sweeps.md)")
    p.add_argument("--out", required=False, help="output folder (not needed with --dry-run)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    g.add_argument("--scheduler", default=None, help="address of a dask.distributed scheduler, e.g. tcp://host:8786 (needs ftlab[cluster]; "
                   "default: local processes)")
    p.add_argument("--max-points", type=int, default=None,
                   help="allow a sweep of up to this many points (default limit: 1000)")
    p.add_argument("--retries", type=int, default=DEFAULT_RETRIES,
                   help=f"retries of a run whose local worker died (default {DEFAULT_RETRIES}; "
                        "on Dask the scheduler's allowed-failures decides)")
    p.add_argument("--dry-run", action="store_true", help="count and summarise the runs, run nothing")
    p.add_argument("--parquet", action="store_true", help="also write results.parquet (needs pyarrow)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from ftlab.errors import InputError
    from ftlab.sweep.sweep import (
        DEFAULT_MAX_POINTS,
        check_size,
        count_points,
        describe_size,
        expand,
        load_sweep,
        run_sweep,
    )

    spec = load_sweep(args.sweep)
    limit = args.max_points if args.max_points is not None else DEFAULT_MAX_POINTS
    if limit < 1:
        raise InputError(f"--max-points {args.max_points}: must be >= 1")
    if args.retries < 0:
        raise InputError(f"--retries {args.retries}: must be >= 0")
    if args.dry_run:
        n = count_points(spec)
        verdict = "within" if n <= limit else "ABOVE (the run would be refused; --max-points to allow)"
        print(f"{spec.path}: {n} points ({describe_size(spec)}), runner {spec.runner}; "
              f"{verdict} the limit of {limit}")
        if n <= limit:
            points = expand(spec)
            for point in points[:DRY_RUN_SHOWN]:
                print(point.name, point.overrides)
            if len(points) > DRY_RUN_SHOWN:
                print(f"... and {len(points) - DRY_RUN_SHOWN} more")
        return 0
    if not args.out:
        raise InputError("ftlab sweep: --out DIR is required (except with --dry-run)")
    check_size(spec, limit)
    table = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                      quiet=args.quiet, parquet=args.parquet, retries=args.retries, max_points=limit)
    n_fail = int((table["status"] == "failed").sum()) if len(table) else 0
    print(f"{len(table)} runs, {n_fail} failed; results in {args.out}/results.csv")
    return 1 if n_fail else 0
