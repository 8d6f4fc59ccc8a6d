"""Parameter sweeps over scenes, on a local process pool or a Dask cluster.

A sweep is a base scene plus overrides (grids and lists) and seeds; every
point becomes one run folder with its own resolved scene, checkpoints and
status, so that a killed sweep resumes where it stopped.
"""
from ftlab.sweep.sweep import SweepSpec, expand, gather, load_sweep, run_sweep

__all__ = ["SweepSpec", "expand", "gather", "load_sweep", "run_sweep"]
