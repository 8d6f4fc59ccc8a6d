"""Compaction-law fits on lmfit: single series, global (shared-parameter)
fits, law comparison, input reading and plots.

>>> from ftlab.fit import fit_law, read_series
>>> x, y, s = read_series("sample_data/eta_loose.csv")      # doctest: +SKIP
>>> print(fit_law(x, y, s, law="mehta").table())           # doctest: +SKIP
"""
from ftlab.fit.laws import LAWS, mehta, kww, nowak
from ftlab.fit.report import FitReport, ParamReport
from ftlab.fit.core import fit_law, fit_model, compare_laws, f_test, validate
from ftlab.fit.global_fit import GlobalFitReport, fit_global
from ftlab.fit.io import read_series
from ftlab.fit.plot import plot_fit, plot_global, plot_many

__all__ = [
    "LAWS",
    "mehta",
    "kww",
    "nowak",
    "FitReport",
    "ParamReport",
    "GlobalFitReport",
    "fit_law",
    "fit_model",
    "fit_global",
    "compare_laws",
    "f_test",
    "validate",
    "read_series",
    "plot_fit",
    "plot_global",
    "plot_many",
]
