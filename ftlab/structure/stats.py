"""Statistics of bulk Voronoi volumes: mu_v, sigma_v, eta, the Aste–Di Matteo k.

References
----------
T. Aste and T. Di Matteo, "Emergence of Gamma distributions in granular
materials and packing models", Phys. Rev. E 77, 021309 (2008), and Eur.
Phys. J. B 64, 511 (2008): the volumes V of Voronoi cells follow the k-Gamma
distribution

    f(V) = k^k (V - V_min)^(k-1) / (Gamma(k) (mu_v - V_min)^k)
           * exp(-k (V - V_min) / (mu_v - V_min)),

with k = (mu_v - V_min)^2 / sigma_v^2. In standard form x = (V - mu_v)/sigma_v
this is y = k + x sqrt(k) ~ Gamma(k, 1): pdf(x) = sqrt(k) g_k(k + x sqrt(k)).
"""
from __future__ import annotations

import numpy as np

from ftlab.errors import InputError

#: Volume of the regular dodecahedron circumscribed about a sphere of diameter
#: d, in units of d^3: the smallest Voronoi cell an equal sphere can have
#: (Fejes Toth's dodecahedral bound, Hales & McLaughlin 2010), used as V_min by
#: Aste & Di Matteo. V = (15 + 7 sqrt 5)/4 a^3 with inradius d/2 = a/2 sqrt((25 + 11 sqrt 5)/10).
DODECAHEDRON_D3 = float((15 + 7 * np.sqrt(5)) / 4 * (1.0 / np.sqrt((25 + 11 * np.sqrt(5)) / 10)) ** 3)
#: The FCC cell (rhombic dodecahedron) of touching spheres of diameter d: sqrt(2)/2 d^3.
RHOMBIC_DODECAHEDRON_D3 = float(np.sqrt(2) / 2)
#: Fewer bulk cells than this and bulk_summary refuses.
MIN_BULK = 8


def gamma_pdf_std(x, k):
    """PDF of the standardised k-Gamma variable x = (V - mu)/sigma (zero below -sqrt(k))."""
    from scipy.stats import gamma
    x = np.asarray(x, float)
    sk = np.sqrt(k)
    with np.errstate(under="ignore"):  # far tails underflow to 0, as they should
        return sk * gamma.pdf(k + x * sk, k)


def gamma_cdf_std(x, k):
    from scipy.stats import gamma
    x = np.asarray(x, float)
    with np.errstate(under="ignore"):
        return gamma.cdf(k + x * np.sqrt(k), k)


def _volumes(cells, what="cells"):
    import pandas as pd
    if isinstance(cells, pd.DataFrame):
        for c in ("volume", "bulk", "radius"):
            if c not in cells.columns:
                raise InputError(f"{what}: column '{c}' missing; columns found: {', '.join(cells.columns)}")
        sel = cells["bulk"].to_numpy() == 1
        if "volume_ok" in cells.columns:
            sel &= cells["volume_ok"].to_numpy() == 1
        return cells["volume"].to_numpy(float)[sel], cells["radius"].to_numpy(float)[sel]
    v = np.asarray(cells, float).ravel()
    return v, None


def bulk_summary(cells_df, *, v_min=None, grain_volume=None) -> dict:
    """Statistics of the bulk cells (``bulk == 1`` and ``volume_ok == 1``).

    Parameters
    ----------
    cells_df : DataFrame from ``voronoi_cells`` (or an array of volumes, then
        ``grain_volume`` is needed for eta and V_min)
    v_min : float or "dodecahedron" or "fcc" or None
        V_min of the k formula, length^3. Default (None = "dodecahedron"):
        0.6938 <d^3>, the regular dodecahedron circumscribed about the grain
        (the smallest possible Voronoi cell of an equal sphere), as Aste & Di
        Matteo. "fcc": the rhombic dodecahedron sqrt(2)/2 <d^3> (0.7071 <d^3>).
        A number: that volume (0 for point sets).
    grain_volume : float, optional
        Volume of one grain when ``cells_df`` is a bare array.

    Returns
    -------
    dict with ``n_bulk``, ``mu_v`` (mean bulk volume), ``sigma_v`` (sample
    standard deviation, ddof=1), ``eta`` (= sum of bulk grain volumes / sum of
    bulk cell volumes = V_grain/mu_v for equal grains), ``v_min``, ``k`` =
    (mu_v - V_min)^2 / sigma_v^2, ``ks`` (Kolmogorov–Smirnov distance of
    (V - mu_v)/sigma_v to the standard k-Gamma), ``v_min_rule``.

    Raises
    ------
    InputError
        Fewer than ``MIN_BULK`` (8) bulk cells, or mu_v <= V_min.
    """
    V, rad = _volumes(cells_df)
    n = int(V.size)
    if n < MIN_BULK:
        raise InputError(f"bulk: only {n} bulk cell(s), at least {MIN_BULK} needed; lower --bulk-margin "
                         f"or analyse a larger packing")
    if rad is not None:
        vg = 4.0 / 3.0 * np.pi * rad**3
        d3 = float(np.mean((2 * rad) ** 3))
    elif grain_volume is not None:
        vg = np.full(n, float(grain_volume))
        d3 = float(grain_volume) * 6 / np.pi
    else:
        vg = None
        d3 = None
    rule = v_min if isinstance(v_min, str) or v_min is None else "given"
    if v_min is None or v_min == "dodecahedron":
        if d3 is None:
            raise InputError("bulk_summary: V_min by rule needs grain sizes; give v_min= or grain_volume=")
        vmin = DODECAHEDRON_D3 * d3
        rule = "dodecahedron"
    elif v_min == "fcc":
        if d3 is None:
            raise InputError("bulk_summary: V_min by rule needs grain sizes; give v_min= or grain_volume=")
        vmin = RHOMBIC_DODECAHEDRON_D3 * d3
    elif isinstance(v_min, str):
        raise InputError(f"v_min: expected a volume, 'dodecahedron' or 'fcc', got {v_min!r}")
    else:
        vmin = float(v_min)
    mu = float(V.mean())
    sigma = float(V.std(ddof=1))
    out = {"n_bulk": n, "mu_v": mu, "sigma_v": sigma,
           "eta": float(vg.sum() / V.sum()) if vg is not None else None,
           "v_min": vmin, "v_min_rule": rule}
    if sigma <= 0:
        out.update(k=None, ks=None, warning="all bulk cells have the same volume (a lattice): k is infinite")
        return out
    if not mu > vmin:
        raise InputError(f"bulk: mean cell volume {mu:.6g} is not above V_min = {vmin:.6g}; "
                         f"overlapping grains or wrong radii?")
    k = (mu - vmin) ** 2 / sigma**2
    x = np.sort((V - mu) / sigma)
    F = gamma_cdf_std(x, k)
    i = np.arange(1, n + 1)
    ks = float(max(np.max(i / n - F), np.max(F - (i - 1) / n)))
    out.update(k=float(k), ks=ks)
    return out


def standardized(cells) -> np.ndarray:
    """(V - mu_v)/sigma_v of the bulk cells (or of an array of volumes)."""
    V, _ = _volumes(cells)
    if V.size < 2:
        raise InputError(f"bulk: only {V.size} bulk cell(s) to standardise")
    sd = V.std(ddof=1)
    if not sd > 0:
        raise InputError(f"bulk: all {V.size} bulk cells have the same volume (a lattice): "
                         "sigma_v = 0, no standardised volume PDF")
    return (V - V.mean()) / sd
