"""Series -> fits -> report: the paper's figures from raw inputs, side by side.

``build_report`` composes the other stages (``ftlab.fit``, ``ftlab.imaging``,
``ftlab.structure``) into one self-contained HTML page with its figures and
tables; ``run_demo`` runs the whole chain on the shipped sample data.

This package's ``__init__`` stays light (``ftlab --help`` imports the CLI);
the public names load on first use.
"""
from __future__ import annotations

__all__ = ["build_report", "ExperimentInput", "SimulationInput", "run_demo"]


def __getattr__(name):
    if name in ("build_report", "ExperimentInput", "SimulationInput"):
        from ftlab.report import build

        return getattr(build, name)
    if name == "run_demo":
        from ftlab.report.demo import run_demo

        return run_demo
    raise AttributeError(f"module 'ftlab.report' has no attribute {name!r}")
