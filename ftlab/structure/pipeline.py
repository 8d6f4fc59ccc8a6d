"""One call from a packing to its cells and bulk statistics."""
from __future__ import annotations

from ftlab.structure.stats import bulk_summary
from ftlab.structure.tessellation import voronoi_cells


def analyze(positions, radii, container, *, ids=None, bulk_margin: float = 2.0, top=None,
            engine: str = "qhull", wall: str = "prism", wall_facets: int = 1024, cells: str = "all",
            v_min=None):
    """Voronoi cells of a packing and their bulk statistics, in one call.

    Parameters
    ----------
    positions, radii, container, ids, bulk_margin, top, engine, wall, wall_facets, cells
        As :func:`ftlab.structure.tessellation.voronoi_cells` (lengths in the
        packing's units; ``bulk_margin`` in grain diameters).
    v_min : float, optional
        As :func:`ftlab.structure.stats.bulk_summary`.

    Returns
    -------
    (pandas.DataFrame, dict)
        The cells (one row per grain) and the bulk summary, which also
        records the engine, the wall model, the bulk margin and the
        free-surface height used.
    """
    cells = voronoi_cells(positions, radii, container, ids=ids, bulk_margin=bulk_margin, top=top,
                          engine=engine, wall=wall, wall_facets=wall_facets, cells=cells)
    summary = bulk_summary(cells, v_min=v_min)
    summary.update(n_cells=int(len(cells)), engine=cells.attrs.get("engine"), wall=cells.attrs.get("wall"),
                   bulk_margin=cells.attrs.get("bulk_margin"), grain_diameter=cells.attrs.get("grain_diameter"),
                   z_surface=cells.attrs.get("z_surface"), container=cells.attrs.get("container"))
    return cells, summary
