"""Keep an ensemble's finished realisations in the repository, and put them back.

The run folders of a long ensemble live outside the repository (``RUNS``) and do not always outlive a
session. A finished realisation needs only a few small files to count as finished (``ftlab ensemble
--resume`` skips it) and to enter every table (``realisations.csv``, the study's collate, the figures):
its ``scene.toml``, ``status.json`` and ``out/{cycles.csv, manifest.json, scene.toml}``. Snapshots,
Voronoi cells and checkpoints stay behind (the homogeneity analysis needs the snapshots: run it where
the folders are).

    python benchmarks/ensembles/archive.py save RUNS/ens16_g099_mur0.05_wet benchmarks/ensembles/physics/runs/mur0.05_wet
    python benchmarks/ensembles/archive.py restore benchmarks/ensembles/physics/runs/mur0.05_wet RUNS/ens16_g099_mur0.05_wet

``save`` copies ``ensemble.toml`` and every realisation that finished all its cycles (``status.json``
"done"); a realisation already in DEST is replaced only by one with more cycles. ``restore`` puts the
saved realisations into an ensemble folder whose own realisation is missing or has fewer cycles, and
``ensemble.toml`` when the folder has none; it refuses a folder that plans other scenes. The saved files
are the run's own, byte for byte: the same tables come out of either place.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.ensemble import folder as F  # noqa: E402
from ftlab.errors import InputError  # noqa: E402

FILES = ("scene.toml", "status.json", "out/cycles.csv", "out/manifest.json", "out/scene.toml")


def _finished(rd: Path) -> bool:
    try:
        return json.loads((rd / "status.json").read_text()).get("state") == "done"
    except (FileNotFoundError, json.JSONDecodeError):
        return False


def _realisations(ens: Path):
    plan = F.read_plan(ens)
    for s in plan.get("scenes", []):
        for i in range(int(plan["realisations"])):
            yield s["name"], i, F.run_dir(ens, s["name"], i)


def _copy(src_rd: Path, dst_rd: Path) -> None:
    for f in FILES:
        if (src_rd / f).is_file():
            (dst_rd / f).parent.mkdir(parents=True, exist_ok=True)
            tmp = (dst_rd / f).with_name((dst_rd / f).name + ".part")
            shutil.copyfile(src_rd / f, tmp)
            tmp.replace(dst_rd / f)


def save(ens: Path, dest: Path) -> int:
    if not (ens / "ensemble.toml").is_file():
        raise InputError(f"{ens}: not an ensemble folder (no ensemble.toml)")
    if not any(_finished(rd) for _, _, rd in _realisations(ens)):
        return 0  # nothing finished yet: no folder in the repository for it
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ens / "ensemble.toml", dest / "ensemble.toml")
    return _transfer(ens, dest)


def _transfer(src: Path, dst: Path) -> int:
    """Copy every finished realisation of `src` that `dst` lacks or has with fewer cycles; how many."""
    n = 0
    for name, i, rd in _realisations(src):
        to = F.run_dir(dst, name, i)
        if _finished(rd) and F.cycles_done(to) < F.cycles_done(rd):
            _copy(rd, to)
            n += 1
    return n


def restore(src: Path, ens: Path) -> int:
    if not (src / "ensemble.toml").is_file():
        raise InputError(f"{src}: not a saved ensemble (no ensemble.toml)")
    if (ens / "ensemble.toml").is_file():
        want = {s["name"] for s in F.read_plan(src).get("scenes", [])}
        have = {s["name"] for s in F.read_plan(ens).get("scenes", [])}
        if want != have:
            raise InputError(f"{ens}: plans the scenes {sorted(have)}, {src} holds {sorted(want)}; "
                             "restore into the ensemble it was saved from")
    else:
        ens.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / "ensemble.toml", ens / "ensemble.toml")
    return _transfer(src, ens)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a1 = sub.add_parser("save", help="copy the finished realisations of ENSEMBLE into DEST")
    a1.add_argument("ensemble", type=Path)
    a1.add_argument("dest", type=Path)
    a2 = sub.add_parser("restore", help="put the realisations saved in SRC back into ENSEMBLE")
    a2.add_argument("src", type=Path)
    a2.add_argument("ensemble", type=Path)
    a = ap.parse_args(argv)
    try:
        if a.cmd == "save":
            print(f"{a.dest}: {save(a.ensemble, a.dest)} realisation(s) saved from {a.ensemble}")
        else:
            print(f"{a.ensemble}: {restore(a.src, a.ensemble)} realisation(s) restored from {a.src}")
    except InputError as exc:
        print(f"archive: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
