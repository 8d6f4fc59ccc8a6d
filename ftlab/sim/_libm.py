"""Array powers that round the same on every CPU.

numpy chooses its loops at run time by the CPU: on one with AVX-512 its
``x ** p`` (p not 2, 0.5, -1, ...) uses a vector power whose last bit differs
from the C library's ``pow`` for some 5 % of the elements; with AVX2 it calls
``pow`` itself. A freeze–thaw trajectory is chaotic, so one such bit in a
void's mass or in the ice's growth factor is another realisation
(docs/reproduction.md, "The same numbers on another machine"). The
simulation's array powers go through here: the C library's ``pow``, element
by element, whatever the CPU, which is what numpy gives on an AVX2 machine,
bit for bit (tested).
"""
from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False)
def _pow(x, p, out):  # pragma: no cover - compiled
    for i in range(x.size):
        out[i] = math.pow(x[i], p)
    return out


def pow_libm(x, p: float) -> np.ndarray:
    """``x ** p`` element by element with the C library's ``pow`` (float64, the shape of ``x``)."""
    a = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(a.reshape(-1))
    return _pow(flat, float(p), np.empty(flat.size)).reshape(a.shape)


def cube(x) -> np.ndarray:
    """``x ** 3`` as the C library's ``pow(x, 3)`` rounds it, on every CPU."""
    return pow_libm(x, 3.0)
