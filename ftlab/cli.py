"""The `ftlab` command. Thin: parses, calls the library, prints.

Each stage owns its subcommands in a light module ``ftlab/<stage>/cli.py``
exposing ``register(subparsers)``; that function adds its parsers and sets
``func`` (called with the parsed namespace, returning an exit status).
Heavy imports (numba kernels, OpenCV) happen inside ``func``, so that
``ftlab --help`` stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ftlab import __version__
from ftlab.errors import FtlabError

# Stage modules providing subcommands, in the order `--help` lists them.
COMMAND_MODULES = (
    "ftlab.imaging.cli",    # ftlab images ...
    "ftlab.sim.cli",        # ftlab sim ...
    "ftlab.structure.cli",  # ftlab voronoi
    "ftlab.fit.cli",        # ftlab fit
    "ftlab.report.cli",     # ftlab report, ftlab demo
    "ftlab.sweep.cli",      # ftlab sweep
    "ftlab.ensemble.cli",   # ftlab ensemble
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ftlab",
        description="Freeze-thaw compaction of granular packings: "
        "frames -> heights -> eta(n), DEM simulation, Voronoi structure, fits, report.",
    )
    parser.add_argument("--version", action="version", version=f"ftlab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and name.startswith(exc.name):
                continue  # that stage is not part of this build yet
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FtlabError as exc:
        print(f"ftlab: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"ftlab: error: {exc.filename or exc}: file not found", file=sys.stderr)
        return 2
    except IsADirectoryError as exc:
        print(f"ftlab: error: {exc.filename}: is a directory, expected a file", file=sys.stderr)
        return 2
    except PermissionError as exc:
        print(f"ftlab: error: {exc.filename}: permission denied", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ftlab: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
