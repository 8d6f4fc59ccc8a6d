"""One validator for every TOML table of a scene: frozen dataclasses typed by their annotations.

`read_table(cls, table, where)` builds ``cls`` (a frozen dataclass) from one
parsed TOML table: unknown keys and wrong types raise `InputError` naming
the file, the table, the key and what was expected. The field's annotation
says what a key takes:

- ``int``, ``float`` (finite; an integer is accepted), ``bool``, ``str``;
- ``tuple``: a list of as many values as the default, each of the default's type;
- ``object``: anything (the table's own validation checks it, e.g. ``time.dt``);
- ``float | None``: a number, or "inherit" (None: the value of another key,
  named in the field's comment). TOML has no null: "inherit" is spelled by
  leaving the key out. A negative number still means "inherit" (the
  spelling of scenes written before None existed), and `scene.toml` files
  written by ftlab leave inheriting keys out.
"""
from __future__ import annotations

import math
from dataclasses import fields

from ftlab.errors import InputError

_WHAT = {"int": "an integer", "float": "a number", "bool": "true or false", "str": "a string"}


def check_value(where, key, kind, default, value):
    if kind == "bool":
        ok = isinstance(value, bool)
    elif kind == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "float":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            raise InputError(f"{where}: key '{key}' must be finite, got {value!r}")
        value = float(value) if ok else value
    elif kind == "str":
        ok = isinstance(value, str)
    elif kind == "tuple":
        if not isinstance(value, list) or len(value) != len(default):
            raise InputError(f"{where}: key '{key}' must be a list of {len(default)} values, got {value!r}")
        return tuple(check_value(where, key, type(d).__name__, d, v) for d, v in zip(default, value))
    else:
        return value
    if not ok:
        raise InputError(f"{where}: key '{key}' must be {_WHAT[kind]} (type {kind}), got {value!r}")
    return value


def read_table(cls, table: dict | None, where: str):
    """``cls(**table)`` after checking every key against ``cls``'s fields
    (``where``: "FILE: table [NAME]", the start of every message)."""
    if table is None:
        return cls()
    if not isinstance(table, dict):
        raise InputError(f"{where}: must be a table, got {table!r}")
    known = {f.name: f for f in fields(cls)}
    kw = {}
    for key, value in table.items():
        if key not in known:
            raise InputError(f"{where}: unknown key '{key}'; known keys: " + ", ".join(sorted(known)))
        f = known[key]
        kind = str(f.type).replace(" ", "")
        if kind == "float|None":
            v = check_value(where, key, "float", None, value)
            kw[key] = None if v < 0 else v
        else:
            kw[key] = check_value(where, key, kind, f.default, value)
    return cls(**kw)


class FromTable:
    """A frozen dataclass that is one TOML table (its name: ``TABLE``), read by
    `read_table` and then checked by the class's own ``_validate(where)``."""

    TABLE = ""

    @classmethod
    def from_table(cls, table, source: str = "<scene>"):
        """Validate a raw table (None: all defaults; an instance: itself):
        unknown keys and wrong types raise InputError naming the key, then
        ``_validate`` checks the values."""
        if isinstance(table, cls):
            return table
        where = f"{source}: table [{cls.TABLE}]"
        cfg = read_table(cls, table, where)
        cfg._validate(where)
        return cfg

    def _validate(self, where: str) -> None:
        """Range checks beyond the types (none by default)."""


def table_dict(obj) -> dict:
    """A config dataclass as a TOML table: tuples as lists, inheriting (None) keys left out."""
    out = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if v is None:
            continue
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out
