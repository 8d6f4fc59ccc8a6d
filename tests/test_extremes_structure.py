"""Numerical stability at the extremes, the Voronoi structure: the rows of
docs/stability.md that no other test pins.

Each test drives ftlab to one extreme and asserts either a number against an
independent reference (analytic, conservation, the renderer's geometric
truth) or the specific error / quality flag ftlab must give there. Tests
marked ``xfail(strict=True)`` state how ftlab *should* behave where it does
not yet (reported to the lead). Small on purpose.
"""
from __future__ import annotations


import numpy as np
import pytest

from ftlab.errors import InputError

D = 1e-3  # grain diameter, m


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def test_too_few_points_for_a_tessellation_are_refused():
    # A 3-D Delaunay tessellation needs at least 5 points (4 make one
    # tetrahedron with no interior cell); 0 and 3 grains are refused by name
    # before any kernel runs (so this test compiles nothing).
    from ftlab.structure import Cylinder, voronoi_cells

    P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 2.0], [0.0, 1.0, 3.0]])
    for pts in (P, P[:0]):
        with pytest.raises(InputError, match=rf"need at least 5 points for a 3-D tessellation, got {len(pts)}"):
            voronoi_cells(pts, 0.5, Cylinder(3.0, 0.0, 6.0))
