"""The package as a lab installs it: file modes, package data, optional
extras, the public API, the example script."""
from __future__ import annotations

import inspect
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from ftlab.errors import InputError

REPO = Path(__file__).resolve().parents[1]


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002])
def test_atomic_write_honours_umask(tmp_path, mask):
    # reference: the mode a plain open() gives under the same umask
    # (0o666 & ~umask: 0644 under 022), not mkstemp's 0600
    from ftlab.provenance import atomic_write_text, umask, write_json

    old = os.umask(mask)
    try:
        assert umask() == mask
        with open(tmp_path / "plain.txt", "w") as f:
            f.write("x")
        atomic_write_text(tmp_path / "a.csv", "a,b\n1,2\n")
        write_json(tmp_path / "m.json", {"a": 1})
    finally:
        os.umask(old)
    want = _mode(tmp_path / "plain.txt")
    assert want == 0o666 & ~mask
    assert _mode(tmp_path / "a.csv") == want
    assert _mode(tmp_path / "m.json") == want


def test_cli_outputs_are_0644(tmp_path):
    # the files a command writes (here a fit figure and a snapshot export)
    # are readable by the group and others under umask 022
    import numpy as np

    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    st = State.spheres(np.array([[0.0, 0, 1e-3], [0, 0, 3e-3]]), 5e-4, 2500.0)
    old = os.umask(0o022)
    try:
        save_snapshot(tmp_path / "s.npz", st)
        from ftlab.cli import main

        assert main(["export", str(tmp_path / "s.npz"), "--format", "vtk", "--out", str(tmp_path / "x")]) == 0
    finally:
        os.umask(old)
    assert _mode(tmp_path / "s.npz") == 0o644
    files = list((tmp_path / "x").iterdir())
    assert files and all(_mode(p) == 0o644 for p in files)


def test_shipped_scenes_and_samples():
    # every scene of the repository's scenes/ is reachable as package data,
    # and the resource path is the same file (the link, in a checkout)
    from ftlab.resources import list_scenes, sample_path, scene_path

    names = sorted(p.stem for p in (REPO / "scenes").glob("*.toml"))
    assert list_scenes() == names and "quick_loose" in names
    for n in ("quick_loose", "quick_loose.toml", "scenes/quick_loose.toml"):
        assert scene_path(n).read_bytes() == (REPO / "scenes/quick_loose.toml").read_bytes()
    assert sample_path("eta_loose.csv").read_bytes() == (REPO / "sample_data/eta_loose.csv").read_bytes()
    assert len(list(sample_path("frames_loose").glob("*.png"))) == 9  # sample_data/README.md
    with pytest.raises(InputError, match="shipped scenes: .*quick_loose"):
        scene_path("no_such_scene")


def test_package_data_globs_cover_the_data():
    # pyproject's package-data patterns match every file of scenes/ and
    # sample_data/ through the ftlab/_data links (what goes into the wheel)
    import glob
    import tomllib

    pats = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["ftlab"]
    got = set()
    for pat in pats:
        got |= {Path(p).relative_to(REPO / "ftlab").as_posix()
                for p in glob.glob(str(REPO / "ftlab" / pat), recursive=True) if os.path.isfile(p)}
    want = {"_data/" + p.relative_to(REPO).as_posix() for d in ("scenes", "sample_data")
            for p in (REPO / d).rglob("*") if p.is_file() and "__pycache__" not in p.parts}
    assert want <= got


def test_missing_extra_names_the_install(monkeypatch):
    # a missing optional package is one line naming the extra
    from ftlab._optional import require

    monkeypatch.setitem(sys.modules, "distributed", None)  # import raises ImportError
    with pytest.raises(InputError, match=r"pip install 'ftlab\[cluster\]'"):
        require("distributed", "--scheduler tcp://x:8786")
    monkeypatch.setitem(sys.modules, "pyvoro2", None)
    with pytest.raises(InputError, match=r"pip install 'ftlab\[voro\]'"):
        require("pyvoro2", "engine='voro++'")


def test_license_and_version():
    import ftlab

    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    assert isinstance(ftlab.__version__, str) and ftlab.__version__
    assert not hasattr(ftlab, "PackageNotFoundError")


def test_public_api_is_the_real_functions():
    # every name ftlab exports resolves to its module's own object (not a
    # **kw wrapper), with a docstring; help() then shows the real signature
    import importlib

    import ftlab

    for name in ftlab.__all__:
        if name == "__version__":
            continue
        obj = getattr(ftlab, name)
        assert obj is getattr(importlib.import_module(ftlab._EXPORTS[name]), name), name
        assert (obj.__doc__ or "").strip(), f"{name} has no docstring"
    assert "law" in inspect.signature(ftlab.fit_law).parameters
    assert "eta0" in inspect.signature(ftlab.cycles_from_heights).parameters
    import ftlab.imaging as im

    assert im.process_frames is ftlab.process_frames


def test_fit_result_keeps_lmfit_model_result():
    # FitReport.result is lmfit's ModelResult of the same fit: same optimum
    import lmfit
    import numpy as np

    from ftlab.fit import fit_law, mehta

    n = np.arange(21.0)
    y = mehta(n, 0.592, 0.019, 3.5) + np.random.default_rng(2).normal(0, 1e-3, n.size)
    rep = fit_law(n, y, np.full(n.size, 1e-3))
    assert isinstance(rep.result, lmfit.model.ModelResult)
    assert rep.result.params["tau"].value == pytest.approx(rep.params["tau"].value, rel=1e-12)


def _mehta_rows(p, cycles=15):
    import numpy as np

    from ftlab.fit import mehta

    n = np.arange(cycles + 1)
    return n, [float(v) for v in mehta(n, *p)]


def test_fit_reads_a_run_folder_without_flags(tmp_path, capsys):
    # cycles.csv with exact Mehta data in eta_height and a different law in
    # eta_bulk: the default fit is eta_height's (documented choice), and
    # recovers its parameters to the optimiser's tolerance
    import json

    from ftlab.cli import main

    n, yh = _mehta_rows((0.590, 0.018, 4.0))
    _, yb = _mehta_rows((0.610, 0.010, 2.0))
    run = tmp_path / "RUN"
    run.mkdir()
    rows = ["cycle,eta_bulk,eta_height,sigma_v,static"] + [f"{c},{b!r},{h!r},0.1,1" for c, b, h in zip(n, yb, yh)]
    (run / "cycles.csv").write_text("\n".join(rows) + "\n")
    assert main(["fit", str(run), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["y_col"] == "eta_height"
    for k, v in (("eta_inf", 0.590), ("delta_eta", 0.018), ("tau", 4.0)):
        assert d["params"][k]["value"] == pytest.approx(v, rel=1e-5)
    assert main(["fit", str(run / "cycles.csv"), "--y-col", "eta_bulk", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["params"]["tau"]["value"] == pytest.approx(2.0, rel=1e-5)


def test_fit_reads_an_ensemble_folder(tmp_path, capsys):
    # ensemble.csv of two scenes (the agreed format): one fit per scene, on
    # eta_height_mean weighted by eta_height_sem; realisations.csv pooled
    import json

    import numpy as np

    from ftlab.cli import main

    ens = tmp_path / "ENS"
    ens.mkdir()
    truth = {"loose": (0.594, 0.019, 9.7), "dense": (0.600, -0.005, 5.0)}  # the paper's simulation fits
    cols = ["scene", "cycle", "n"] + [f"{c}_{s}" for c in ("eta_bulk", "eta_height", "sigma_v")
                                      for s in ("mean", "sd", "sem", "lo", "hi")]
    rows, real = [",".join(cols)], ["scene,realisation,seed,cycle,eta_bulk,eta_height,eta_core,sigma_v,static,cpu_s"]
    for sc, p in truth.items():
        n, y = _mehta_rows(p, 20)
        for c, v in zip(n, y):
            vals = [v, 0.002, 0.001, v - 0.002, v + 0.002]
            rows.append(",".join([sc, str(c), "4"] + [repr(float(x)) for x in vals * 3]))
            for r in range(4):
                real.append(f"{sc},{r},{r + 1},{c},{v!r},{v!r},{v!r},0.1,1,1.0")
    (ens / "ensemble.csv").write_text("\n".join(rows) + "\n")
    (ens / "realisations.csv").write_text("\n".join(real) + "\n")
    assert main(["fit", str(ens), "--json"]) == 0
    fits = json.loads(capsys.readouterr().out)["fits"]
    assert [f["series"] for f in fits] == ["ENS:loose", "ENS:dense"]
    for f, p in zip(fits, truth.values()):
        assert f["y_col"] == "eta_height_mean" and f["weighted"] is True
        assert [f["params"][k]["value"] for k in ("eta_inf", "delta_eta", "tau")] == pytest.approx(p, rel=1e-4)
    assert main(["fit", str(ens / "realisations.csv"), "--json"]) == 0
    fits = json.loads(capsys.readouterr().out)["fits"]
    assert [f["ndata"] for f in fits] == [84, 84]  # 21 cycles x 4 realisations, pooled per scene
    assert fits[0]["params"]["tau"]["value"] == pytest.approx(9.7, rel=1e-4)
    from ftlab.fit.io import read_series

    with pytest.raises(InputError, match="holds scenes loose, dense"):
        read_series(ens / "ensemble.csv")
    x, y, s = read_series(ens, scene="dense")
    assert len(x) == 21 and np.allclose(s, 0.001)


@pytest.mark.parametrize("with_run", [False, True])
def test_example_script_runs(tmp_path, with_run):
    # examples/frames_to_comparison.py end to end: frames rendered from the
    # paper's loose fit (0.592, 0.019, 3.5) -> eta(n) -> fit recovers them
    # (tolerances: the paper's own stderrs, 0.001 and 0.3); with --run, the
    # simulation side is read from a run folder of exact Mehta data
    import json

    args = [sys.executable, str(REPO / "examples" / "frames_to_comparison.py"), str(tmp_path / "out"),
            "--cycles", "8"]
    if with_run:
        n, y = _mehta_rows((0.594, 0.019, 9.7), 20)
        (tmp_path / "RUN").mkdir()
        (tmp_path / "RUN" / "cycles.csv").write_text(
            "cycle,eta_bulk,eta_height\n" + "".join(f"{c},{v!r},{v!r}\n" for c, v in zip(n, y)))
        args += ["--run", str(tmp_path / "RUN")]
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = subprocess.run(args, capture_output=True, text=True, env=env, timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "out" / "comparison.png").stat().st_size > 10_000
    fits = json.loads((tmp_path / "out" / "fits.json").read_text())
    p = fits["experiment"]["params"]
    assert abs(p["eta_inf"]["value"] - 0.592) < 0.001 and abs(p["tau"]["value"] - 3.5) < 0.3
    if with_run:
        assert fits["simulation"]["params"]["tau"]["value"] == pytest.approx(9.7, rel=1e-4)


def test_shipped_tomls_do_not_point_under_tmp():
    # scenes and sweep files that ship name paths inside the checkout
    # (benchmark piles: runs/, which .gitignore keeps out of the repository)
    import tomllib

    def values(d):
        for v in d.values():
            if isinstance(v, dict):
                yield from values(v)
            elif isinstance(v, list):
                for x in v:
                    yield from (values(x) if isinstance(x, dict) else [x])
            else:
                yield v

    files = sorted(REPO.glob("scenes/*.toml")) + sorted(REPO.glob("benchmarks/**/*.toml"))
    assert len(files) > 10
    for p in files:
        bad = [v for v in values(tomllib.loads(p.read_text())) if isinstance(v, str) and v.startswith("/tmp")]
        assert not bad, f"{p}: {bad[0]}"


def _subparsers(parser, prefix=()):
    import argparse

    for act in parser._actions:
        if isinstance(act, argparse._SubParsersAction):
            for name, sp in act.choices.items():
                yield prefix + (name,), sp
                yield from _subparsers(sp, prefix + (name,))


# commands whose help the imaging and report engineers own (see the report)
HELP_NOT_CHECKED = {"images", "report", "demo"}


def test_every_option_has_help_and_shows_its_default():
    # outside `images`: each option has help text, and an option with a
    # default (other than None: an automatic choice its help explains) shows it
    from ftlab.cli import build_parser

    seen = 0
    for path, sp in _subparsers(build_parser()):
        if path[0] in HELP_NOT_CHECKED:
            continue
        text = sp.format_help()
        for act in sp._actions:
            if not act.option_strings or act.dest == "help":
                continue
            seen += 1
            assert act.help, f"ftlab {' '.join(path)} {act.option_strings[0]}: no help text"
            if act.default is not None and not act.required:
                assert "default" in sp._get_formatter()._expand_help(act) or "default" in act.help, \
                    f"ftlab {' '.join(path)} {act.option_strings[0]}: default {act.default!r} not shown"
        assert "usage:" in text
    assert seen > 30


def test_host_records_the_cpu_numba_compiles_for(monkeypatch):
    # a trajectory is chaotic: the kernels' compile target (their round-off) is part of a run's record
    import numba

    from ftlab.provenance import host

    monkeypatch.setattr(numba.config, "CPU_NAME", None)
    monkeypatch.setattr(numba.config, "CPU_FEATURES", None)
    h = host()["numba_target"]
    assert isinstance(h["cpu_name"], str) and h["cpu_name"] and h["set"] is False
    monkeypatch.setattr(numba.config, "CPU_NAME", "znver3")
    assert host()["numba_target"] == {"cpu_name": "znver3", "set": True, "features": None}


def test_host_records_numpys_dispatch(monkeypatch):
    from ftlab.provenance import host

    monkeypatch.setenv("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")
    n = host()["numpy_simd"]
    assert n["disabled"] == "X86_V4 AVX512_ICL AVX512_SPR" and isinstance(n["avx512f"], bool)
    monkeypatch.delenv("NPY_DISABLE_CPU_FEATURES")
    assert host()["numpy_simd"]["disabled"] is None
