"""Compaction-law fits on lmfit: single series, global (shared-parameter)
fits, law comparison, input reading and plots.

>>> from ftlab.fit import fit_law, read_series
>>> x, y, s = read_series("sample_data/eta_loose.csv")      # doctest: +SKIP
>>> print(fit_law(x, y, s, law="mehta").table())           # doctest: +SKIP

The names below load lazily (PEP 562), so that ``ftlab.fit.cli`` - imported
by ``ftlab --help`` - does not pull in lmfit, scipy and matplotlib.
"""
from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LAWS": "ftlab.fit.laws",
    "mehta": "ftlab.fit.laws",
    "kww": "ftlab.fit.laws",
    "nowak": "ftlab.fit.laws",
    "FitReport": "ftlab.fit.report",
    "ParamReport": "ftlab.fit.report",
    "fit_law": "ftlab.fit.core",
    "fit_model": "ftlab.fit.core",
    "compare_laws": "ftlab.fit.core",
    "f_test": "ftlab.fit.core",
    "validate": "ftlab.fit.core",
    "GlobalFitReport": "ftlab.fit.global_fit",
    "fit_global": "ftlab.fit.global_fit",
    "read_series": "ftlab.fit.io",
    "plot_fit": "ftlab.fit.plot",
    "plot_global": "ftlab.fit.plot",
    "plot_many": "ftlab.fit.plot",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'ftlab.fit' has no attribute {name!r}")
    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
