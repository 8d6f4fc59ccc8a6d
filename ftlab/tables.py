"""Reading the CSV tables ftlab's stages hand each other (heights, eta,
cycles, cells, times, temperature): one reader, one set of error messages."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ftlab.errors import InputError

__all__ = ["read_table"]


def read_table(path, required: Sequence[str], what: str):
    """Read the CSV table ``path`` as a DataFrame with at least the ``required``
    columns (names stripped of surrounding spaces) and one row.

    ``what`` names the table in the messages ("a heights table"). Every
    problem is one InputError naming the file: not found, a folder, not a
    readable CSV, a missing column (with the columns found), no rows.
    """
    import pandas as pd

    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a folder; expected {what} (a CSV file)")
    if not p.is_file():
        raise InputError(f"{p}: {what} not found")
    try:
        df = pd.read_csv(p)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: not a readable CSV table ({str(exc).splitlines()[0]}); expected {what}") from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise InputError(f"{p}: column '{missing[0]}' is missing for {what}; expected {', '.join(required)}; "
                         f"columns found: {', '.join(df.columns) or '(none)'}")
    if len(df) == 0:
        raise InputError(f"{p}: {what} has no rows")
    return df
