"""Checks on the outputs a command will write, done before any work.

A run that would only fail at its last write (a read-only folder, a file
where a folder belongs) is refused up front with one line naming the path,
so that nothing computed is lost.  `ftlab.cli.main` turns the rest of the
file-system refusals (a disk that fills up mid-run) into one line too.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ftlab.errors import InputError


def check_writable(folder: str | os.PathLike, what: str) -> None:
    """Raise InputError unless a file can be created in ``folder``.

    Probes by creating (and removing) a temporary file: ``os.access`` says
    yes to root on a read-only mount.  ``what`` names the option, e.g.
    ``"--plot fig.png"``.
    """
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"{what}: cannot write in folder {folder} ({reason}); "
                         "choose a folder you can write") from None


def check_out_file(path: str | os.PathLike, what: str) -> Path:
    """An output file's path: its folder must exist and be writable, and
    the path must not be a folder.  Returns it as a Path."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{what}: is a folder; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{what}: folder {parent} does not exist; create it first")
    check_writable(parent, what)
    return p


def check_out_dir(path: str | os.PathLike, what: str) -> Path:
    """An output folder's path: it is a folder or does not exist yet, and
    its nearest existing ancestor is a writable folder.  Returns it as a Path."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{what}: is a file, not a folder; choose a new folder name "
                         "(or a run folder to --resume)")
    q = p
    while not q.exists():
        if q.parent == q:
            break
        q = q.parent
    if q.exists() and not q.is_dir():
        raise InputError(f"{what}: {q} is a file, so {p} cannot be created; choose another path")
    check_writable(q, what)
    return p
