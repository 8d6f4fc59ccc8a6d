"""Reading one eta(n) series from a CSV table, with one-line errors."""
from __future__ import annotations

import os

import numpy as np

from ftlab.errors import InputError

#: x columns tried in order when none is named
X_DEFAULTS = ("n", "cycle")
#: sigma column used automatically for y_col == "eta"
SIGMA_DEFAULT = "eta_err"


def read_series(path, x_col=None, y_col="eta", sigma_col=None):
    """Read (x, y, sigma) from a CSV table (header row, comma-separated).

    Parameters
    ----------
    path : str or os.PathLike
        CSV file, e.g. the output of ``ftlab images cycles`` (columns
        ``cycle, time_s, h_grain_mm, eta, eta_err``) or a simulation's
        ``cycles.csv`` (``cycle, eta_bulk, ...``).
    x_col : str, optional
        Independent variable; default ``n`` if present, else ``cycle``.
    y_col : str
        Response column (default ``eta``).
    sigma_col : str, optional
        One-sigma errors of y.  Default: ``eta_err`` when ``y_col`` is
        ``eta`` and that column exists, else no weights.  Pass ``"none"`` to
        switch the automatic choice off.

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

    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError(f"{p}: file not found")
    if os.path.isdir(p):
        raise InputError(f"{p}: is a directory, expected a CSV table")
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
    if x_col is None:
        x_col = next((c for c in X_DEFAULTS if c in cols), None)
        if x_col is None:
            raise InputError(
                f"{p}: no x column: neither 'n' nor 'cycle' is present (choose one with "
                f"--x-col); columns found: {found}"
            )
    auto_sigma = False
    if sigma_col is None and y_col == "eta" and SIGMA_DEFAULT in cols:
        sigma_col, auto_sigma = SIGMA_DEFAULT, True
    if sigma_col is not None and str(sigma_col).lower() == "none":
        sigma_col = None
    for c in (x_col, y_col, sigma_col):
        if c is not None and c not in cols:
            raise InputError(f"{p}: column '{c}' is missing; columns found: {found}")
    out = []
    for c in (x_col, y_col, sigma_col):
        out.append(None if c is None else _numeric(df[c], p, c))
    x, y, s = out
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


def _numeric(col, path, name):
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
