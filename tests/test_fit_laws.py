"""Compaction laws on synthetic series with known parameters (the ground
truth is constructed here), the paper's three situations, and the
identifiability rule."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from ftlab.errors import InputError
from ftlab.fit import LAWS, compare_laws, fit_law, kww, mehta, nowak


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


N21 = np.arange(21.0)


def _series(truth, law=mehta, n=N21, sigma=0.001, seed=0):
    rng = np.random.default_rng(seed)
    y = law(n, **truth) + rng.normal(0.0, sigma, n.size)
    return n, y, np.full(n.size, sigma)


def test_law_formulas():
    # The formulas of docs/fit.md, evaluated by hand at one point.
    assert mehta(2.0, 0.6, 0.02, 4.0) == pytest.approx(0.6 - 0.02 * np.exp(-0.5))
    assert kww(2.0, 0.6, 0.02, 4.0, 0.5) == pytest.approx(0.6 - 0.02 * np.exp(-(0.5**0.5)))
    assert nowak(2.0, 0.6, 0.02, 3.0, 4.0) == pytest.approx(0.6 - 0.02 / (1 + 3 * np.log(1.5)))
    # kww with beta = 1 is mehta; every law starts at eta_inf - delta_eta
    assert kww(N21, 0.6, 0.02, 4.0, 1.0) == pytest.approx(mehta(N21, 0.6, 0.02, 4.0), rel=1e-14)
    for f, extra in ((mehta, (3.0,)), (kww, (3.0, 0.7)), (nowak, (2.0, 3.0))):
        assert f(0.0, 0.6, 0.02, *extra) == pytest.approx(0.58)
    # no overflow/underflow for extreme n / tau (seterr raises here)
    assert np.isfinite(mehta(np.array([0.0, 1e6]), 0.6, 0.02, 1e-3)).all()


@pytest.mark.parametrize("law", sorted(LAWS))
def test_noise_free_recovery(law):
    # Exact synthetic data: the fit must return the generating parameters.
    truth = {
        "mehta": {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5},
        "kww": {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5, "beta": 0.6},
        "nowak": {"eta_inf": 0.62, "delta_eta": 0.05, "B": 0.8, "tau": 2.0},
    }[law]
    n = np.arange(0.0, 60.0)
    y = LAWS[law].eval(n=n, **truth)
    r = fit_law(n, y, law=law)
    for k, v in truth.items():
        assert r.params[k].value == pytest.approx(v, rel=1e-5), k


@pytest.mark.parametrize("nscale", [1.0, 30.0, 1000.0])
@pytest.mark.parametrize("yscale", [1e-3, 1.0, 1e3])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_guess_is_robust_to_scale_and_sign(nscale, yscale, sign):
    # The same shape at any scale of n and y, compaction or decompaction:
    # the automatic start must lead to the generating parameters scaled back.
    n = np.arange(21.0) * nscale
    truth = {"eta_inf": 0.592 * yscale, "delta_eta": sign * 0.019 * yscale, "tau": 3.5 * nscale}
    rng = np.random.default_rng(7)
    noise = 1e-4 * yscale
    y = mehta(n, **truth) + rng.normal(0, noise, n.size)
    r = fit_law(n, y, np.full(n.size, noise), law="mehta")
    assert r.identifiable and r.success
    for k, v in truth.items():
        p = r.params[k]
        # within 5 stderr of the truth (a stderr computed at this scale)
        assert abs(p.value - v) < 5 * p.stderr, (k, p.value, v, p.stderr)


@pytest.mark.parametrize("law", ["kww", "nowak"])
@pytest.mark.parametrize("scale", [(1.0, 1.0), (100.0, 1e3), (1.0, 1e-3)])
def test_other_laws_guess_at_scale(law, scale):
    nscale, yscale = scale
    n = np.arange(0.0, 40.0) * nscale
    truth = {
        "kww": {"eta_inf": 0.6 * yscale, "delta_eta": -0.03 * yscale, "tau": 4.0 * nscale, "beta": 0.7},
        "nowak": {"eta_inf": 0.62 * yscale, "delta_eta": 0.05 * yscale, "B": 0.8, "tau": 2.0 * nscale},
    }[law]
    y = LAWS[law].eval(n=n, **truth)
    r = fit_law(n, y, law=law)
    for k, v in truth.items():
        assert r.params[k].value == pytest.approx(v, rel=1e-4), k


def test_noisy_recovery_within_error():
    truth = {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5}
    x, y, s = _series(truth, seed=3)
    r = fit_law(x, y, s, absolute_sigma=True)
    for k, v in truth.items():
        assert abs(r.params[k].value - v) < 3 * r.params[k].stderr
    # chi-square with known sigma: 18 dof, well inside its 0.1 %..99.9 % range
    assert stats.chi2.ppf(0.001, 18) < r.chisqr < stats.chi2.ppf(0.999, 18)


def test_one_sigma_coverage_is_68_percent():
    # Over 400 seeds, truth inside value ± stderr ~ 68.27 % of the time.
    # Binomial sd of the hit fraction: sqrt(p(1-p)/400) = 2.3 %; band 3 sd.
    truth = {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5}
    seeds = 400
    hits = {k: 0 for k in truth}
    for seed in range(seeds):
        x, y, s = _series(truth, seed=1000 + seed)
        r = fit_law(x, y, s, absolute_sigma=True)
        assert r.identifiable
        for k, v in truth.items():
            hits[k] += abs(r.params[k].value - v) <= r.params[k].stderr
    p = stats.norm.cdf(1) - stats.norm.cdf(-1)
    band = 3 * np.sqrt(p * (1 - p) / seeds)
    for k, h in hits.items():
        assert abs(h / seeds - p) < band, (k, h / seeds)


# --- the paper's situations (DESIGN.md table, experiment) ---------------------

@pytest.mark.parametrize(
    "truth",
    [
        {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5},   # loose start: compaction
        {"eta_inf": 0.596, "delta_eta": -0.021, "tau": 3.4},  # dense start: decompaction
        {"eta_inf": 0.600, "delta_eta": -0.005, "tau": 5.0},  # simulation, dense: small change
    ],
    ids=["loose", "dense", "sim-dense"],
)
def test_paper_loose_and_dense(truth):
    x, y, s = _series(truth, seed=11)
    r = fit_law(x, y, s)
    assert r.identifiable and r.model == "mehta" and not r.warnings
    assert np.sign(r.params["delta_eta"].value) == np.sign(truth["delta_eta"])
    for k, v in truth.items():
        assert abs(r.params[k].value - v) < 3 * r.params[k].stderr, k


def test_near_asymptote_start_is_not_identifiable():
    # A start at 0.60 that "barely moves": delta_eta far below the noise.
    x, y, s = _series({"eta_inf": 0.600, "delta_eta": 0.0002, "tau": 3.5}, seed=5)
    r = fit_law(x, y, s)
    assert r.identifiable is False and r.model == "constant"
    assert any("tau" in w and "cannot be determined" in w for w in r.warnings)
    # the constant model: eta_inf is the weighted mean, tau has no value
    assert r.params["eta_inf"].value == pytest.approx(np.average(y, weights=1 / s**2), rel=1e-12)
    assert r.params["tau"].value is None and r.params["tau"].stderr is None
    assert np.allclose(r.eval(np.array([0.0, 5.0, 50.0])), r.params["eta_inf"].value)
    # stderr of the weighted mean, scaled by redchi (N - 1 dof)
    chi = np.sum(((y - y.mean()) / s) ** 2)
    assert r.params["eta_inf"].stderr == pytest.approx(0.001 / np.sqrt(21) * np.sqrt(chi / 20), rel=1e-9)
    d = r.to_dict()
    assert d["identifiable"] is False and d["params"]["tau"]["value"] is None
    assert d["free_fit"]["law"] == "mehta"


def test_unidentifiable_rate_over_null_seeds():
    # Pure noise (delta_eta = 0): the F-test at 5 % calls a law identifiable
    # in about 5 % of the series; over 150 seeds, within a binomial 3-sigma band.
    n_id = 0
    for seed in range(150):
        rng = np.random.default_rng(500 + seed)
        y = 0.6 + rng.normal(0, 0.001, 21)
        n_id += fit_law(N21, y, np.full(21, 0.001)).identifiable
    assert abs(n_id / 150 - 0.05) < 3 * np.sqrt(0.05 * 0.95 / 150)


def test_fix_and_tie():
    truth = {"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5}
    x, y, s = _series(truth, seed=2)
    r = fit_law(x, y, s, fix={"tau": 3.5})
    assert r.params["tau"].fixed and r.params["tau"].value == 3.5 and r.params["tau"].stderr is None
    assert r.nvarys == 2
    r = fit_law(x, y, s, tie={"delta_eta": "eta_inf - 0.573"})
    assert r.params["delta_eta"].tied
    assert r.params["delta_eta"].value == pytest.approx(r.params["eta_inf"].value - 0.573, abs=1e-15)


@pytest.mark.parametrize(
    "tie",
    ["__import__('os').system('true')", "open('x').read()", "eta_inf.real", "foo + 1", "eta_inf*"],
)
def test_tie_rejects_non_arithmetic(tie):
    x, y, s = _series({"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5})
    with pytest.raises(InputError, match="--tie delta_eta"):
        fit_law(x, y, s, tie={"delta_eta": tie})


def test_bad_arrays():
    with pytest.raises(InputError, match="non-finite"):
        fit_law(N21, np.r_[np.full(20, 0.6), np.nan])
    with pytest.raises(InputError, match="constant"):
        fit_law(N21, np.full(21, 0.6))
    with pytest.raises(InputError, match="need at least 4"):
        fit_law(np.arange(3.0), np.array([0.1, 0.2, 0.25]))
    with pytest.raises(InputError, match="must be > 0"):
        fit_law(N21, mehta(N21, 0.6, 0.02, 3), np.zeros(21))
    with pytest.raises(InputError, match="needs n >= 0"):
        fit_law(N21 - 5, mehta(N21, 0.6, 0.02, 3), law="kww")
    with pytest.raises(InputError, match="unknown law"):
        fit_law(N21, mehta(N21, 0.6, 0.02, 3), law="power")
    with pytest.raises(InputError, match="no parameter 'beta'"):
        fit_law(N21, mehta(N21, 0.6, 0.02, 3), fix={"beta": 1})


def test_parameter_at_bound_is_flagged():
    # tau bounded to <= 2 while the data were made with tau = 5: the optimum
    # sits on the bound, and its stderr must not be reported.
    from ftlab.fit import fit_model

    m = LAWS["mehta"]
    y = mehta(N21, 0.6, 0.02, 5.0)
    p = m.guess(y, n=N21)
    p["tau"].set(value=1.0, max=2.0)
    r = fit_model(m, N21, y, params=p, scales=m.scales(N21, y))
    assert r.params["tau"].at_bound and r.params["tau"].value == pytest.approx(2.0)
    assert r.params["tau"].stderr is None
    assert any("tau" in w and "bound" in w for w in r.warnings)
    assert r.to_dict()["params"]["tau"]["stderr"] is None


def test_unresolved_tau_is_flagged():
    # A step at n = 0 then flat: tau -> 0, far below the spacing of n; its
    # gradient vanishes, so no stderr; that must be said, never a NaN.
    y = np.r_[0.58, np.full(20, 0.60)] + np.r_[0, np.tile([1e-4, -1e-4], 10)]
    r = fit_law(N21, y, fix={"eta_inf": 0.60})
    assert r.params["tau"].stderr is None
    assert any("tau" in w for w in r.warnings)
    assert r.identifiable is False
    import json

    json.dumps(r.to_dict(), allow_nan=False)  # no NaN/inf anywhere


def test_compare_laws_ranks_by_aic():
    # Stretched data (beta = 0.5): KWW must beat Mehta by AIC.
    n = np.arange(0.0, 60.0)
    rng = np.random.default_rng(4)
    y = kww(n, 0.6, 0.03, 5.0, 0.5) + rng.normal(0, 2e-4, n.size)
    reps = compare_laws(n, y, np.full(n.size, 2e-4))
    aics = [r.aic for r in reps]
    assert aics == sorted(aics)
    assert reps[0].law == "kww"
    assert reps[0].params["beta"].value == pytest.approx(0.5, abs=3 * reps[0].params["beta"].stderr)


def test_conf_interval_matches_linear_theory():
    # With tau fixed the law is linear in (eta_inf, delta_eta): the profile
    # likelihood 1-sigma interval (lmfit's F-test form) is then exactly
    # value ± stderr * t_{N-p}(0.8413), the Student quantile.
    x, y, s = _series({"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5}, seed=8)
    r = fit_law(x, y, s, fix={"tau": 3.5}, conf_interval=True)
    t = stats.t.ppf(stats.norm.cdf(1.0), df=21 - 2)
    for k in ("eta_inf", "delta_eta"):
        p, ci = r.params[k], r.ci[k]
        assert ci["best"] == pytest.approx(p.value, rel=1e-9)
        assert ci["+1s"] - p.value == pytest.approx(p.stderr * t, rel=2e-3)
        assert p.value - ci["-1s"] == pytest.approx(p.stderr * t, rel=2e-3)


def test_far_origin_warns_but_keeps_tau():
    # Cycles 1000..1020: tau and eta_inf are determined by the data; the
    # amplitude at n = 0 is a huge extrapolation and must be flagged.
    n = np.arange(1000.0, 1021.0)
    rng = np.random.default_rng(0)
    y = 0.592 - 0.019 * np.exp(-(n - 1000) / 3.5) + rng.normal(0, 0.001, n.size)
    r = fit_law(n, y, np.full(n.size, 0.001))
    assert abs(r.params["tau"].value - 3.5) < 3 * r.params["tau"].stderr
    assert any("n = 0 lies" in w for w in r.warnings)


def test_random_configurations_never_silently_wrong():
    # 60 random series (law, length 6..60, regular or random n, scales of n
    # and y over 3 and 6 decades, tau from 0.06 to 2 spans, either sign,
    # noise 1e-4..3e-2 of |delta_eta|): each fit recovers the generating
    # parameters within 5 stderr, or says why not (a warning or a note).
    rng = np.random.default_rng(123)
    for trial in range(60):
        law = ("mehta", "kww", "nowak")[trial % 3]
        npts = int(rng.integers(6, 60))
        xs, ys = 10 ** rng.uniform(0, 3), 10 ** rng.uniform(-3, 3)
        if trial % 2:
            n = np.sort(rng.uniform(0, 1, npts)) * xs * npts / 10
        else:
            n = np.arange(npts) * xs / 10
        truth = {"eta_inf": ys * rng.uniform(0.5, 1.5),
                 "delta_eta": ys * rng.uniform(0.05, 0.5) * rng.choice([-1, 1]),
                 "tau": np.ptp(n) * 10 ** rng.uniform(-1.2, 0.3)}
        if law == "kww":
            truth["beta"] = 10 ** rng.uniform(-0.4, 0.4)
        if law == "nowak":
            truth["B"] = 10 ** rng.uniform(-1, 1)
        noise = abs(truth["delta_eta"]) * 10 ** rng.uniform(-4, -1.5)
        y = LAWS[law].eval(n=n, **truth) + rng.normal(0, noise, npts)
        r = fit_law(n, y, np.full(npts, noise), law=law)
        ok = all(
            r.params[k].value is not None and r.params[k].stderr is not None
            and abs(r.params[k].value - v) <= 5 * r.params[k].stderr
            for k, v in truth.items()
        )
        assert ok or r.warnings or r.notes or not r.identifiable, (trial, law, truth)


def test_dominant_sigma_is_noted():
    # One point with sigma 1e4 times smaller than the rest pins the curve
    # (its weight is 1e8 times larger): said in the notes.
    x, y, s = _series({"eta_inf": 0.592, "delta_eta": 0.019, "tau": 3.5}, seed=1)
    s = s.copy()
    s[0] = 1e-7
    r = fit_law(x, y, s)
    assert any("sigma spans a factor 1e+04" in m and "index 0" in m for m in r.notes)
    assert r.eval(x[:1])[0] == pytest.approx(y[0], abs=1e-6)  # pinned through point 0
