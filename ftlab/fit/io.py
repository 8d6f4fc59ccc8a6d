"""Reading eta(n) series from the chain's tables, with one-line errors.

Each table ftlab writes fits without flags: the imaging chain's ``eta.csv``
(``eta`` with ``eta_err``), a simulation's ``cycles.csv`` or its run folder
(``eta_height``, the packing fraction from the bed height, the observable
the camera has too), an ensemble folder or its ``ensemble.csv``
(``eta_height_mean`` with ``eta_height_sem``, one series per scene) and
``realisations.csv`` (``eta_height`` of every realisation, pooled per scene).
"""
from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ftlab.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

#: one series as read: x, y (float64, shape (N,)) and sigma (or None)
Series = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]

#: x columns tried in order when none is named
X_DEFAULTS = ("n", "cycle")
#: y columns tried in order when none is named (see the module docstring)
Y_DEFAULTS = ("eta", "eta_height_mean", "eta_height", "eta_bulk_mean", "eta_bulk")
#: sigma column used automatically for y_col == "eta"
SIGMA_DEFAULT = "eta_err"


def resolve_table(path: str | os.PathLike[str]) -> Path:
    """The table behind ``path``: itself for a file, ``ensemble.csv`` for an
    ensemble folder (it holds ``ensemble.csv`` and ``realisations.csv``),
    ``cycles.csv`` for a run folder.

    Raises
    ------
    InputError
        A missing path, or a folder that is neither.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: file not found")
    if not p.is_dir():
        return p
    if (p / "ensemble.csv").is_file() and (p / "realisations.csv").is_file():
        return p / "ensemble.csv"
    if (p / "cycles.csv").is_file():
        return p / "cycles.csv"
    raise InputError(f"{p}: is a directory, expected a CSV table, a run folder (cycles.csv) or an ensemble "
                     "folder (ensemble.csv and realisations.csv)")


def auto_columns(
    columns: Iterable[str], y_col: str | None = None, sigma_col: str | None = None
) -> tuple[str | None, str | None, bool]:
    """The (y, sigma) columns used for a table with ``columns``.

    ``y_col`` None: the first of :data:`Y_DEFAULTS` present. ``sigma_col``
    None: ``eta_err`` for y ``eta``, ``<base>_sem`` for y ``<base>_mean``
    (the standard error of an ensemble mean), when present; ``"none"``: no
    weights. Returns ``(y_col, sigma_col, sigma_is_automatic)``; y is None
    when no default column is present.
    """
    cols = list(columns)
    if y_col is None:
        y_col = next((c for c in Y_DEFAULTS if c in cols), None)
    auto = False
    if sigma_col is None and y_col is not None:
        cand = SIGMA_DEFAULT if y_col == "eta" else (y_col[:-5] + "_sem" if y_col.endswith("_mean") else None)
        if cand in cols:
            sigma_col, auto = cand, True
    if sigma_col is not None and str(sigma_col).lower() == "none":
        sigma_col = None
    return y_col, sigma_col, auto


def read_tables(
    path: str | os.PathLike[str],
    x_col: str | None = None,
    y_col: str | None = None,
    sigma_col: str | None = None,
) -> list[tuple[str, Series, str | None]]:
    """Every series in a table: one per scene of an ensemble table, else one.

    Parameters
    ----------
    path, x_col, y_col, sigma_col
        As :func:`read_series`.

    Returns
    -------
    list of (label, (x, y, sigma), y_col)
        ``label`` is the table's name, with ``:scene`` for ensemble tables.
    """
    import pandas as pd

    table = resolve_table(path)
    label = table.parent.name if table.name in ("cycles.csv", "ensemble.csv") else table.stem
    try:
        head = pd.read_csv(table, dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError):
        head = None  # read_series names the problem
    scenes = []
    if head is not None and "scene" in [c.strip() for c in head.columns]:
        head.columns = [c.strip() for c in head.columns]
        scenes = list(dict.fromkeys(s.strip() for s in head["scene"]))
    y_used = auto_columns([] if head is None else [c.strip() for c in head.columns], y_col, sigma_col)[0]
    if len(scenes) > 1:
        return [(f"{label}:{sc}", read_series(table, x_col, y_col, sigma_col, scene=sc), y_used) for sc in scenes]
    return [(label, read_series(table, x_col, y_col, sigma_col), y_used)]


def read_series(
    path: str | os.PathLike[str],
    x_col: str | None = None,
    y_col: str | None = None,
    sigma_col: str | None = None,
    scene: str | None = None,
) -> Series:
    """Read (x, y, sigma) from a CSV table (header row, comma-separated).

    Parameters
    ----------
    path : str or os.PathLike
        CSV file, e.g. the output of ``ftlab images cycles`` (columns
        ``cycle, time_s, h_grain_mm, eta, eta_err``), a simulation's
        ``cycles.csv`` (``cycle, eta_bulk, eta_height, ...``) or its run
        folder, an ensemble folder or its ``ensemble.csv`` /
        ``realisations.csv``.
    x_col : str, optional
        Independent variable; default ``n`` if present, else ``cycle``
        (``cycle`` in ensemble tables, whose ``n`` counts realisations).
    y_col : str, optional
        Response column; default the first present of ``eta``,
        ``eta_height_mean``, ``eta_height``, ``eta_bulk_mean``, ``eta_bulk``.
    sigma_col : str, optional
        One-sigma errors of y.  Default: ``eta_err`` for y ``eta``,
        ``<base>_sem`` for y ``<base>_mean``, when that column exists, else
        no weights.  Pass ``"none"`` to switch the automatic choice off.
    scene : str, optional
        Rows of this scene only (tables with a ``scene`` column); needed
        when the table holds several.

    Returns
    -------
    x, y : ndarray, shape (N,)
    sigma : ndarray, shape (N,), or None

    Raises
    ------
    InputError
        One line naming the file, the column and the row (1-based line
        number in the file, the header being line 1) for: a missing file or
        column, a non-numeric or empty cell, NaN/inf, a non-positive sigma,
        fewer than 3 rows, constant y.
    """
    import pandas as pd

    p = os.fspath(resolve_table(path))
    try:
        df = pd.read_csv(p, dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise InputError(f"{p}: the file is empty; expected a CSV table with a header row") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{p}: not a readable CSV table ({first})") from None
    df.columns = [str(c).strip() for c in df.columns]
    cols = list(df.columns)
    found = ", ".join(cols) if cols else "(none)"
    if x_col is None and "scene" in cols and "cycle" in cols:
        x_col = "cycle"  # ensemble tables: their 'n' counts realisations
    if x_col is None:
        x_col = next((c for c in X_DEFAULTS if c in cols), None)
        if x_col is None:
            raise InputError(
                f"{p}: no x column: neither 'n' nor 'cycle' is present (choose one with "
                f"--x-col); columns found: {found}"
            )
    y_col, sigma_col, auto_sigma = auto_columns(cols, y_col, sigma_col)
    if y_col is None:
        raise InputError(f"{p}: column 'eta' is missing; columns found: {found}; the y column is the first of "
                         f"{', '.join(Y_DEFAULTS)} present, or the one named with --y-col")
    if "scene" in cols:
        names = list(dict.fromkeys(v.strip() for v in df["scene"]))
        if scene is None and len(names) > 1:
            raise InputError(f"{p}: holds scenes {', '.join(names)}; choose one (scene=...)")
        if scene is not None:
            if scene not in names:
                raise InputError(f"{p}: no rows of scene '{scene}'; scenes found: {', '.join(names)}")
            df = df[df["scene"].str.strip() == scene]
    for c in (x_col, y_col, sigma_col):
        if c is not None and c not in cols:
            raise InputError(f"{p}: column '{c}' is missing; columns found: {found}")
    x = _numeric(df[x_col], p, x_col)
    y = _numeric(df[y_col], p, y_col)
    s = None if sigma_col is None else _numeric(df[sigma_col], p, sigma_col)
    if len(y) < 3:
        raise InputError(f"{p}: {len(y)} data row(s); a fit needs at least 3 (more than its parameters)")
    if s is not None:
        bad = np.flatnonzero(s <= 0)
        if bad.size:
            how = " (used automatically; pass --sigma-col none to fit unweighted)" if auto_sigma else ""
            raise InputError(
                f"{p}: column '{sigma_col}'{how} must be > 0, got {s[bad[0]]:g} at row {bad[0] + 2}"
            )
    if np.ptp(y) == 0:
        raise InputError(f"{p}: column '{y_col}' is constant ({y[0]:g} in every row): nothing to fit")
    if np.ptp(x) == 0:
        raise InputError(f"{p}: column '{x_col}' is constant ({x[0]:g} in every row): nothing to fit")
    return x, y, s


def _numeric(col: pd.Series, path: str, name: str) -> np.ndarray:
    """Column of strings -> float64, naming the first bad cell's row."""
    vals = np.empty(len(col), dtype=float)
    for i, cell in enumerate(col.tolist()):
        text = "" if cell is None or (isinstance(cell, float) and cell != cell) else str(cell).strip()
        row = i + 2  # line number in the file: header is line 1
        if text == "":
            raise InputError(f"{path}: column '{name}' row {row}: empty cell, expected a number")
        try:
            v = float(text)
        except ValueError:
            raise InputError(
                f"{path}: column '{name}' row {row}: '{text}' is not a number"
            ) from None
        if not np.isfinite(v):
            raise InputError(f"{path}: column '{name}' row {row}: {text} (expected a finite number)")
        vals[i] = v
    return vals
