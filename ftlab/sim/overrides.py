"""Scene overrides: dotted keys set on a parsed scene TOML dict.

One implementation for ``ftlab sim run SCENE --set KEY=VALUE`` and for the
sweeps (`ftlab.sweep`): ``"contact.kn"`` names key ``kn`` of table
``[contact]``, ``"seed"`` a top-level key.
"""
from __future__ import annotations

import copy
import tomllib

from ftlab.errors import InputError


def parse_sets(items, where: str = "--set") -> dict:
    """``["contact.kn=8000", 'freeze_thaw.pile="P/pile.npz"']`` -> {dotted key: value}.

    VALUE is a TOML literal: numbers, true/false, quoted strings, arrays.
    """
    out = {}
    for item in items or ():
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq or not key or any(not part for part in key.split(".")):
            raise InputError(f"{where} {item!r}: expected TABLE.KEY=VALUE (or seed=N), "
                             "e.g. --set contact.kn=8000")
        try:
            out[key] = tomllib.loads(f"v = {val.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise InputError(f"{where} {item!r}: VALUE must be a TOML literal (quote strings: "
                             f"{key}='\"text\"')") from None
    return out


def apply_overrides(scene: dict, overrides: dict, where: str = "sweep") -> dict:
    """A deep copy of `scene` with dotted keys (``"contact.kn"``) set."""
    out = copy.deepcopy(scene)
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = out
        for part in parts[:-1]:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise InputError(f"{where}: override {dotted!r}: {part!r} is a value, not a table")
            node = nxt
        node[parts[-1]] = value
    return out
