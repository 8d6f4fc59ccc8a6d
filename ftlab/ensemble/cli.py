"""`ftlab ensemble SCENE [SCENE ...] --realisations N --out DIR [--cycles C] [--set KEY=VALUE ...] [--workers K | --scheduler ADDRESS] [--piles-from ENSEMBLE] [--resume]`."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from ftlab.clihelp import HelpFormatter

    p = sub.add_parser(
        "ensemble", formatter_class=HelpFormatter,
        help="eta(n) and eta_inf as statistics over independent piles (local workers or Dask)",
        description="Run N realisations of each freeze-thaw scene (each pours its own pile with its own "
        "seed, then runs the protocol), then write DIR/realisations.csv, DIR/ensemble.csv (per cycle "
        "mean, sd, sem, 95 % interval), DIR/summary.json (eta_inf from the Mehta fit of the mean and "
        "from the fixed point of the one-cycle map, intervals from the scatter between realisations, "
        "and a test of one common eta_inf across the scenes) and DIR/figures/. docs/ensembles.md.",
    )
    p.add_argument("scenes", nargs="+", metavar="SCENE", help="freeze-thaw scene TOML files (distinct names)")
    p.add_argument("--realisations", type=int, required=True, metavar="N", help="realisations per scene (>= 2)")
    p.add_argument("--out", required=True, metavar="DIR", help="ensemble folder")
    p.add_argument("--cycles", type=int, default=None, metavar="C",
                   help="freeze-thaw cycles per realisation (default: each scene's own)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets",
                   help="set a scene key on every SCENE (TOML value, e.g. --set contact.rolling_friction=0.02); "
                        "repeatable, as in ftlab sim run; a --resume must repeat the same ones")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, metavar="K", help="local worker processes (default: CPU count)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="dask.distributed scheduler, e.g. tcp://host:8786 (the workers must see --out)")
    p.add_argument("--piles-from", default=None, metavar="ENSEMBLE",
                   help="start realisation i of each scene from the pile of realisation i of the scene of the "
                        "same name in this ensemble folder, instead of pouring (same grains and tube; the "
                        "settings compared from the same starts, without the pours' cost)")
    p.add_argument("--resume", action="store_true",
                   help="continue (or extend, with more realisations or cycles) the ensemble in --out")
    p.add_argument("--retries", type=int, default=None,
                   help="retries of a realisation whose local worker died (default 2)")
    p.add_argument("--bootstrap", type=int, default=400, metavar="B",
                   help="bootstrap replicates of the eta_inf intervals (default 400)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from ftlab.ensemble.run import run_ensemble
    from ftlab.errors import InputError
    from ftlab.sim.overrides import parse_sets
    from ftlab.sweep.pool import DEFAULT_RETRIES

    retries = DEFAULT_RETRIES if args.retries is None else args.retries
    if retries < 0:
        raise InputError(f"--retries {args.retries}: must be >= 0")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be >= 1")
    summary = run_ensemble(args.scenes, args.out, args.realisations, cycles=args.cycles,
                           workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                           quiet=args.quiet, retries=retries, n_boot=args.bootstrap,
                           overrides=parse_sets(args.sets), piles_from=args.piles_from)
    for name, s in summary["scenes"].items():
        parts = []
        for key in ("eta_inf_mehta", "eta_inf_map"):
            v = s.get(key, {})
            parts.append(f"{key} {v['value']:.4f} [{v['lo']:.4f}, {v['hi']:.4f}]" if "value" in v
                         else f"{key}: {v.get('error')}")
        print(f"{name}: {s['n_realisations']} realisations, {s['cycles']} cycles; " + "; ".join(parts))
    for est, t in summary["common_eta_inf"].items():
        if isinstance(t, dict) and "p_value" in t:
            print(f"common eta_inf ({est}): {t['value']:.4f}, p = {t['p_value']:.3g}"
                  + (" (rejected at 5 %)" if t["reject"] else ""))
    n_fail = len(summary["failures"])
    print(f"{summary['cpu_hours']:.3f} CPU h; {n_fail} realisation(s) failed; tables in {args.out}")
    return 1 if n_fail else 0
