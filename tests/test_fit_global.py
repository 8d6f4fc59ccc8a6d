"""Global fits sharing eta_inf, and the shared-vs-separate test (the paper's
central claim that eta_inf does not depend on eta_0).  Ground truth is
constructed here."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ftlab.errors import InputError
from ftlab.fit import fit_global, fit_law, mehta

N = np.arange(21.0)
SIG = 0.001


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def _make(eta_inf, delta_eta, tau, seed):
    rng = np.random.default_rng(seed)
    return N, mehta(N, eta_inf, delta_eta, tau) + rng.normal(0, SIG, N.size), np.full(N.size, SIG)


def test_common_eta_inf_not_rejected():
    loose = _make(0.595, 0.019, 3.5, seed=1)
    dense = _make(0.595, -0.021, 3.4, seed=2)
    g = fit_global([loose, dense], share=("eta_inf",), labels=["loose", "dense"])
    c = g.comparison
    assert c["shared_rejected"] is False and "consistent" in g.verdict
    assert c["p_value"] >= 0.05
    # the shared value recovers the truth within 3 stderr
    p = g.shared["eta_inf"]
    assert abs(p.value - 0.595) < 3 * p.stderr
    # one parameter fewer than the separate fits
    assert c["nvarys_separate"] - c["nvarys_shared"] == 1
    # per-series parameters: shared repeated, the others free
    assert g.series[0]["eta_inf"].value == p.value == g.series[1]["eta_inf"].value
    assert g.series[0]["delta_eta"].value > 0 > g.series[1]["delta_eta"].value


def test_different_eta_inf_rejected():
    a = _make(0.585, 0.019, 3.5, seed=3)
    b = _make(0.605, -0.021, 3.4, seed=4)
    g = fit_global([a, b])
    c = g.comparison
    assert c["shared_rejected"] is True and "REJECTED" in g.verdict
    assert c["p_value"] < 1e-6 and c["delta_aic"] > 10


def test_f_test_against_direct_computation():
    # The comparison numbers equal an independent computation from two
    # separate fits and the shared chi-square.
    from scipy import stats

    a = _make(0.595, 0.019, 3.5, seed=5)
    b = _make(0.596, -0.021, 3.4, seed=6)
    g = fit_global([a, b])
    ra, rb = fit_law(*a), fit_law(*b)
    chi_p = ra.chisqr + rb.chisqr
    c = g.comparison
    assert c["chisqr_separate"] == pytest.approx(chi_p, rel=1e-9)
    assert c["chisqr_shared"] >= chi_p * (1 - 1e-9)  # nested model cannot fit better
    F = (c["chisqr_shared"] - chi_p) / 1 / (chi_p / (42 - 6))
    assert c["F"] == pytest.approx(F, rel=1e-6)
    assert c["p_value"] == pytest.approx(stats.f.sf(F, 1, 36), rel=1e-6)
    aic = lambda chi, k: 42 * np.log(chi / 42) + 2 * k  # noqa: E731
    assert c["delta_aic"] == pytest.approx(aic(c["chisqr_shared"], 5) - aic(chi_p, 6), rel=1e-6)


def test_false_rejection_rate_near_five_percent():
    # With a true common eta_inf the F-test at 5 % must not reject much more
    # than 5 % of the time: over 80 pairs, the rejected fraction stays
    # below 0.05 + 3 binomial sd (one-sided: fewer is conservative).
    rej = 0
    for s in range(80):
        g = fit_global([_make(0.595, 0.019, 3.5, 100 + s), _make(0.595, -0.021, 3.4, 900 + s)])
        rej += g.comparison["shared_rejected"]
    assert rej / 80 < 0.05 + 3 * np.sqrt(0.05 * 0.95 / 80)


def test_unidentifiable_series_enters_as_constant():
    loose = _make(0.598, 0.019, 3.5, seed=7)
    flat = _make(0.598, 0.0001, 3.5, seed=9)
    assert fit_law(*flat).identifiable is False  # precondition (true for ~95 % of seeds)
    g = fit_global([loose, flat], labels=["loose", "brlp"])
    assert any("brlp" in w and "constant" in w for w in g.warnings)
    assert g.series[1]["delta_eta"].value == 0.0 and g.series[1]["tau"].value is None
    assert g.comparison["shared_rejected"] is False
    assert np.allclose(g.eval(1, N), g.shared["eta_inf"].value)


def test_dataframes_and_errors():
    a = _make(0.595, 0.019, 3.5, seed=9)
    df = pd.DataFrame({"cycle": a[0], "eta": a[1], "eta_err": a[2]})
    g = fit_global([df, _make(0.595, -0.02, 3.0, seed=10)])
    d = g.to_dict()
    assert d["share"] == ["eta_inf"] and set(d["shared"]) == {"eta_inf"}
    assert len(d["series"]) == 2 and "verdict" in d["comparison"]
    with pytest.raises(InputError, match="at least two"):
        fit_global([a])
    with pytest.raises(InputError, match="no parameter 'beta'"):
        fit_global([a, a], share=("beta",))


def test_global_fit_with_a_kept_but_unidentifiable_curve():
    """A series still rising at its end (tau longer than the record) is
    flagged not identifiable but keeps its curve; the global fit must start
    from its own optimum (regression: it crashed on the missing free fit)."""
    rng = np.random.default_rng(3)
    n = np.arange(0, 11, dtype=float)
    s = np.full(n.size, 0.0005)
    # truth: eta_inf 0.60, delta 0.03, tau 30 cycles >> the 10 cycles recorded
    y1 = 0.60 - 0.03 * np.exp(-n / 30.0) + rng.normal(0, 0.0005, n.size)
    y2 = 0.60 + 0.01 * np.exp(-n / 3.0) + rng.normal(0, 0.0005, n.size)
    single = fit_law(n, y1, sigma=s)
    assert not single.identifiable and single.model != "constant"  # the case under test
    g = fit_global([(n, y1, s), (n, y2, s)], law="mehta", share=("eta_inf",))
    # the rising series enters with its trend, not as a constant: its
    # delta_eta stays near the 0.01..0.03 that a 10-cycle record shows
    assert g.series[0]["delta_eta"].value > 0.005
    assert g.comparison["p_value"] is not None
