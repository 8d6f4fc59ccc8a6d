"""ftlab beside the LAMMPS freeze-thaw peer, one to one (issue 16, "What it must show" 1).

The peer (``shared/bench/freeze_thaw_lammps``) ran 10 cycles from its own
loose and dense start piles with its settings (dilation 1.03, mu_r = 0,
unlinked void-void contacts on, fixed link rest lengths, drag 1 ms through
freeze and thaw, void mass floor 0.2 m_grain, ramps 10000/2000/8000 steps at
dt = t_c/50, settle to KE < 1e-6 m g d in 5000-step chunks, cap 150000).
One trajectory is one realisation of a chaotic process, so ftlab runs an
envelope: ``--realisations`` copies of each start pile that differ only by a
jitter of ``--jitter`` d (each grain moved by that distance in a random
direction, seed = the copy's index), each run with ``ftlab sim run`` in the
peer's settings (``peer_scene.toml`` beside this file), then the per-cycle
table of ftlab's envelope against the peer's numbers:

    python benchmarks/peer_envelope/run.py --loose LOOSE.dump --dense DENSE.dump --out DIR \
        [--realisations 5] [--cycles 10] [--jitter 1e-9]
    python benchmarks/peer_envelope/run.py --out DIR --table-only      # the table from what is done

Rerun the same command to go on after an interruption (every run is
``--resume``d); ``--only loose`` and ``--only dense`` in two processes run
the starts side by side (a run folder another process holds is refused by
its lock and left to that process). Writes DIR/<start>_jK/ (run folders), DIR/piles/ and
DIR/envelope.csv (per start and cycle: ftlab's n, min, max, mean, sd of
eta_bulk and eta_core, and of eta_vor, the peer's own bulk Voronoi measure
(its measure.py, imported from the shared folder) applied to ftlab's
snapshots, beside the peer's eta_vor and phi_core, and whether the peer lies
inside ftlab's min-max envelope).
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
PEER = REPO.parent / "shared" / "bench" / "freeze_thaw_lammps" / "results"


def jittered_pile(dump: Path, scene_path: Path, out: Path, k: int, jitter_d: float) -> Path:
    """``out``: the dump's grains with each centre moved by ``jitter_d`` d in a
    random direction (seed k), as an ftlab snapshot."""
    from ftlab.sim.io import read_pile, save_snapshot
    from ftlab.sim.scene import load_scene

    scene = load_scene(scene_path)
    st = read_pile(dump, scene)
    rng = np.random.default_rng(k)
    u = rng.normal(size=st.pos.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    st.pos[:] = st.pos + jitter_d * scene.grains.diameter * u
    out.parent.mkdir(parents=True, exist_ok=True)
    save_snapshot(out, st, extra={"source": str(dump), "jitter_d": jitter_d, "jitter_seed": k})
    return out


def run_one(start: str, k: int, dump: Path, args) -> Path:
    run = args.out / f"{start}_j{k}"
    pile = jittered_pile(dump, HERE / "peer_scene.toml", args.out / "piles" / f"{start}_j{k}.npz", k,
                         args.jitter) if not (args.out / "piles" / f"{start}_j{k}.npz").exists() \
        else args.out / "piles" / f"{start}_j{k}.npz"
    cmd = [sys.executable, "-m", "ftlab", "sim", "run", str(HERE / "peer_scene.toml"), "--out", str(run),
           "--quiet", "--set", f'freeze_thaw.pile="{pile.resolve()}"', "--set", f"freeze_thaw.cycles={args.cycles}",
           "--set", f'name="peer_{start}_j{k}"']
    for kv in args.set or ():
        cmd += ["--set", kv]
    if (run / "cycles.csv").exists():
        cmd.append("--resume")
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=False, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    return run


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def peer_measures(run: Path) -> dict[int, dict]:
    """The peer's own bulk Voronoi measure (its ``measure.py``: eta_vor, n_vor, ...)
    of every snapshot of an ftlab run, so that both codes' piles are measured
    by one definition; cached in RUN/peer_measures.csv."""
    cache = run / "peer_measures.csv"
    done = {int(float(r["cycle"])): r for r in _read(cache)} if cache.exists() else {}
    sys.path.insert(0, str(PEER.parent))
    import measure as peer  # shared/bench/freeze_thaw_lammps/measure.py, the peer's

    from ftlab.sim.io import load_snapshot

    snaps = sorted((run / "snapshots").glob("cycle_*.npz"))
    for sp in snaps:
        c = int(sp.stem.split("_")[1])
        if c in done:
            continue
        st, _ = load_snapshot(sp)
        g = st.kind == 0
        x, y, z = st.pos[g].T
        m = peer.voronoi_eta(x, y, z, st.radius[g], 0.005)  # its phi_* Monte Carlo costs ~1 min a pile
        done[c] = {"cycle": c, **{k: float(v) for k, v in m.items()}}
    if done:
        with open(cache, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(next(iter(done.values()))))
            w.writeheader()
            w.writerows(done[c] for c in sorted(done))
    return {c: {k: float(v) for k, v in r.items()} for c, r in done.items()}


def table(out: Path, starts=("loose", "dense")) -> list[dict]:
    rows = []
    for start in starts:
        peer = {int(float(r["cycle"])): r for r in _read(PEER / start / "cycles.csv")}
        runs = sorted(out.glob(f"{start}_j*/cycles.csv"))
        ours = [{int(float(r["cycle"])): r for r in _read(p)} for p in runs]
        same = [peer_measures(p.parent) for p in runs]
        for c in sorted(peer):
            vb = np.array([float(o[c]["eta_bulk"]) for o in ours if c in o])
            vc = np.array([float(o[c]["eta_core"]) for o in ours if c in o and o[c]["eta_core"] not in ("", "nan")])
            vv = np.array([m[c]["eta_vor"] for m in same if c in m])
            pv, pc = float(peer[c]["eta_vor"]), float(peer[c]["phi_core"])
            row = {"start": start, "cycle": c, "n": vb.size, "peer_eta_vor": pv, "peer_phi_core": pc}
            for name, v in (("eta_bulk", vb), ("eta_core", vc), ("eta_vor", vv)):
                row.update({f"{name}_min": v.min() if v.size else math.nan,
                            f"{name}_max": v.max() if v.size else math.nan,
                            f"{name}_mean": v.mean() if v.size else math.nan,
                            f"{name}_sd": v.std(ddof=1) if v.size > 1 else math.nan})
            row["peer_inside_eta_bulk"] = bool(vb.size) and bool(vb.min() <= pv <= vb.max())
            row["peer_minus_mean_eta_bulk"] = pv - row["eta_bulk_mean"]
            row["peer_inside_eta_vor"] = bool(vv.size) and bool(vv.min() <= pv <= vv.max())
            row["peer_minus_mean_eta_vor"] = pv - row["eta_vor_mean"]
            rows.append(row)
    with open(out / "envelope.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in r.items()})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loose", type=Path, help="the peer's loose start dump (shared/bench/lammps pour.in)")
    ap.add_argument("--dense", type=Path, default=REPO.parent / "shared/bench/freeze_thaw_lammps/dense_pour/"
                    "settled_mu0_N1850.dump", help="the peer's dense start dump")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--realisations", type=int, default=5)
    ap.add_argument("--cycles", type=int, default=10)
    ap.add_argument("--jitter", type=float, default=1e-9, help="jitter of the start positions, d (default 1e-9)")
    ap.add_argument("--only", choices=("loose", "dense"), help="run one start only (two processes, one each)")
    ap.add_argument("--set", action="append", metavar="KEY=V",
                    help="a scene key for every run (ftlab sim run --set), e.g. freeze_thaw.drag_law='\"uniform\"'")
    ap.add_argument("--table-only", action="store_true")
    ap.add_argument("--markdown", action="store_true", help="print the envelope as a markdown table")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    if not a.table_only:
        starts = [("loose", a.loose), ("dense", a.dense)]
        for k in range(a.realisations):          # realisation-major: a stopped run holds as many of each
            for start, dump in starts:
                if dump is None or (a.only and start != a.only):
                    continue
                run_one(start, k, dump, a)
    rows = table(a.out)
    if a.markdown:
        print("| start | cycle | n | ftlab eta_bulk min-max (mean) | ftlab piles, the peer's eta_vor: min-max (mean, sd) "
              "| peer eta_vor | peer - ftlab mean (eta_vor) | inside |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            if not r["n"]:  # no ftlab run has reached this cycle yet
                print(f"| {r['start']} | {r['cycle']} | 0 | – | – | {r['peer_eta_vor']:.4f} | – | – |")
                continue
            sd = f"{r['eta_vor_sd']:.4f}" if r["n"] > 1 else "–"  # one copy: no spread
            print(f"| {r['start']} | {r['cycle']} | {r['n']} | {r['eta_bulk_min']:.4f}-{r['eta_bulk_max']:.4f} "
                  f"({r['eta_bulk_mean']:.4f}) | {r['eta_vor_min']:.4f}-{r['eta_vor_max']:.4f} ({r['eta_vor_mean']:.4f}, "
                  f"{sd}) | {r['peer_eta_vor']:.4f} | {r['peer_minus_mean_eta_vor']:+.4f} | "
                  f"{'yes' if r['peer_inside_eta_vor'] else 'no'} |")
        return 0
    for r in rows:
        print(f"{r['start']:5s} {r['cycle']:2d}  n={r['n']}  ftlab eta_bulk {r['eta_bulk_min']:.4f}-{r['eta_bulk_max']:.4f}"
              f"  peer eta_vor {r['peer_eta_vor']:.4f}  inside={r['peer_inside_eta_bulk']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
