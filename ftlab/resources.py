"""Files that ship with ftlab: the scenes and the sample inputs.

They are package data (``ftlab/_data/``), so a wheel install finds them as a
checkout does. In a checkout ``ftlab/_data/scenes`` and
``ftlab/_data/sample_data`` are links to the repository's ``scenes/`` and
``sample_data/``, the paths that the docs and tests use.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from ftlab.errors import InputError

__all__ = ["data_dir", "scene_path", "sample_path", "list_scenes"]


def data_dir() -> Path:
    """Folder holding ``scenes/`` and ``sample_data/`` (installed or checkout)."""
    return Path(str(files("ftlab"))) / "_data"


def list_scenes() -> list[str]:
    """Names of the shipped scenes (``quick_loose``, ``paper_dense``, ...), sorted."""
    return sorted(p.stem for p in (data_dir() / "scenes").glob("*.toml"))


def scene_path(name: str) -> Path:
    """Path of a shipped scene.

    Parameters
    ----------
    name : str
        ``quick_loose``, ``quick_loose.toml`` or ``scenes/quick_loose.toml``.

    Returns
    -------
    Path
        The TOML file, in the installed package or the checkout.

    Raises
    ------
    InputError
        No such scene; the message lists the shipped ones.
    """
    stem = Path(name).name
    if stem.endswith(".toml"):
        stem = stem[:-5]
    p = data_dir() / "scenes" / f"{stem}.toml"
    if not p.is_file():
        raise InputError(f"scene '{name}' does not ship with ftlab; shipped scenes: {', '.join(list_scenes())}")
    return p


def sample_path(relative: str = "") -> Path:
    """Path of a shipped sample input, e.g. ``sample_path("eta_loose.csv")``
    or ``sample_path("frames_loose")`` (a folder); ``""`` is the folder itself.

    Raises
    ------
    InputError
        Nothing of that name in the sample data.
    """
    rel = Path(relative)
    if rel.parts[:1] == ("sample_data",):
        rel = Path(*rel.parts[1:])
    p = data_dir() / "sample_data" / rel
    if not p.exists():
        raise InputError(f"sample_data/{rel}: not in ftlab's sample data; see {data_dir() / 'sample_data'}")
    return p
