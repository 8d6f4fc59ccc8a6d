"""numba kernels of the synthetic-frame renderer (plain arrays, no units).

Coordinates are image pixels with pixel centres at integer (x = column,
y = row) positions; rows grow downwards.
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def draw_beads(trans, cx, cy, r, x_lo, x_hi, t_centre, t_rim, rim_power):
    """Multiply ``trans`` (H, W) by the transmission of back-lit ball lenses.

    Bead i is a disc of radius r[i] px centred at (cx[i], cy[i]). Inside it
    the transmission falls from ``t_centre`` on the axis to ``t_rim`` at the
    edge as t_centre + (t_rim - t_centre) * rho**rim_power (rho = d / r);
    the edge is anti-aliased with the coverage clip(r - d + 0.5, 0, 1), whose
    half-level lies exactly on the geometric edge d = r. Only columns with
    x_lo < x < x_hi (the tube's inner width) are drawn.
    """
    H, W = trans.shape
    for i in range(cx.shape[0]):
        ri = r[i]
        y0 = max(int(math.floor(cy[i] - ri - 1.0)), 0)
        y1 = min(int(math.ceil(cy[i] + ri + 1.0)), H - 1)
        xa = max(int(math.floor(cx[i] - ri - 1.0)), 0)
        xb = min(int(math.ceil(cx[i] + ri + 1.0)), W - 1)
        for y in range(y0, y1 + 1):
            dy = y - cy[i]
            for x in range(xa, xb + 1):
                if x <= x_lo[y] or x >= x_hi[y]:
                    continue
                dx = x - cx[i]
                d = math.sqrt(dx * dx + dy * dy)
                cov = ri - d + 0.5
                if cov <= 0.0:
                    continue
                if cov > 1.0:
                    cov = 1.0
                rho = d / ri
                if rho > 1.0:
                    rho = 1.0
                if rim_power == 3.0:
                    pw = rho * rho * rho
                else:
                    pw = rho ** rim_power
                t = t_centre + (t_rim - t_centre) * pw
                trans[y, x] *= 1.0 - cov * (1.0 - t)


@numba.njit(cache=True)
def bead_top_profile(cx, cy, r, W):
    """Topmost bead row at each integer column: min over beads covering the
    column x of cy - sqrt(r**2 - (x - cx)**2); +inf where no bead covers it."""
    prof = np.full(W, np.inf)
    for i in range(cx.shape[0]):
        ri = r[i]
        xa = max(int(math.ceil(cx[i] - ri)), 0)
        xb = min(int(math.floor(cx[i] + ri)), W - 1)
        for x in range(xa, xb + 1):
            dx = x - cx[i]
            h2 = ri * ri - dx * dx
            if h2 < 0.0:
                continue
            top = cy[i] - math.sqrt(h2)
            if top < prof[x]:
                prof[x] = top
    return prof
