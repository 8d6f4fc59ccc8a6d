"""ftlab: freeze-thaw compaction of granular packings.

Frames -> heights -> eta(n); scene -> pile -> cycles -> eta(n);
packing -> Voronoi cells -> statistics; series -> fits -> report.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("ftlab")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
