"""`ftlab fit` and `read_series`: one-line errors (exit 2), the DESIGN.md
JSON contract, the readable table, the figure."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ftlab.cli import main
from ftlab.errors import InputError
from ftlab.fit import mehta, read_series


pytestmark = pytest.mark.usefixtures("raise_on_fp")  # conftest: FP trouble raises, per test


def _write(path, text):
    path.write_text(text)
    return str(path)


def _table(tmp_path, name="eta.csv", eta_inf=0.592, delta=0.019, tau=3.5, seed=0, sigma=0.001,
           header="cycle,eta,eta_err"):
    n = np.arange(21)
    y = mehta(n, eta_inf, delta, tau) + np.random.default_rng(seed).normal(0, sigma, n.size)
    rows = [header] + [f"{i},{v:.6f},{sigma}" for i, v in zip(n, y)]
    return _write(tmp_path / name, "\n".join(rows) + "\n")


def _err(capsys, argv):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.err.strip()


@pytest.mark.parametrize(
    "body, expect",
    [
        ("cycle,eta\n0,0.5\n1,abc\n2,0.6\n", "column 'eta' row 3: 'abc' is not a number"),
        ("cycle,eta\n0,0.5\n1,\n2,0.6\n", "column 'eta' row 3: empty cell"),
        ("cycle,eta\n0,0.5\n1,nan\n2,0.6\n", "column 'eta' row 3: nan"),
        ("cycle,eta\n0,0.5\n1,0.6\n", "2 data row(s)"),
        ("cycle,eta\n0,0.6\n1,0.6\n2,0.6\n3,0.6\n", "column 'eta' is constant"),
        ("cycle,eta,eta_err\n0,0.5,0.001\n1,0.55,0\n2,0.6,0.001\n3,0.61,0.001\n",
         "column 'eta_err' (used automatically; pass --sigma-col none to fit unweighted) must be > 0, got 0 at row 3"),
        ("time_s,eta\n0,0.5\n1,0.55\n2,0.6\n", "no x column: neither 'n' nor 'cycle'"),
        ("cycle,phi\n0,0.5\n1,0.55\n2,0.6\n", "column 'eta' is missing; columns found: cycle, phi"),
        ("", "the file is empty"),
    ],
)
def test_bad_tables_one_line_exit_2(tmp_path, capsys, body, expect):
    path = _write(tmp_path / "bad.csv", body)
    code, err = _err(capsys, ["fit", path])
    assert code == 2
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith("ftlab: error: ") and path in err
    assert expect in err
    with pytest.raises(InputError):
        read_series(path)


def test_missing_file_and_too_few_points(tmp_path, capsys):
    code, err = _err(capsys, ["fit", str(tmp_path / "nope.csv")])
    assert code == 2 and "nope.csv: file not found" in err and "\n" not in err
    # 3 rows: enough to read, too few for Mehta's 3 free parameters
    path = _write(tmp_path / "three.csv", "cycle,eta\n0,0.58\n1,0.59\n2,0.595\n")
    code, err = _err(capsys, ["fit", path])
    assert code == 2 and "3 points for 3 free parameters" in err and "need at least 4" in err


@pytest.mark.parametrize(
    "argv, expect",
    [
        (["--fix", "tau"], "expected P=VALUE"),
        (["--fix", "tau=abc"], "'abc' is not a number"),
        (["--fix", "beta=1"], "law 'mehta' has no parameter 'beta'"),
        (["--tie", "delta_eta=__import__('os')"], "function '__import__' is not allowed"),
        (["--tie", "delta_eta=eta_inf", "--fix", "delta_eta=0.1"], "both fixed and tied"),
        (["--x-col", "n"], "column 'n' is missing"),
        (["--plot", "fig.bmp"], "unknown figure type '.bmp'"),
        (["--plot", "/no/such/dir/fig.png"], "does not exist"),
        (["--share", "eta_inf"], "--share needs at least two tables"),
    ],
)
def test_bad_options_one_line_exit_2(tmp_path, capsys, argv, expect):
    path = _table(tmp_path)
    code, err = _err(capsys, ["fit", path, *argv])
    assert code == 2 and "\n" not in err and expect in err, err


def test_json_contract(tmp_path, capsys):
    path = _table(tmp_path)
    assert main(["fit", path, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    # DESIGN.md: {"law", "params": {"eta_inf": {"value", "stderr"}, ...}, "redchi",
    #             "aic", "bic", "identifiable", "warnings"}
    assert d["law"] == "mehta"
    assert set(d["params"]) == {"eta_inf", "delta_eta", "tau"}
    for p in d["params"].values():
        assert isinstance(p["value"], float) and isinstance(p["stderr"], float)
    for k in ("redchi", "aic", "bic"):
        assert isinstance(d[k], float)
    assert d["identifiable"] is True and d["warnings"] == []
    # generated with tau = 3.5, eta_err used automatically as sigma
    assert abs(d["params"]["tau"]["value"] - 3.5) < 3 * d["params"]["tau"]["stderr"]
    assert d["weighted"] is True


def test_json_near_asymptote_has_nulls_not_nan(tmp_path, capsys):
    path = _table(tmp_path, eta_inf=0.600, delta=0.0, seed=5)
    assert main(["fit", path, "--json", "--law", "kww"]) == 0
    out = capsys.readouterr().out
    assert "NaN" not in out and "Infinity" not in out
    d = json.loads(out)
    assert d["identifiable"] is False and d["model"] == "constant"
    assert d["params"]["tau"]["value"] is None and d["params"]["beta"]["value"] is None
    assert any("tau" in w for w in d["warnings"])


def test_law_all_ranks_and_plots(tmp_path, capsys):
    path = _table(tmp_path)
    png = tmp_path / "fit.png"
    assert main(["fit", path, "--law", "all", "--json", "--plot", str(png)]) == 0
    d = json.loads(capsys.readouterr().out)
    aics = [r["aic"] for r in d["ranking"]]
    assert aics == sorted(aics) and d["law"] == d["ranking"][0]["law"]
    assert {r["law"] for r in d["ranking"]} == {"mehta", "kww", "nowak"}
    assert sum(r["akaike_weight"] for r in d["ranking"]) == pytest.approx(1.0)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_tie_reproduces_saturating_form(tmp_path, capsys):
    # y = b1 (1 - exp(-x / tau)) exactly: the tied fit recovers b1 and tau.
    x = np.linspace(1, 20, 15)
    y = 200 * (1 - np.exp(-x / 4.0))
    rows = ["x,y"] + [f"{float(a)!r},{float(b)!r}" for a, b in zip(x, y)]
    path = _write(tmp_path / "sat.csv", "\n".join(rows) + "\n")
    assert main(["fit", path, "--x-col", "x", "--y-col", "y", "--tie", "delta_eta=eta_inf",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["params"]["eta_inf"]["value"] == pytest.approx(200, rel=1e-8)
    assert d["params"]["tau"]["value"] == pytest.approx(4.0, rel=1e-8)
    assert d["params"]["delta_eta"]["tied"] == "eta_inf"


def test_share_global_table_and_json(tmp_path, capsys):
    a = _table(tmp_path, "loose.csv", 0.595, 0.019, 3.5, seed=1)
    b = _table(tmp_path, "dense.csv", 0.595, -0.021, 3.4, seed=2)
    png = tmp_path / "g.png"
    assert main(["fit", a, b, "--share", "eta_inf", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "shared eta_inf" in out and "verdict:" in out and "consistent" in out
    assert png.stat().st_size > 1000
    assert main(["fit", a, b, "--share", "eta_inf", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["comparison"]["shared_rejected"] is False
    assert [s["label"] for s in d["series"]] == ["loose", "dense"]


def test_readable_table_and_conf(tmp_path, capsys):
    path = _table(tmp_path)
    assert main(["fit", path, "--conf"]) == 0
    out = capsys.readouterr().out
    assert "eta_inf" in out and "tau" in out and "identifiable: yes" in out
    assert "confidence intervals" in out


def test_read_series_defaults(tmp_path):
    p = _write(tmp_path / "t.csv", "n,cycle,eta,eta_err\n1,0,0.5,0.01\n2,1,0.55,0.01\n3,2,0.6,0.02\n")
    x, y, s = read_series(p)
    assert x.tolist() == [1, 2, 3]  # 'n' wins over 'cycle'
    assert s.tolist() == [0.01, 0.01, 0.02]  # eta_err used automatically
    x, y, s = read_series(p, x_col="cycle", sigma_col="none")
    assert x.tolist() == [0, 1, 2] and s is None
    _, y, s = read_series(p, y_col="eta_err")
    assert s is None  # automatic sigma only for y = eta


def test_cli_module_is_light():
    # team rule: ftlab/<stage>/cli.py imports only argparse at import time
    import subprocess
    import sys

    code = ("import sys, ftlab.fit.cli; "
            "print(','.join(m for m in ('lmfit', 'scipy', 'numpy', 'pandas', 'matplotlib') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == ""
