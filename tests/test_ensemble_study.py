"""A study over settings (`ftlab.ensemble.study`) on constructed ensembles whose
answer is known: every setting starts from the same piles, η∞ falls linearly
with the knob, both starts share it."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftlab.ensemble.study import collect, markdown, summarise_study
from ftlab.errors import InputError

REPO = Path(__file__).resolve().parents[1]
VALUES = (0.0, 0.05, 0.1)
SLOPE = -0.10                 # d eta_inf / d value, every start
ETA_INF0 = 0.600              # at value 0
R, K, B = 10, 20, 0.75        # realisations, cycles, contraction of the one-cycle map
STARTS = {"loose": 0.55, "dense": 0.615}


def _ensemble(root: Path, value: float, short: dict | None = None) -> Path:
    """One setting's ensemble folder: both starts, R realisations; realisation i has
    the same start packing and the same pile offset of eta_inf in every setting
    (those come from rng seeded by i), only the per-cycle noise is the setting's own."""
    import tomli_w

    ens = root / f"v{value}"
    plan = {"realisations": R, "scenes": [{"name": s, "cycles": K, "scene": {}} for s in STARTS]}
    ens.mkdir(parents=True)
    (ens / "ensemble.toml").write_text(tomli_w.dumps(plan))
    noise = np.random.default_rng(int(value * 1000) + 1)
    for j, (start, eta0) in enumerate(STARTS.items()):
        for i in range(R):
            pile = np.random.default_rng(100 * j + i)
            e0 = eta0 + pile.normal(0, 0.004)
            inf = ETA_INF0 + SLOPE * value + pile.normal(0, 0.003)   # the pile's own level, paired
            eta = [e0]
            for _ in range(K):
                eta.append(inf + B * (eta[-1] - inf) + noise.normal(0, 0.0008))
            n = (short or {}).get((start, i), K)
            rd = ens / "runs" / start / f"r{i:03d}"
            (rd / "out").mkdir(parents=True)
            (rd / "scene.toml").write_text(f"seed = {1000 + 10 * j + i}\n")
            lines = ["cycle,eta_bulk,eta_height,sigma_v,rise_mm,rise_bound_mm,cpu_s"]
            for c in range(n + 1):
                lines.append(f"{c},{eta[c]!r},{eta[c] - 0.05!r},0.05,{'' if c == 0 else 0.4},"
                             f"{'' if c == 0 else 0.8},{70.0 if c else 0.0}")
            (rd / "out" / "cycles.csv").write_text("\n".join(lines) + "\n")
    return ens


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    # realisation 3 of the loose start has only 12 cycles in the middle setting: left out of every setting
    ens = [(f"v{v}", _ensemble(root, v, {("loose", 3): 12} if v == 0.05 else None), v) for v in VALUES]
    table, k = collect(ens)
    return ens, table, k, summarise_study(table, n_boot=60)


def test_collect_keeps_the_realisations_every_setting_has(study):
    ens, table, k, _ = study
    assert k == K
    n = table[table["cycle"] == 0].groupby(["setting", "start"]).size()
    assert (n.xs("loose", level="start") == R - 1).all() and (n.xs("dense", level="start") == R).all()
    assert 3 not in set(table[(table["start"] == "loose")]["realisation"])
    # with 12 cycles asked for, realisation 3 is back
    t12, k12 = collect(ens, cycles=12)
    assert k12 == 12 and len(t12[(t12["cycle"] == 0) & (t12["start"] == "loose")]) == 3 * R


def test_slope_recovers_the_constructed_one(study):
    # constructed: d eta_inf / d value = -0.10 exactly, noise per cycle 0.0008, pile offsets 0.003
    # that cancel between settings; the fixed point of the map is unbiased here (no noise on eta_inf)
    *_, s = study
    for start in STARTS:
        for est in ("eta_inf_map", "eta_inf_mehta"):
            v = s["slope"][start][est]
            assert v["lo"] < SLOPE < v["hi"], (start, est, v)
            assert v["hi"] - v["lo"] < 0.03, (start, est, v)   # paired: the 0.003 pile offsets cancel


def test_levels_heave_and_common_test(study):
    *_, s = study
    rows = {(r["start"], r["setting"]): r for r in s["rows"]}
    for v in VALUES:
        for start in STARTS:
            r = rows[(start, f"v{v}")]
            truth = ETA_INF0 + SLOPE * v
            assert r["eta_inf_map_lo"] - 0.002 < truth < r["eta_inf_map_hi"] + 0.002, r   # sd of the mean ~0.001
            assert r["rise_over_bound_median"] == pytest.approx(0.5, abs=1e-12)
            assert r["cpu_s_per_cycle"] == 70.0
        t = s["settings"][f"v{v}"]["common_eta_inf"]["eta_inf_map"]
        assert abs(t["value"] - (ETA_INF0 + SLOPE * v)) < 0.004
    # paired differences at the last cycle: v0.1 - v0 is about -0.01 (slope x 0.1)
    p = {(q["a"].split("@")[1], q["b"].split("@")[1], q["a"].split("@")[0]): q for q in s["paired_last_cycle"]}
    for start in STARTS:
        q = p[("v0.0", "v0.1", start)]
        assert q["lo"] < SLOPE * 0.1 < q["hi"]
    assert "dη∞/d(value)" in markdown(s)


def test_settings_pair_by_pile_when_their_resettle_moved_the_start(study):
    # a setting at another contact resettles the same source pile to another cycle-0 eta (the loose pile
    # poured with rolling resistance stays at 0.5565 at mu_r 0.1 and collapses to 0.579 at 0): it is still
    # the same pile, so the study pairs it, start by start, and the difference includes that move
    ens, table, k, _ = study
    t = table.copy()
    moved = (t["setting"] == "v0.1") & (t["cycle"] == 0)
    t.loc[moved, "eta_bulk"] += 0.004
    s = summarise_study(t, n_boot=60)
    p = {(q["a"], q["b"]): q for q in s["paired_last_cycle"]}
    for start in STARTS:
        q = p[(f"{start}@v0.0", f"{start}@v0.1")]
        assert q["n"] == (R - 1 if start == "loose" else R)
        assert q["lo"] < SLOPE * 0.1 < q["hi"]          # the last cycle is not moved: the same answer
    # and never a loose pile against a dense one, though the two starts share their seeds
    assert all(q["a"].split("@")[0] == q["b"].split("@")[0] for q in s["paired_last_cycle"])


def test_a_setting_read_from_its_committed_tables_is_the_same_as_from_its_runs(study, tmp_path):
    # the run folders of a finished setting need not survive: its realisations.csv (what an ensemble
    # commits) stands in for them, realisation by realisation, and pairs with run folders as they would
    from ftlab.ensemble import folder as F
    from ftlab.ensemble.tables import realisation_table

    ens, table, k, _ = study
    lab, folder, value = ens[1]      # the middle setting, where loose r003 stops at 12 cycles
    rows = []
    for start in STARTS:
        for i in range(R):
            rd = F.run_dir(folder, start, i)
            rows.append((start, i, 1000 + 10 * list(STARTS).index(start) + i, rd, F.cycles_done(rd)))
    tables = tmp_path / "tables"
    tables.mkdir()
    realisation_table(rows).to_csv(tables / "realisations.csv", index=False)
    mixed = [ens[0], (lab, tables, value), ens[2]]
    t2, k2 = collect(mixed)
    assert k2 == k
    cols = ["scene", "start", "setting", "realisation", "seed", "cycle", "eta_bulk", "rise_mm", "cpu_s"]
    a = table[cols].sort_values(["scene", "realisation", "cycle"]).reset_index(drop=True)
    b = t2[cols].sort_values(["scene", "realisation", "cycle"]).reset_index(drop=True)
    assert a.equals(b)
    # the same answer: the constructed slope's estimate to the last digit
    s1, s2 = summarise_study(table, n_boot=60), summarise_study(t2, n_boot=60)
    assert s2["slope"]["loose"]["eta_inf_mehta"]["value"] == s1["slope"]["loose"]["eta_inf_mehta"]["value"]
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "realisations.csv").write_text("scene,cycle\nx,0\n")
    with pytest.raises(InputError, match="no column"):
        collect([ens[0], ("bad", bad, 0.2)])


def test_refusals(study, tmp_path):
    ens, *_ = study
    with pytest.raises(InputError, match="given twice"):
        collect([ens[0], ens[0]])
    with pytest.raises(InputError, match="not an ensemble folder"):
        collect([ens[0], ("x", tmp_path, 1.0)])
    with pytest.raises(InputError, match="two settings with different values"):
        from ftlab.ensemble.study import slope_replicates

        slope_replicates([np.zeros((2, 4))], [0.0], np.zeros((3, 2), int), "map")


def test_collate_script_writes_its_tables(study, tmp_path):
    ens, *_ = study
    args = [a for lab, d, v in ens for a in ("--ensemble", f"{lab}={d}:{v}")]
    args += ["--ensemble", f"off_line={ens[0][1]}"]     # a setting with no knob value (as 'wet'): value NaN
    res = subprocess.run([sys.executable, str(REPO / "benchmarks/ensembles/physics/collate.py"), *args,
                          "--out", str(tmp_path / "o"), "--bootstrap", "10", "--reference", "loose=0.6"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]

    def refuse(c):
        raise AssertionError(f"study.json holds {c}: not strict JSON")

    s = json.loads((tmp_path / "o" / "study.json").read_text(), parse_constant=refuse)
    # a NaN (the off-line setting's value; a flat start's eta_inf) comes out as null
    assert [r["value"] for r in s["rows"] if r["setting"] == "off_line"] == [None, None]
    assert set(s["slope"]) == set(STARTS) and (tmp_path / "o" / "study.csv").stat().st_size > 200
    assert s["reference"] == {"loose": 0.6}
    bad = subprocess.run([sys.executable, str(REPO / "benchmarks/ensembles/physics/collate.py"), *args,
                          "--out", str(tmp_path / "o2"), "--reference", "loose"], capture_output=True, text=True)
    assert bad.returncode == 2 and "expected START=ETA" in bad.stderr
    png = (tmp_path / "o" / "study.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_paired_ensembles_script_pairs_by_pile(study, tmp_path):
    # benchmarks/speed_accuracy/paired_ensembles.py: v0.05 against v0.0 on the same piles; constructed
    # difference at cycle K: SLOPE x 0.05 x (1 - B^K) = -0.005 (per-cycle noise 0.0008 each, stationary
    # sd 0.0012, so the 10-pile interval is about +-0.0013 wide): contains it, excludes 0, not equivalent
    ens, *_ = study
    script = str(REPO / "benchmarks/speed_accuracy/paired_ensembles.py")
    res = subprocess.run([sys.executable, script, "--reference", f"base={ens[0][1]}", "--arm", f"a={ens[1][1]}",
                          "--out", str(tmp_path / "p")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    import pandas as pd

    p = pd.read_csv(tmp_path / "p" / "paired_cycles.csv")
    want = SLOPE * 0.05 * (1 - B**K)
    for start in STARTS:
        last = p[(p["start"] == start) & (p["cycle"] == K)].iloc[0]
        assert last["diff_lo"] < want < last["diff_hi"] and last["diff_hi"] < 0 and not last["equivalent"]
        first = p[(p["start"] == start) & (p["cycle"] == 0)].iloc[0]
        assert first["diff_mean"] == 0.0    # the same piles: cycle 0 bit for bit
    assert "| loose | a |" in (tmp_path / "p" / "paired.md").read_text()
    # another pile in one realisation: refused, naming it
    import shutil

    other = tmp_path / "other"
    shutil.copytree(ens[1][1], other)
    f = other / "runs" / "dense" / "r004" / "out" / "cycles.csv"
    lines = f.read_text().splitlines()
    c = lines[1].split(",")
    c[1] = repr(float(c[1]) + 1e-6)
    f.write_text("\n".join([lines[0], ",".join(c)] + lines[2:]) + "\n")
    res = subprocess.run([sys.executable, script, "--reference", f"base={ens[0][1]}", "--arm", f"a={other}"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "r004" in res.stderr and "not the same piles" in res.stderr


def test_probe_figure_script_pairs_by_pile(study, tmp_path):
    # benchmarks/ensembles/physics/probe_figure.py: the dense start of v0.05 against v0.0, paired by pile;
    # constructed difference at cycle K: SLOPE x 0.05 x (1 - B^K) = -0.005 (see the test above)
    ens, *_ = study
    script = str(REPO / "benchmarks/ensembles/physics/probe_figure.py")
    res = subprocess.run([sys.executable, script, "--reference", f"ref={ens[0][1]}", "--probe", f"a={ens[1][1]}",
                          "--start", "dense", "--out", str(tmp_path / "f")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    import pandas as pd

    p = pd.read_csv(tmp_path / "f" / "probes.csv")
    want = SLOPE * 0.05 * (1 - B**K)
    last = p[p["cycle"] == K].iloc[0]
    assert last["n"] == R and last["diff_lo"] < want < last["diff_hi"] < 0
    assert p[p["cycle"] == 0]["diff_mean"].iloc[0] == 0.0          # the same piles
    t = pd.read_csv(tmp_path / "f" / "probes_last.csv")
    # the constructed files' rise 0.4 mm on a 0.8 mm bound at every cycle
    assert (t["rise_over_bound"] == 0.5).all() and (tmp_path / "f" / "probes.png").stat().st_size > 10_000
