"""numba kernels of the interface detector (plain arrays, no units).

``resp`` is an edge-response image (rows x columns): the vertical intensity
derivative with the sign that makes the wanted edge positive. For each
column the kernel finds the *first* row, scanning in the given direction
from ``start``, where the response exceeds ``tau``, climbs to the local
maximum, and refines it to sub-pixel precision.

Sub-pixel methods (``method``): 0 parabola through the three samples around
the peak; 1 Gaussian (parabola through their logarithms; exact for a
Gaussian-blurred step, falls back to 0 where a sample is not positive);
2 centroid of the response above half the peak within +-3 rows.
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _refine(resp, i, c, method):
    n = resp.shape[0]
    if i <= 0 or i >= n - 1:
        return float(i), 0.0, np.nan
    a = resp[i - 1, c]
    b = resp[i, c]
    d = resp[i + 1, c]
    curv = a - 2.0 * b + d
    width = np.nan
    if method == 1 and a > 0.0 and b > 0.0 and d > 0.0:
        la = math.log(a)
        lb = math.log(b)
        ld = math.log(d)
        den = la - 2.0 * lb + ld
        if den < 0.0:
            off = 0.5 * (la - ld) / den
            width = math.sqrt(-1.0 / den)
            if off > 0.5:
                off = 0.5
            elif off < -0.5:
                off = -0.5
            return i + off, curv, width
    if method == 2:
        half = 0.5 * b
        s = 0.0
        m = 0.0
        for j in range(max(i - 3, 0), min(i + 4, n)):
            w = resp[j, c] - half
            if w > 0.0:
                s += w
                m += w * j
        if s > 0.0:
            return m / s, curv, width
    if curv < 0.0:
        off = 0.5 * (a - d) / curv
        if off > 0.5:
            off = 0.5
        elif off < -0.5:
            off = -0.5
        return i + off, curv, width
    return float(i), curv, width


@numba.njit(cache=True)
def first_edges(resp, start, stop, step, tau, method, rows, curv, width, peak):
    """Per column: first response above ``tau`` scanning from ``start`` towards
    ``stop`` (exclusive) with ``step`` = +1 (down) or -1 (up); the local
    maximum after it, refined. Writes ``rows`` (NaN if none), the discrete
    curvature ``curv`` and Gaussian width ``width`` at the peak, and ``peak``."""
    n, m = resp.shape
    for c in range(m):
        rows[c] = np.nan
        curv[c] = np.nan
        width[c] = np.nan
        peak[c] = np.nan
        i = start
        found = -1
        while (step > 0 and i < stop) or (step < 0 and i > stop):
            if 0 <= i < n and resp[i, c] > tau:
                found = i
                break
            i += step
        if found < 0:
            continue
        i = found
        while 0 <= i + step < n and ((step > 0 and i + step < stop) or (step < 0 and i + step > stop)) \
                and resp[i + step, c] >= resp[i, c]:
            i += step
        r, k, w = _refine(resp, i, c, method)
        rows[c] = r
        curv[c] = k
        width[c] = w
        peak[c] = resp[i, c]


@numba.njit(cache=True)
def window_edges(resp, lo, hi, tau, kappa, method, rows, curv, width, peak):
    """Per column c, within rows ``lo[c] <= i < hi[c]`` (skipped where
    ``lo[c] < 0``): the local maxima of the response above ``tau``; the first
    of them, from the top, whose value is at least ``kappa`` times the largest
    one, refined to sub-pixel. A weaker maximum above it (the blurred flank of
    a neighbouring column's grain) is passed over. Writes ``rows`` (NaN if
    none), ``curv``, ``width`` and ``peak`` as :func:`first_edges`."""
    n, m = resp.shape
    for c in range(m):
        rows[c] = np.nan
        curv[c] = np.nan
        width[c] = np.nan
        peak[c] = np.nan
        a = lo[c]
        b = hi[c]
        if a < 0:
            continue
        if a < 1:
            a = 1
        if b > n - 1:
            b = n - 1
        best = -np.inf
        for i in range(a, b):
            v = resp[i, c]
            if v > tau and v >= resp[i - 1, c] and v >= resp[i + 1, c] and v > best:
                best = v
        if best == -np.inf:
            continue
        for i in range(a, b):
            v = resp[i, c]
            if v > tau and v >= resp[i - 1, c] and v >= resp[i + 1, c] and v >= kappa * best:
                r, k, w = _refine(resp, i, c, method)
                rows[c] = r
                curv[c] = k
                width[c] = w
                peak[c] = v
                break
