"""The fitting core against NIST StRD nonlinear-regression sets.

References: the certified values, certified standard deviations and
certified residual sums of squares in the headers of
tests/data/nist_strd/*.dat (NIST/ITL StRD; parsed here, not hard-coded).
NIST's standard deviations use the residual SD sqrt(RSS / (n - p)), which
is what lmfit's covariance scaling by the reduced chi-square gives.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import lmfit
import numpy as np
import pytest

from ftlab.errors import FitError
from ftlab.fit import fit_law, fit_model

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


@dataclass
class NistSet:
    name: str
    level: str
    start1: dict
    start2: dict
    certified: dict
    certified_sd: dict
    rss: float
    dof: int
    x: np.ndarray
    y: np.ndarray


def read_nist(path) -> NistSet:
    """Parse one StRD file: 60 header lines, then `y x` rows (README of the folder)."""
    lines = Path(path).read_text().splitlines()
    header, body = lines[:60], lines[60:]
    pat = re.compile(rf"^\s*(b\d+)\s*=\s*({_NUM})\s+({_NUM})\s+({_NUM})\s+({_NUM})\s*$")
    s1, s2, cert, sd = {}, {}, {}, {}
    for ln in header:
        m = pat.match(ln)
        if m:
            b = m.group(1)
            s1[b], s2[b], cert[b], sd[b] = (float(m.group(k)) for k in (2, 3, 4, 5))

    def grab(label):
        ln = next(ln for ln in header if ln.strip().startswith(label))
        return float(re.findall(_NUM, ln.split(":", 1)[1])[0])

    level = next(ln.split()[0] for ln in header if "Level of Difficulty" in ln)
    data = np.array([[float(v) for v in ln.split()] for ln in body if ln.strip()])
    assert data.shape[0] == int(grab("Number of Observations"))
    return NistSet(Path(path).stem, level, s1, s2, cert, sd, grab("Residual Sum of Squares"),
                   int(grab("Degrees of Freedom")), data[:, 1], data[:, 0])


def lre(found, cert):
    """NIST log relative error: the number of matching significant digits."""
    if found == cert:
        return 15.0
    return float(-np.log10(abs(found - cert) / abs(cert)))


@pytest.fixture(scope="module")
def nist_dir(data_dir):
    return data_dir / "nist_strd"  # copies of the NIST files, tests/data/README.md


# --- the saturating exponential = Mehta with delta_eta tied to eta_inf --------

SATURATING = ["Misra1a", "BoxBOD"]


@pytest.mark.parametrize("name", SATURATING)
@pytest.mark.parametrize("start", ["start1", "start2", "auto"])
def test_saturating_exponential_certified(nist_dir, name, start):
    # y = b1 (1 - exp(-b2 x)) is eta_inf - delta_eta exp(-n/tau) with
    # delta_eta = eta_inf = b1 and tau = 1/b2.
    d = read_nist(nist_dir / f"{name}.dat")
    init = None
    if start != "auto":
        st = getattr(d, start)
        init = {"eta_inf": st["b1"], "tau": 1.0 / st["b2"]}
    r = fit_law(d.x, d.y, law="mehta", tie={"delta_eta": "eta_inf"}, init=init)
    assert r.identifiable and r.success and not r.warnings, r.warnings
    b1, tau = r.params["eta_inf"].value, r.params["tau"].value
    b2 = 1.0 / tau
    # delta method: sd(b2) = sd(tau) |d(1/tau)/dtau| = sd(tau) / tau^2 (exact
    # for the linearised covariance, which is what NIST certifies)
    sd_b1, sd_b2 = r.params["eta_inf"].stderr, r.params["tau"].stderr / tau**2
    assert lre(b1, d.certified["b1"]) >= 6.0
    assert lre(b2, d.certified["b2"]) >= 6.0
    assert lre(sd_b1, d.certified_sd["b1"]) >= 2.0
    assert lre(sd_b2, d.certified_sd["b2"]) >= 2.0
    # the certified RSS and NIST's degrees of freedom (n - p = n - 2)
    assert lre(r.chisqr, d.rss) >= 6.0
    assert r.ndata - r.nvarys == d.dof
    # the tied amplitude equals b1 exactly
    assert r.params["delta_eta"].value == pytest.approx(b1, rel=1e-14)


# --- generic lmfit path on the other sets: converge, or say so ------------------

MODELS = {
    "Bennett5": lambda x, b1, b2, b3: b1 * (b2 + x) ** (-1 / b3),
    "BoxBOD": lambda x, b1, b2: b1 * (1 - np.exp(-b2 * x)),
    "Chwirut2": lambda x, b1, b2, b3: np.exp(-b1 * x) / (b2 + b3 * x),
    "DanWood": lambda x, b1, b2: b1 * x**b2,
    "Eckerle4": lambda x, b1, b2, b3: (b1 / b2) * np.exp(-0.5 * ((x - b3) / b2) ** 2),
    "Lanczos2": lambda x, b1, b2, b3, b4, b5, b6: b1 * np.exp(-b2 * x) + b3 * np.exp(-b4 * x)
    + b5 * np.exp(-b6 * x),
    "Lanczos3": lambda x, b1, b2, b3, b4, b5, b6: b1 * np.exp(-b2 * x) + b3 * np.exp(-b4 * x)
    + b5 * np.exp(-b6 * x),
    "MGH09": lambda x, b1, b2, b3, b4: b1 * (x**2 + x * b2) / (x**2 + x * b3 + b4),
    "MGH10": lambda x, b1, b2, b3: b1 * np.exp(b2 / (x + b3)),
    "MGH17": lambda x, b1, b2, b3, b4, b5: b1 + b2 * np.exp(-x * b4) + b3 * np.exp(-x * b5),
    "Misra1a": lambda x, b1, b2: b1 * (1 - np.exp(-b2 * x)),
    "Misra1b": lambda x, b1, b2: b1 * (1 - (1 + b2 * x / 2) ** (-2)),
    "Rat42": lambda x, b1, b2, b3: b1 / (1 + np.exp(b2 - b3 * x)),
    "Rat43": lambda x, b1, b2, b3, b4: b1 / ((1 + np.exp(b2 - b3 * x)) ** (1 / b4)),
    "Thurber": lambda x, b1, b2, b3, b4, b5, b6, b7: (b1 + b2 * x + b3 * x**2 + b4 * x**3)
    / (1 + b5 * x + b6 * x**2 + b7 * x**3),
}


def _quiet_model(f):
    def g(x, **kw):
        with np.errstate(all="ignore"):
            return f(x, **kw)

    import inspect

    g.__signature__ = inspect.signature(f)
    return lmfit.Model(g, independent_vars=["x"], name=f.__name__)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_model_at_certified_values_gives_certified_rss(nist_dir, name):
    # The model code itself, no optimiser: RSS at the certified values must
    # match the certified RSS (README protocol step 1, ~1e-7 relative).
    d = read_nist(nist_dir / f"{name}.dat")
    rss = float(((d.y - MODELS[name](d.x, **d.certified)) ** 2).sum())
    assert lre(rss, d.rss) >= 7.0


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("start", ["start1", "start2"])
def test_core_converges_or_says_so(nist_dir, name, start):
    # Never a silent wrong answer: either the fit raises FitError, or it
    # flags trouble (success False / warnings), or it reproduces the
    # certified values to >= 4 digits and the SDs to >= 2 (README protocol).
    d = read_nist(nist_dir / f"{name}.dat")
    model = _quiet_model(MODELS[name])
    try:
        r = fit_model(model, d.x, d.y, params=model.make_params(**getattr(d, start)))
    except FitError as exc:
        assert "NaN" in str(exc)
        assert d.level != "Lower", f"{name} ({d.level}) must not fail"
        return
    vals = {b: r.params[b].value for b in d.certified}
    good = all(v is not None and lre(v, d.certified[b]) >= 4 for b, v in vals.items()) and all(
        r.params[b].stderr is not None and lre(r.params[b].stderr, d.certified_sd[b]) >= 2
        for b in d.certified
    )
    flagged = (not r.success) or bool(r.warnings)
    assert good or flagged, f"{name} {start}: wrong answer without a warning: {vals}"
    if d.level in ("Lower", "Average"):
        assert good and not flagged, f"{name} ({d.level}) {start}: {r.warnings}"
    if good:
        assert lre(r.chisqr, d.rss) >= 6


@pytest.mark.parametrize("name", ["BoxBOD", "MGH09", "Eckerle4", "Rat43", "Bennett5", "MGH10"])
def test_higher_sets_solved_from_at_least_one_start(nist_dir, name):
    # README protocol: on the Higher sets at least one start reproduces
    # the certified values (>= 4 digits).
    d = read_nist(nist_dir / f"{name}.dat")
    model = _quiet_model(MODELS[name])
    best = -np.inf
    for start in (d.start1, d.start2):
        try:
            r = fit_model(model, d.x, d.y, params=model.make_params(**start))
        except FitError:
            continue
        if r.success:
            best = max(best, min(lre(r.params[b].value, d.certified[b]) for b in d.certified))
    assert best >= 4.0


def test_rate_and_time_constant_forms_agree(nist_dir):
    # README protocol step 3: NIST's rate form (b2) and ftlab's time-constant
    # form (tau = 1/b2) give the same optimum and sd(tau) = sd(b2) / b2^2.
    d = read_nist(nist_dir / "Misra1a.dat")
    model = _quiet_model(MODELS["Misra1a"])
    rate = fit_model(model, d.x, d.y, params=model.make_params(**d.start2))
    tc = fit_law(d.x, d.y, law="mehta", tie={"delta_eta": "eta_inf"})
    b2 = rate.params["b2"].value
    assert 1.0 / tc.params["tau"].value == pytest.approx(b2, rel=1e-7)
    assert tc.params["tau"].stderr == pytest.approx(rate.params["b2"].stderr / b2**2, rel=1e-4)
