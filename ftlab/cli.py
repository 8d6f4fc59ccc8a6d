"""The `ftlab` command. Thin: parses, calls the library, prints.

Each stage owns its subcommands in a light module ``ftlab/<stage>/cli.py``
exposing ``register(subparsers)``; that function adds its parsers and sets
``func`` (called with the parsed namespace, returning an exit status).
Heavy imports (numba kernels, OpenCV) happen inside ``func``, so that
``ftlab --help`` stays fast.

Exit status (``docs/sim.md``, "Exit status"): 0 when the work finished
(capped settles are warnings on stderr and in the run's tables), 2 for bad
input or an output that cannot be written (one line on stderr), 1 for a
failure of the work itself, or a capped settle under ``--strict``; 130 when
interrupted.
"""
from __future__ import annotations

import argparse
import errno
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
    "ftlab.export",         # ftlab export
    "ftlab.ensemble.cli",   # ftlab ensemble
)

#: OSError numbers that mean "the user's file system refuses this output or
#: input": reported as one line naming the path, exit 2.  Anything else is a
#: bug or a system failure and keeps its traceback.
OS_ERRORS = {
    errno.ENOSPC: "no space left on the device; free some space or choose another --out",
    errno.EDQUOT: "disk quota exceeded; free some space or choose another --out",
    errno.EROFS: "the file system is read-only; choose another --out",
    errno.EACCES: "permission denied; choose a path you can write, or change its permissions",
    errno.EPERM: "operation not permitted; choose a path you can write, or change its permissions",
    errno.EISDIR: "is a folder, expected a file",
    errno.ENOTDIR: "a part of this path is a file, not a folder; choose another path",
    errno.EEXIST: "exists already (as a file where a folder was expected?); choose another path",
    errno.ENOENT: "file or folder not found",
    errno.ENAMETOOLONG: "the file name is too long; choose a shorter path",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ftlab",
        description="Freeze-thaw compaction of granular packings: "
        "frames -> heights -> eta(n), DEM simulation, Voronoi structure, fits, report.",
    )
    parser.add_argument("--version", action="version", version=f"ftlab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def os_error_line(exc: OSError) -> str | None:
    """The one-line message for a file-system refusal, or None for an
    OSError that is not one (that one is re-raised with its traceback)."""
    why = OS_ERRORS.get(exc.errno)
    if why is None:
        return None
    path = exc.filename if exc.filename is not None else "(path unknown)"
    if exc.filename2 is not None:
        path = f"{path} -> {exc.filename2}"
    return f"{path}: {why}"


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
    except OSError as exc:
        line = os_error_line(exc)
        if line is None:
            raise
        print(f"ftlab: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ftlab: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
