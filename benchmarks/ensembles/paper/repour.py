"""Pour again the start piles of the dilation-1.10 paper ensemble (``RUNS/ens_paper``), and only them.

Every setting of issue 16's study starts from that ensemble's piles (``run_study.sh``, ``probe_dense.sh``:
``--piles-from RUNS/ens_paper``). The run folders live outside the repository and may be lost; the pours are
deterministic (the seed of realisation i, one thread), so they can be made again at ≈ 0.5 CPU h for 20
piles, where the whole ensemble cost 8.7 CPU h. This writes the folder the way ``ftlab ensemble`` would
(``ensemble.toml``, ``runs/S/rNNN/scene.toml``, the pour in ``runs/S/rNNN/out/pile/``), so ``--piles-from``
reads it as it read the original, and checks every pile against the original ensemble's committed cycle 0
(``benchmarks/ensembles/paper/tables/realisations.csv``: its pour steps and η_bulk).

    NUMBA_NUM_THREADS=1 nice -n 5 python benchmarks/ensembles/paper/repour.py --out RUNS/ens_paper [--workers 2]

Rerun it to go on (a finished pile is kept, a killed pour resumes from its checkpoint). Exit status 1 when
a pile differs from the original's (it says which, and by how much). ``--scenes``, ``--cycles`` and
``--table`` name another ensemble's scenes, planned cycles and committed ``realisations.csv``
(tested on a small one: tests/test_ensemble.py).
"""
from __future__ import annotations

import argparse
import csv
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
SCENES = [ROOT / "benchmarks" / "scenes_d110" / f"paper_{s}.toml" for s in ("loose", "dense")]
TABLE = HERE / "tables" / "realisations.csv"


def _pour(rd: str):
    """Pour realisation folder `rd`'s pile; returns (rd, steps, eta_bulk, cpu_s)."""
    import time

    from ftlab.sim.freeze_thaw import FreezeThawConfig, measure
    from ftlab.sim.pile import make_pile
    from ftlab.sim.scene import load_scene

    rd = Path(rd)
    scene = load_scene(rd / "scene.toml")
    c0 = time.process_time()
    st = make_pile(scene, out_dir=rd / "out" / "pile", resume=True, quiet=True)
    cpu = time.process_time() - c0
    row, _ = measure(st, scene, FreezeThawConfig.from_table(scene.freeze_thaw, str(rd / "scene.toml")))
    return str(rd), int(st.step), float(row["eta_bulk"]), cpu


def main(argv=None) -> int:
    from ftlab.ensemble import folder as F

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="the ensemble folder to make (RUNS/ens_paper)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--realisations", type=int, default=10)
    ap.add_argument("--scenes", nargs="+", type=Path, default=SCENES,
                    help="the ensemble's scenes (default: the dilation-1.10 paper scenes)")
    ap.add_argument("--cycles", type=int, default=20, help="the cycles its plan asked for (default 20)")
    ap.add_argument("--table", type=Path, default=TABLE,
                    help="its committed realisations.csv, whose cycle 0 each pile is checked against")
    a = ap.parse_args(argv)
    scenes = [F.load_scene_for_ensemble(p, cycles=a.cycles) for p in a.scenes]
    runs = F.prepare(a.out, scenes, a.realisations, resume=True, piles_from=None)
    with open(a.table, newline="") as f:
        ref = {(r["scene"], int(r["realisation"])): r for r in csv.DictReader(f) if r["cycle"] == "0"}
    index = {str(rd): (s.name, i) for s, i, _, rd in runs}
    bad = 0
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        for rd, steps, eta, cpu in ex.map(_pour, [str(rd) for *_, rd in runs]):
            name, i = index[rd]
            r = ref.get((name, i))
            if r is None:
                bad += 1
                print(f"{name} r{i:03d}: {steps} steps, eta_bulk {eta:.10f}: not in {a.table}", flush=True)
                continue
            d_eta = eta - float(r["eta_bulk"])
            same = steps == int(float(r["steps"])) and abs(d_eta) <= 1e-12
            bad += not same
            print(f"{name} r{i:03d}: {steps} steps, eta_bulk {eta:.10f} (original {float(r['eta_bulk']):.10f}, "
                  f"{d_eta:+.1e}), {cpu:.0f} CPU s: {'same' if same else 'DIFFERS'}", flush=True)
    print(f"{len(runs) - bad} of {len(runs)} piles as the original ensemble's", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
