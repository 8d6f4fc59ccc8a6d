"""ftlab: freeze-thaw compaction of granular packings.

Frames -> heights -> eta(n); scene -> pile -> cycles -> eta(n);
packing -> Voronoi cells -> statistics; series -> fits -> report.

The main entry points are importable from here (loaded on first use, so
that ``import ftlab`` and ``ftlab --help`` stay light)::

    import ftlab
    heights = ftlab.process_frames(ftlab.sample_path("frames_loose"))
    eta = ftlab.cycles_from_heights(heights, eta0=0.573)
    fit = ftlab.fit_law(eta.cycle, eta.eta, eta.eta_err, law="mehta")
    fit.result                       # lmfit's ModelResult

==========================  ==============================================
imaging                     ``process_frames``, ``cycles_from_heights``,
                            ``render_series``
simulation                  ``load_scene``, ``make_pile``, ``run_protocol``,
                            ``load_snapshot``, ``save_snapshot``,
                            ``read_state``
structure                   ``read_packing``, ``analyze``,
                            ``voronoi_cells``, ``bulk_summary``
fits                        ``read_series``, ``fit_law``, ``fit_global``,
                            ``compare_laws``, ``FitReport``
report                      ``build_report``, ``ExperimentInput``,
                            ``SimulationInput``, ``run_demo``
exchange                    ``export_particles``, ``read_dump``,
                            ``read_xyz``
shipped files               ``scene_path``, ``sample_path``,
                            ``list_scenes``
==========================  ==============================================
"""
from __future__ import annotations

import importlib


def _installed_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ftlab")
    except PackageNotFoundError:  # a source tree on sys.path, not installed
        return "0.0.0+unknown"


__version__ = _installed_version()

#: public name -> module that defines it
_EXPORTS = {
    "process_frames": "ftlab.imaging.process",
    "cycles_from_heights": "ftlab.imaging.cycles",
    "render_series": "ftlab.imaging.synth",
    "load_scene": "ftlab.sim.scene",
    "make_pile": "ftlab.sim.pile",
    "run_protocol": "ftlab.sim.freeze_thaw",
    "load_snapshot": "ftlab.sim.io",
    "save_snapshot": "ftlab.sim.io",
    "read_state": "ftlab.sim.io",
    "read_packing": "ftlab.structure.io",
    "analyze": "ftlab.structure.pipeline",
    "voronoi_cells": "ftlab.structure.tessellation",
    "bulk_summary": "ftlab.structure.stats",
    "read_series": "ftlab.fit.io",
    "fit_law": "ftlab.fit.core",
    "fit_global": "ftlab.fit.global_fit",
    "compare_laws": "ftlab.fit.core",
    "FitReport": "ftlab.fit.report",
    "build_report": "ftlab.report.build",
    "ExperimentInput": "ftlab.report.build",
    "SimulationInput": "ftlab.report.build",
    "run_demo": "ftlab.report.demo",
    "export_particles": "ftlab.export",
    "read_dump": "ftlab.dump",
    "read_xyz": "ftlab.dump",
    "scene_path": "ftlab.resources",
    "sample_path": "ftlab.resources",
    "list_scenes": "ftlab.resources",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'ftlab' has no attribute {name!r}")
    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
