"""Numerical stability at the extremes, the compaction-law fits: the rows of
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



pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def test_tau_far_beyond_the_record_is_not_identifiable():
    # tau = 100 cycles on a 21-cycle record: the curve is a near-straight
    # line, so eta_inf, delta_eta and tau are degenerate (only their
    # combination delta_eta / tau is fixed by the data). ftlab must say so
    # instead of reporting them (measured: eta_inf = 643 +- 11279).
    from ftlab.fit import fit_law, mehta

    n = np.arange(21.0)
    y = mehta(n, 0.6, 0.02, 100.0) + np.random.default_rng(0).normal(0, 0.001, n.size)
    r = fit_law(n, y, np.full(n.size, 0.001))
    assert r.identifiable is False
    assert any(w.startswith("tau: not identifiable") for w in r.warnings), r.warnings
    # the curve itself stays usable: within 3 sigma of the noise-free truth
    assert np.max(np.abs(r.eval(n) - mehta(n, 0.6, 0.02, 100.0))) < 3e-3


def test_negative_sigma_is_refused_with_its_index():
    # sigma = 0 is pinned in test_fit_laws.py::test_bad_arrays; a negative
    # sigma (e.g. a sign slip in a propagated error) must be refused too,
    # naming the first bad index.
    from ftlab.fit import fit_law, mehta

    n = np.arange(21.0)
    s = np.full(21, 0.001)
    s[7] = -0.001
    with pytest.raises(InputError, match=r"sigma must be > 0, got -0\.001 at index 7"):
        fit_law(n, mehta(n, 0.6, 0.02, 3.0), s)
