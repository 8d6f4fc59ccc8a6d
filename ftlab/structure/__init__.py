"""Voronoi structure of a packing: cells -> bulk statistics -> figures.

packing (positions, radii, container) -> ``voronoi_cells`` (one row per grain)
-> ``bulk_summary`` (mu_v, sigma_v, eta, k, KS distance) -> ``plot_pdf`` /
``plot_sigma_eta``. ``read_packing`` reads ftlab snapshots, LAMMPS/LIGGGHTS
dumps and plain CSV/npz files.
"""
from ftlab.structure.containers import Cylinder, PeriodicBox
from ftlab.structure.tessellation import voronoi_cells

__all__ = ["Cylinder", "PeriodicBox", "voronoi_cells"]
