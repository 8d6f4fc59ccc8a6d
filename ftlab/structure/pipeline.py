"""One call from a packing to its cells and bulk statistics."""
from __future__ import annotations

from ftlab.structure.stats import bulk_summary
from ftlab.structure.tessellation import voronoi_cells


def analyze(positions, radii, container, *, v_min=None, **kw):
    """``voronoi_cells(positions, radii, container, **kw)`` then ``bulk_summary``.

    Returns ``(cells_df, summary)``; the summary also records the engine, the
    wall model, the bulk margin and the free-surface height used.
    """
    cells = voronoi_cells(positions, radii, container, **kw)
    summary = bulk_summary(cells, v_min=v_min)
    summary.update(n_cells=int(len(cells)), engine=cells.attrs.get("engine"), wall=cells.attrs.get("wall"),
                   bulk_margin=cells.attrs.get("bulk_margin"), grain_diameter=cells.attrs.get("grain_diameter"),
                   z_surface=cells.attrs.get("z_surface"), container=cells.attrs.get("container"))
    return cells, summary
