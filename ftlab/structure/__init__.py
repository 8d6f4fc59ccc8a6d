"""Voronoi structure of a packing: cells -> bulk statistics -> figures.

packing (positions, radii, container) -> ``voronoi_cells`` (one row per grain)
-> ``bulk_summary`` (mu_v, sigma_v, eta, k, KS distance) -> ``plot_pdf`` /
``plot_sigma_eta``. ``read_packing`` reads ftlab snapshots, LAMMPS/LIGGGHTS
dumps and plain CSV/npz files. See docs/structure.md.
"""
from ftlab.structure.containers import Cylinder, PeriodicBox
from ftlab.structure.io import Packing, read_packing
from ftlab.structure.pipeline import analyze
from ftlab.structure.plot import aste_guide, plot_pdf, plot_sigma_eta
from ftlab.structure.stats import bulk_summary, gamma_pdf_std, standardized
from ftlab.structure.tessellation import prism_radius, voronoi_cells

__all__ = ["Cylinder", "PeriodicBox", "Packing", "read_packing", "voronoi_cells", "bulk_summary",
           "analyze", "plot_pdf", "plot_sigma_eta", "aste_guide", "gamma_pdf_std", "standardized",
           "prism_radius"]
