"""Calibration of the bed-top correction (`grain_top_px`) on renders with known truth.

The renders: the DEM-settled pile of tests/data/camera (400 grains of 1 mm in
an 8 mm tube) seen by the virtual camera (`render_run`) from azimuths 30, 60,
90, 120 and 150 degrees (the pile turned about the tube's axis; azimuth 0,
and 180 which is its mirror image, are the view `rough_tops.py` and the
tests measure, so they are left out), beads 6, 11, 16, 23 and 34 px across,
optical blur 0.3, 0.75, 1.25 and 1.75 px, noise 1.5 %, one frame each. For
each, the detector's `grain_row_px` against the renderer's drawn top
profile (`bead_top_profile`: the topmost bead row in each column):

* edge term: `grain_row_px` minus the profile's mean over the columns the
  detector reads (the inner width less `wall_margin_px` at each wall),
  averaged over the views, tabulated against the optical blur (the
  renderer's Gaussian sigma; in a frame, `track_tube`'s `blur_px` measured at
  the outer wall edge estimates it) and the bead diameter in px;
* wall term: the depth of each wall column left unread (profile row minus
  that kept mean), in bead diameters, against its distance from the inner
  wall edge in bead diameters; binned means.

It writes ftlab/imaging/_bedtop_table.py (the two tables; `bedtop.py`
interpolates them) and a CSV of the renders beside this script. Command:

    NUMBA_NUM_THREADS=1 nice -n 10 python benchmarks/imaging/bedtop_calibration.py
"""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

import ftlab.imaging.synth as S
from ftlab.imaging import _synth_kernels as SK
from ftlab.imaging.bedtop import inner_columns
from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube, track_tube

REPO = Path(__file__).resolve().parents[2]
PILE = REPO / "tests" / "data" / "camera" / "pile_8mm_pos.csv"
AZIMUTHS = (30.0, 60.0, 90.0, 120.0, 150.0)
BEADS = (6, 11, 16, 23, 34)
BLURS = (0.3, 0.75, 1.25, 1.75)
S_BINS = np.array([0.0, 0.02, 0.04, 0.07, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5])  # wall-column distance bins (d)


def frames_of_view(az_deg, bead_px, blurs, work: Path):
    """One frame per blur of the pile seen from azimuth `az_deg`, with the drawn top profile of each."""
    from ftlab.imaging.render_run import render_run
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    pos = np.loadtxt(PILE, delimiter=",", skiprows=1)
    a = math.radians(az_deg)  # a camera at azimuth a sees u = x cos a + y sin a: turn the pile by -a
    u = pos[:, 0] * math.cos(a) + pos[:, 1] * math.sin(a)
    v = -pos[:, 0] * math.sin(a) + pos[:, 1] * math.cos(a)
    run = work / f"run_{az_deg:g}"
    if not run.is_dir():
        (run / "snapshots").mkdir(parents=True)
        (run / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
        save_snapshot(run / "snapshots" / "cycle_000.npz",
                      State.spheres(np.column_stack([u, v, pos[:, 2]]), 0.5e-3, 2500.0))
    cap = []
    orig = S.render_frame

    def keep_profile(scene, *a_, **k):
        img, tr = orig(scene, *a_, **k)
        bx, by = S._to_image(scene.cfg, scene.bead_x, scene.bead_y, (0.0, 0.0))
        cap.append((img, tr, SK.bead_top_profile(bx, by, scene.bead_r, scene.cfg.image_size[0])))
        return img, tr

    S.render_frame = keep_profile
    try:
        out = []
        for blur in blurs:
            cap.clear()
            render_run(run, work / "frames", mm_per_px=1.0 / bead_px, frames_per_cycle=1, noise=0.015,
                       blur_px=blur, seed=1, overwrite=True)
            out.append((blur, *cap[0]))
        return out
    finally:
        S.render_frame = orig


def measure(img, tr, prof, bead_px, margin):
    g = decode(img)[0]
    geo = detect_tube(g)
    _, info = track_tube(g, geo)
    m = measure_interfaces(g, geo)
    allc, kept, wall_s = inner_columns(tr["inner_left_px"], tr["inner_right_px"], margin)
    kept_mean = float(prof[kept].mean())
    wall = allc[~np.isin(allc, kept)]
    s = wall_s / bead_px
    depth = (prof[wall] - kept_mean) / bead_px
    row = dict(raw=m["grain_row_px"], ok=m["grain_ok"], flag=m["grain_flag"], blur_meas=info["blur_px"],
               truth_def=tr["grain_row_px"], truth_kept=kept_mean, n_all=allc.size, n_kept=kept.size,
               edge=m["grain_row_px"] - kept_mean, wall_def=tr["grain_row_px"] - kept_mean)
    return row, s, depth


def main(argv=None):
    margin = DetectOptions().wall_margin_px
    rows, walls = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for az in AZIMUTHS:
            for px in BEADS:
                for blur, img, tr, prof in frames_of_view(az, px, BLURS, Path(tmp)):
                    r, s, dep = measure(img, tr, prof, px, margin)
                    rows.append(dict(azimuth_deg=az, bead_px=px, blur_px=blur, **r))
                    walls.append(np.column_stack([s, dep]))
                    print(rows[-1], file=sys.stderr, flush=True)
    t = pd.DataFrame(rows)
    t.to_csv(Path(__file__).with_suffix(".csv"), index=False, float_format="%.4f")
    # edge term: mean over the views of (raw - kept truth) at each (bead px, blur)
    good = t[t.ok]
    blur_axis = list(BLURS)
    edge = [[float(good[(good.bead_px == px) & (good.blur_px == b)].edge.mean()) for b in BLURS] for px in BEADS]
    w = np.vstack(walls)
    mid, dep = [], []
    for a, b in zip(S_BINS[:-1], S_BINS[1:]):
        sel = (w[:, 0] >= a) & (w[:, 0] < b)
        if sel.any():
            mid.append(float(w[sel, 0].mean()))
            dep.append(float(w[sel, 1].mean()))
    src = ['"""Tables of the bed-top correction, written by benchmarks/imaging/bedtop_calibration.py (do not edit;',
           'rerun it: see its docstring for the renders and the command)."""',
           f"BEAD_PX = {tuple(float(v) for v in BEADS)!r}",
           f"BLUR_PX = {tuple(round(v, 4) for v in blur_axis)!r}  # optical blur (Gaussian sigma, px)",
           "EDGE_PX = (  # grain_row_px - truth over the kept columns, px; rows: BEAD_PX, columns: BLUR_PX",
           *[f"    {tuple(round(v, 4) for v in e)!r}," for e in edge], ")",
           f"WALL_S_D = {tuple(round(v, 4) for v in mid)!r}  # distance of a wall column from the inner wall edge, d",
           f"WALL_DEPTH_D = {tuple(round(v, 4) for v in dep)!r}  # its depth below the kept columns' mean, d",
           f"MARGIN_PX = {margin!r}  # wall_margin_px of the calibration", ""]
    (REPO / "ftlab" / "imaging" / "_bedtop_table.py").write_text("\n".join(src))
    print("\n".join(src))
    # what the tables leave: the correction applied back to the calibration renders (in-sample), by bead size
    import importlib

    import ftlab.imaging._bedtop_table as TB
    import ftlab.imaging.bedtop as BT

    importlib.reload(TB)
    importlib.reload(BT)
    t["corrected"] = [r.raw + BT.top_correction(r.bead_px, r.blur_px, r.n_all, r.n_kept, r.wall_s) for r in
                      t.assign(wall_s=[w[:, 0] * px for w, px in zip(walls, t.bead_px)]).itertuples()]
    t["resid"] = t.corrected - t.truth_def
    print("in-sample residual of the corrected top (px), by bead size: mean, sd, max |.|")
    print(t[t.ok].groupby("bead_px").resid.agg(["mean", "std", lambda v: v.abs().max()]).round(3).to_string())
    t.to_csv(Path(__file__).with_suffix(".csv"), index=False, float_format="%.4f")


if __name__ == "__main__":
    main()
