"""The shipped eta(n) tables: reproducible from their generator, and the
fits recover the parameters they were generated with (sample_data/eta_tables.md)."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from ftlab.cli import main
from ftlab.fit import fit_global, fit_law, read_series


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


@pytest.fixture(scope="module")
def gen(repo_dir):
    spec = importlib.util.spec_from_file_location("make_eta_tables", repo_dir / "sample_data" / "make_eta_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tables_are_reproducible(gen, repo_dir):
    for name, text in gen.make_tables().items():
        assert (repo_dir / "sample_data" / f"{name}.csv").read_text() == text


@pytest.mark.parametrize("name", ["eta_loose", "eta_dense"])
def test_fit_recovers_generating_parameters(gen, repo_dir, name):
    x, y, s = read_series(repo_dir / "sample_data" / f"{name}.csv")
    assert s is not None and np.all(s == gen.SIGMA)
    r = fit_law(x, y, s)
    assert r.identifiable
    for k, v in zip(("eta_inf", "delta_eta", "tau"), gen.TABLES[name]):
        assert abs(r.params[k].value - v) < 3 * r.params[k].stderr, k


def test_brlp_table_is_not_identifiable(repo_dir):
    x, y, s = read_series(repo_dir / "sample_data" / "eta_brlp.csv")
    r = fit_law(x, y, s)
    assert not r.identifiable and any("tau" in w for w in r.warnings)


def test_quickstart_command(repo_dir, tmp_path, capsys):
    # README: ftlab fit sample_data/eta_loose.csv --law all --plot fit_loose.png
    png = tmp_path / "fit_loose.png"
    assert main(["fit", str(repo_dir / "sample_data" / "eta_loose.csv"), "--law", "all",
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "laws ranked by AIC" in out and png.stat().st_size > 10_000


def test_plot_fit_draws_the_reported_curve(repo_dir):
    from matplotlib.figure import Figure

    from ftlab.fit import plot_fit

    x, y, s = read_series(repo_dir / "sample_data" / "eta_dense.csv")
    r = fit_law(x, y, s)
    ax = plot_fit(r, x, y, s)
    assert len(ax.figure.axes) == 2  # data + residual panel
    curve = ax.get_lines()[-1]
    assert np.allclose(curve.get_ydata(), r.eval(curve.get_xdata()))
    resid = ax.figure.axes[1].get_lines()[-1]
    assert np.allclose(resid.get_ydata(), (y - r.eval(x)) / s)
    own = Figure().add_subplot()
    assert plot_fit(r, x, y, s, ax=own) is own and len(own.figure.axes) == 1


def test_global_fit_of_shipped_tables(repo_dir):
    # The three tables keep the paper's eta_inf (0.592, 0.596, 0.600): at
    # their noise a common value is rejected; the brlp table enters as a constant.
    data = [read_series(repo_dir / "sample_data" / f"eta_{k}.csv") for k in ("loose", "dense", "brlp")]
    g = fit_global(data, labels=["loose", "dense", "brlp"])
    assert g.comparison["shared_rejected"] is True
    assert any("brlp" in w for w in g.warnings)
    assert 0.592 < g.shared["eta_inf"].value < 0.600
