"""Voronoi structure of a packing: cells -> bulk statistics -> figures.

packing (positions, radii, container) -> ``voronoi_cells`` (one row per grain)
-> ``bulk_summary`` (mu_v, sigma_v, eta, k, KS distance) -> ``plot_pdf`` /
``plot_sigma_eta``. ``read_packing`` reads ftlab snapshots, LAMMPS/LIGGGHTS
dumps and plain CSV/npz files. See docs/structure.md.

The names are imported lazily (PEP 562), so that ``ftlab.structure.cli`` and
``ftlab --help`` stay light.
"""
from importlib import import_module

_WHERE = {
    "Cylinder": "containers", "PeriodicBox": "containers",
    "Packing": "io", "read_packing": "io",
    "analyze": "pipeline",
    "aste_guide": "plot", "plot_pdf": "plot", "plot_sigma_eta": "plot",
    "bulk_summary": "stats", "gamma_pdf_std": "stats", "standardized": "stats",
    "prism_radius": "tessellation", "voronoi_cells": "tessellation",
}

__all__ = sorted(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        value = getattr(import_module(f"ftlab.structure.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ftlab.structure' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
