"""``grain_row_px`` over a series: the whole-width bed top, consistently (ftlab.imaging.process._whole_width).

The DEM-settled pile of tests/data/camera (400 grains of 1 mm in an 8 mm tube) through the virtual camera
(`render_run`, azimuth 0, noise 1.5 %), one packing filmed `--frames` times (independent noise), beads 8 / 16
/ 30 px, blur 0.5 / 1.0 / 1.5 px, measured by `process_frames(bead_px="auto")` as `images process` does.
Against the renderer's truth (the mean over every inner column of the topmost drawn bead row, truth.csv):

* ``row``: the series' ``grain_row_px`` (every frame ``whole_width``: ``grain_top_px``), min .. max over frames;
* ``kept``: the kept-column mean (``grain_row_kept_px``, what ``grain_row_px`` was);
* ``offset``, ``sd``, ``MAD sd``: the series' median of ``grain_top_px`` − kept, the sd of the per-frame
  offsets (what an offset-filled frame's ``grain_err_px`` gets in quadrature) and their MAD-based sd;
* ``filled``: the same series with frame 2's bed below one bead diameter under its top replaced by flat
  grey plus noise (no bead texture: ``bead_px_flag`` set, ``grain_top_px`` empty, ``bead_px_unsure``), so that
  frame's ``grain_row_px`` is kept + offset (``whole_width_offset``): its ``grain_row_px`` − truth, and the jump,
  that minus the mean of the other frames' ``grain_row_px`` − truth.

Command (prints a markdown table; `--out CSV` also writes it):

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/grain_row_series.py --out benchmarks/imaging/grain_row_series.csv
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[2]
PILE = REPO / "tests" / "data" / "camera" / "pile_8mm_pos.csv"


def pile_run(tmp: Path) -> Path:
    """A one-cycle simulation run folder holding the DEM pile."""
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    run = tmp / "run"
    (run / "snapshots").mkdir(parents=True, exist_ok=True)
    (run / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
    pos = np.loadtxt(PILE, delimiter=",", skiprows=1)
    save_snapshot(run / "snapshots" / "cycle_000.npz", State.spheres(pos, 0.5e-3, 2500.0))
    return run


def flatten_bed(img: np.ndarray, top_row: float, bead_px: float, seed: int = 0) -> np.ndarray:
    """The frame with its bed from one bead diameter below `top_row` down replaced by its median grey plus
    1.5 % noise: no bead texture left to read a size from (the top grains stay)."""
    r0 = int(top_row + bead_px)
    out = img.copy()
    band = img[r0:].astype(float)
    full = 255.0 if img.dtype == np.uint8 else 65535.0
    noisy = np.median(band) + np.random.default_rng(seed).normal(0.0, 0.015 * full, band.shape)
    out[r0:] = np.clip(noisy, 0, full).astype(img.dtype)
    return out


def series(run: Path, out: Path, bead_px: float, blur: float, frames: int, unsure: int | None = None):
    """Render `frames` frames of the pile, optionally flatten frame `unsure`, process; (heights, truth)."""
    import cv2

    from ftlab.imaging import process_frames
    from ftlab.imaging.render_run import render_run

    render_run(run, out, mm_per_px=1.0 / bead_px, frames_per_cycle=frames, noise=0.015, blur_px=blur, seed=1,
               overwrite=True, progress=False)
    truth = pd.read_csv(out / "truth.csv")
    if unsure is not None:
        p = out / truth.file[unsure]
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(p), flatten_bed(img, truth.grain_row_px[unsure], bead_px))
    df = process_frames(out, times=out / "times.csv", mm_per_px=1.0 / bead_px, segment=False, bead_px="auto")
    return df, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        run = pile_run(tmp)
        for bead in (8, 16, 30):
            for blur in (0.5, 1.0, 1.5):
                df, tr = series(run, tmp / "f", bead, blur, a.frames)
                e = (df.grain_row_px - tr.grain_row_px).to_numpy()
                k = (df.grain_row_kept_px - tr.grain_row_px).to_numpy()
                g = df.attrs["grain_row"]
                df2, tr2 = series(run, tmp / "g", bead, blur, a.frames, unsure=2)
                e2 = (df2.grain_row_px - tr2.grain_row_px).to_numpy()
                src = df2.grain_row_source[2]
                rows.append(dict(bead_px=bead, blur_px=blur, source=g["source"],
                                 whole_width=f"{g['frames_whole_width']}/{g['frames_accepted']}",
                                 row_min=e.min(), row_max=e.max(), kept_min=k.min(), kept_max=k.max(),
                                 offset_px=g["offset_px"], offset_sd_px=g["offset_sd_px"], offset_mad_sd_px=g["offset_mad_sd_px"],
                                 filled_source=src, filled_flag=df2.grain_top_flag[2],
                                 filled_err=e2[2], filled_jump=e2[2] - np.delete(e2, 2).mean(),
                                 filled_err_px=df2.grain_err_px[2], plain_err_px=df2.grain_err_px[1]))
                print(rows[-1], flush=True)
    t = pd.DataFrame(rows)
    if a.out:
        t.to_csv(a.out, index=False, float_format="%.4f")
    print("| beads px | blur px | source (frames) | grain_row_px − truth | kept − truth | offset px (sd) "
          "| MAD sd | filled frame: source | − truth | jump | grain_err_px (unfilled) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in t.itertuples():
        print(f"| {r.bead_px} | {r.blur_px} | {r.source} ({r.whole_width}) | {r.row_min:+.2f} … {r.row_max:+.2f} "
              f"| {r.kept_min:+.2f} … {r.kept_max:+.2f} | {r.offset_px:+.2f} ({r.offset_sd_px:.2f}) "
              f"| {r.offset_mad_sd_px:.2f} | {r.filled_source} | {r.filled_err:+.2f} | {r.filled_jump:+.2f} "
              f"| {r.filled_err_px:.3f} ({r.plain_err_px:.3f}) |")


if __name__ == "__main__":
    main()
