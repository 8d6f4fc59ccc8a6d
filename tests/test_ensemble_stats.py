"""Ensemble statistics (ftlab.ensemble.stats) on synthetic realisations with
a known truth: a Mehta law plus AR(1) scatter, and a known linear map.

Coverage tolerances come from the binomial spread of a count of hits: with
D draws of a 95 % interval the hit rate has sd sqrt(0.95 * 0.05 / D); each
test allows 3.5 sd (a false alarm about once in 2000 runs of the suite), and
every draw is seeded, so a run is reproducible.
"""
import math

import numpy as np
import pytest

from ftlab.ensemble import stats as S
from ftlab.errors import InputError, NumericalError



pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test

ETA_INF, DELTA, TAU = 0.595, 0.02, 5.0


def mehta_ar1(rng, r, k, sigma=0.002, phi=0.5):
    """R realisations of eta(n) = eta_inf - delta exp(-n/tau) + u_n, u a stationary
    AR(1) of sd sigma and lag-1 correlation phi."""
    n = np.arange(k)
    e = rng.normal(size=(r, k))
    u = np.empty((r, k))
    u[:, 0] = sigma * e[:, 0]
    for i in range(1, k):
        u[:, i] = phi * u[:, i - 1] + sigma * math.sqrt(1 - phi**2) * e[:, i]
    return ETA_INF - DELTA * np.exp(-n / TAU) + u


def linear_map(rng, r, k, a, b, sigma, x0):
    """R trajectories of eta_{n+1} = a + b eta_n + xi_n (dynamic noise, sd sigma)."""
    x = np.empty((r, k))
    x[:, 0] = x0 + sigma * rng.normal(size=r)
    for i in range(1, k):
        x[:, i] = a + b * x[:, i - 1] + sigma * rng.normal(size=r)
    return x


def _tol(draws, z=3.5):
    return z * math.sqrt(0.95 * 0.05 / draws)


def test_cycle_interval_covers_the_true_mean_at_95_percent():
    # the per-cycle t interval of the mean against the known law at each cycle
    rng = np.random.default_rng(1)
    draws, k = 2000, 11
    truth = ETA_INF - DELTA * np.exp(-np.arange(k) / TAU)
    hits = np.zeros(k)
    for _ in range(draws):
        st = S.cycle_stats(mehta_ar1(rng, 6, k))
        hits += (st["lo"] <= truth) & (truth <= st["hi"])
    rate = hits / draws
    assert np.all(np.abs(rate - 0.95) < _tol(draws)), rate


def test_cycle_stats_definitions():
    # constructed: two realisations 0.58 and 0.60 -> mean 0.59, sd 0.01*sqrt(2), sem 0.01,
    # half-width t_{0.975,1} * 0.01 = 12.706 * 0.01
    st = S.cycle_stats([[0.58], [0.60]])
    assert st["mean"][0] == pytest.approx(0.59, abs=1e-15)
    assert st["sd"][0] == pytest.approx(0.01 * math.sqrt(2), rel=1e-12)
    assert st["sem"][0] == pytest.approx(0.01, rel=1e-12)
    assert st["hi"][0] - st["mean"][0] == pytest.approx(12.7062047 * 0.01, rel=1e-7)  # t_{0.975,1} = 12.7062047 (tables)


def test_fixed_point_of_a_known_linear_map():
    # eta_{n+1} = a + b eta_n + xi with a/(1-b) = 0.6: least squares on the pairs is
    # consistent for dynamic noise; one big ensemble pins it to the analytic fixed point
    rng = np.random.default_rng(2)
    b = 0.8
    a = 0.6 * (1 - b)
    x = linear_map(rng, 400, 21, a, b, 0.001, 0.57)
    fp = S.map_fixed_point(x)
    # standard error of the fixed point here ~ 1e-4 (400 x 20 pairs): 5 se
    assert fp["value"] == pytest.approx(0.6, abs=5e-4)
    assert fp["b"] == pytest.approx(b, abs=0.02)
    assert fp["tau_map"] == pytest.approx(-1 / math.log(b), rel=0.1)


def test_fixed_point_interval_covers_at_95_percent():
    # the bootstrap interval over realisations (10 piles of 21 cycles) on the known map
    rng = np.random.default_rng(3)
    draws, r, b = 600, 10, 0.8
    a = 0.6 * (1 - b)
    hits = 0
    for _ in range(draws):
        x = linear_map(rng, r, 21, a, b, 0.001, 0.575)
        fp = S.map_fixed_point(x)["value"]
        iv = S.interval_from_replicates(fp, S.bootstrap_map(x, S.resample_indices(r, 300, 0)), r)
        hits += iv["lo"] <= 0.6 <= iv["hi"]
    assert abs(hits / draws - 0.95) < _tol(draws), hits / draws


def test_fixed_point_bias_with_measurement_like_scatter():
    # the documented bias (docs/ensembles.md): scatter u_n that is not carried by the
    # map (AR(1), phi = 0.5 against the map's slope exp(-1/5) = 0.82) attenuates the
    # slope and pulls eta* towards the mean of the observed eta (below eta_inf for a
    # loose start). Expected from the errors-in-variables formula:
    # b_hat ~ lam + (phi - lam) s^2 / (s^2 + var_n m), bias ~ (lam - b_hat)/(1 - b_hat) (mean m - eta_inf)
    rng = np.random.default_rng(4)
    k, sigma, phi = 21, 0.002, 0.5
    x = mehta_ar1(rng, 2000, k, sigma=sigma, phi=phi)
    fp = S.map_fixed_point(x)
    lam = math.exp(-1 / TAU)
    m = ETA_INF - DELTA * np.exp(-np.arange(k - 1) / TAU)
    b_hat = lam + (phi - lam) * sigma**2 / (sigma**2 + m.var())
    bias = (lam - b_hat) / (1 - b_hat) * (m.mean() - ETA_INF)
    assert bias < -5e-4  # the case is a real bias, not round-off
    # the formula is a large-sample approximation (the x and y means differ by a cycle): 30 %
    assert fp["value"] - ETA_INF == pytest.approx(bias, rel=0.3)
    # with the noise carried by the map (phi = lam) the same estimator is unbiased
    x = mehta_ar1(rng, 2000, k, sigma=sigma, phi=lam)
    assert S.map_fixed_point(x)["value"] == pytest.approx(ETA_INF, abs=3e-4)


def test_not_contracting_map_is_named():
    # eta growing linearly with no end: slope 1, no fixed point
    x = 0.55 + 0.001 * np.arange(10)[None, :] + np.array([[0.0], [1e-3]])
    with pytest.raises(NumericalError, match="not contracting"):
        S.map_fixed_point(x)


def test_common_test_rejects_at_the_nominal_rate_under_the_null():
    # two scenes, same eta_inf (the map's fixed point 0.6), different starts and slopes;
    # the Welch test on the map estimates and their bootstrap standard errors
    rng = np.random.default_rng(5)
    draws, r = 600, 10
    rejects = 0
    for _ in range(draws):
        est = {}
        for name, b, x0 in (("loose", 0.8, 0.575), ("dense", 0.7, 0.615)):
            x = linear_map(rng, r, 21, 0.6 * (1 - b), b, 0.001, x0)
            fp = S.map_fixed_point(x)["value"]
            iv = S.interval_from_replicates(fp, S.bootstrap_map(x, S.resample_indices(r, 300, 1)), r)
            est[name] = {"value": fp, "se": iv["se"], "n": r}
        rejects += S.common_value_test(est)["reject"]
    # nominal 5 %; binomial sd sqrt(0.05 * 0.95 / 600) = 0.9 %
    assert abs(rejects / draws - 0.05) < _tol(draws), rejects / draws


def test_common_test_two_scenes_is_welch_t():
    # constructed: the F of two groups equals the square of Welch's t, and the
    # difference interval is d -/+ t_df sqrt(se1^2 + se2^2)
    est = {"a": {"value": 0.595, "se": 0.001, "n": 10}, "b": {"value": 0.600, "se": 0.0015, "n": 8}}
    res = S.common_value_test(est)
    t = 0.005 / math.sqrt(0.001**2 + 0.0015**2)
    assert res["F"] == pytest.approx(t**2, rel=1e-12)
    d = res["differences"][0]
    df = (0.001**2 + 0.0015**2) ** 2 / (0.001**4 / 9 + 0.0015**4 / 7)
    assert d["df"] == pytest.approx(df, rel=1e-12)
    assert res["df2"] == pytest.approx(df, rel=1e-12)   # Welch's ANOVA, S = 2
    assert d["value"] == pytest.approx(-0.005, abs=1e-15)
    assert d["hi"] - d["value"] == pytest.approx(S.t_quantile(df) * math.sqrt(0.001**2 + 0.0015**2))


def test_mehta_estimate_on_one_synthetic_ensemble():
    # one ensemble of 12 realisations: the Mehta fit of the mean and the interval from
    # the bootstrap; the truth lies inside (a 95 % interval: fails 1 seed in 20 by design,
    # this seed is fixed) and the half-width is of the order of sigma/sqrt(R)
    rng = np.random.default_rng(6)
    x = mehta_ar1(rng, 12, 21)
    est = S.estimate_scene(x, n_boot=60, seed=0)
    iv = est["eta_inf_mehta"]
    assert iv["lo"] <= ETA_INF <= iv["hi"]
    assert 0.2 * 0.002 / math.sqrt(12) < iv["hi"] - iv["value"] < 10 * 0.002 / math.sqrt(12)
    assert est["tau"]["lo"] <= TAU <= est["tau"]["hi"]


@pytest.mark.slow
def test_mehta_interval_coverage():
    # coverage of the Mehta eta_inf interval over 200 synthetic ensembles (R = 10, 21 cycles)
    rng = np.random.default_rng(7)
    draws, hits = 200, 0
    for i in range(draws):
        est = S.estimate_scene(mehta_ar1(rng, 10, 21), n_boot=100, seed=i)
        iv = est["eta_inf_mehta"]
        hits += iv["lo"] <= ETA_INF <= iv["hi"]
    assert abs(hits / draws - 0.95) < _tol(draws), hits / draws


def test_bad_input_is_named():
    with pytest.raises(InputError, match="at least 2"):
        S.cycle_stats([[0.59, 0.6]])
    with pytest.raises(InputError, match="realisation 1, cycle 0"):
        S.cycle_stats([[0.59], [float("nan")]])


def test_paired_difference_covers_the_setting_effect_at_95_percent():
    # Constructed truth: R piles with a large pile-to-pile scatter (sd 0.01,
    # common to both settings) and a setting effect delta = +0.001 plus its
    # own per-pile scatter sd 0.0008. The paired interval must cover delta
    # at the nominal rate (binomial tolerance, module docstring) although
    # the piles scatter 12x more than the effect's own spread.
    rng = np.random.default_rng(11)
    delta, draws, r, hits = 0.001, 1500, 6, 0
    for _ in range(draws):
        a = mehta_ar1(rng, r, 4) + rng.normal(0, 0.01, (r, 1))
        b = a + delta + rng.normal(0, 0.0008, (r, 4))
        st = S.paired_difference(a, b)
        hits += st["lo"][3] <= delta <= st["hi"][3]
    tol = 3.5 * math.sqrt(0.95 * 0.05 / draws)
    assert abs(hits / draws - 0.95) < tol


def test_paired_difference_equivalence_call():
    # a difference known exactly: b - a = 0.0005 +/- 0.0001 (constructed),
    # inside +/-0.002; and 0.003, outside
    rng = np.random.default_rng(3)
    a = rng.normal(0.6, 0.01, (8, 3))
    d = 0.0005 + 0.0001 * rng.standard_normal((8, 3))
    st = S.paired_difference(a, a + d, margin=0.002)
    assert np.allclose(st["mean"], d.mean(0), rtol=0, atol=1e-15) and st["equivalent"].all()
    assert not S.paired_difference(a, a + d + 0.0025, margin=0.002)["equivalent"].any()
    with pytest.raises(InputError, match="shapes"):
        S.paired_difference(a, a[:, :2])
    with pytest.raises(InputError, match="margin"):
        S.paired_difference(a, a, margin=0.0)


def test_paired_table_pairs_only_scenes_on_the_same_piles():
    # scenes A and B share seeds and cycle-0 values (the same piles); C has
    # the same seeds but other piles (another preparation): only A-B pairs,
    # and its mean difference is the constructed one
    import pandas as pd

    from ftlab.ensemble.tables import paired_summary, paired_table

    rng = np.random.default_rng(5)
    r, k = 5, 11
    a = mehta_ar1(rng, r, k)
    b = a + 0.0004 * np.arange(k) / 10 + 0.0001 * rng.standard_normal((r, k))
    b[:, 0] = a[:, 0]
    c = a + 0.01
    rows = [{"scene": s, "realisation": i, "seed": 100 + i, "cycle": j, "eta_bulk": m[i, j]}
            for s, m in (("A", a), ("B", b), ("C", c)) for i in range(r) for j in range(k)]
    t = pd.DataFrame(rows)
    p = paired_table(t)
    assert set(zip(p["a"], p["b"])) == {("A", "B")}
    last = p[p["cycle"] == 10].iloc[0]
    assert last["n"] == r and last["diff_mean"] == pytest.approx((b[:, 10] - a[:, 10]).mean(), abs=1e-15)
    s = paired_summary(p)
    assert s[0]["cycle_10"]["equivalent"] and s[0]["last"]["cycle"] == 10
