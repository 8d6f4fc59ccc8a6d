"""ftlab.sim._libm: array powers rounded as the C library's pow, element by element, on every CPU (numpy's
own ``**`` rounds otherwise on AVX-512 CPUs for some 5 % of the elements; docs/reproduction.md)."""
import math

import numpy as np

from ftlab.sim._libm import cube, pow_libm


def test_pow_libm_is_the_c_librarys_pow_bit_for_bit():
    rng = np.random.default_rng(7)
    r = rng.uniform(1e-5, 6e-4, 20_000)                 # void radii, m
    want = np.array([math.pow(v, 3.0) for v in r])
    assert np.array_equal(cube(r), want)
    x = rng.uniform(0.1, 400.0, 5_000)                  # Reynolds numbers, for another exponent
    assert np.array_equal(pow_libm(x, 0.687), np.array([math.pow(v, 0.687) for v in x]))


def test_shapes_and_scalars():
    a = np.arange(12.0).reshape(3, 4) + 0.5
    out = cube(a)
    assert out.shape == (3, 4) and out.dtype == np.float64
    assert np.allclose(out, a ** 3, rtol=1e-15, atol=0)
    assert cube(0.5).shape == () and float(cube(0.5)) == 0.125
    assert cube([2.0, 3.0]).tolist() == [8.0, 27.0]
    assert cube(np.zeros(0)).shape == (0,)
