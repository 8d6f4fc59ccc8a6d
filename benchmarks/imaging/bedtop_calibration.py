"""Calibration of the bed-top correction (`grain_top_px`) on renders with known truth.

The renders: the DEM-settled pile of tests/data/camera (400 grains of 1 mm in
an 8 mm tube) seen by the virtual camera (`render_run`) from azimuths 10,
20, ..., 170 degrees (the pile turned about the tube's axis; azimuth 0, and
180 which is its mirror image, are the view `rough_tops.py` and the tests
measure, so they are left out), beads 6, 11, 16, 23 and 34 px across,
optical blur 0.3, 0.75, 1.25 and 1.75 px, noise 1.5 %, one frame each. For
each, the detector's whole-width mean (`ftlab.imaging.bedtop.whole_width_mean`:
the default read's columns and the wall read's, the blur measured by
`track_tube` at the outer wall edge) against the renderer's truth, the mean
over every inner column of the topmost drawn bead row (its `grain_row_px`).
`BIAS_PX` is the mean over the views of that difference at each (bead px,
blur); the blur axis is the renderer's sigma (`track_tube` reads it within
0.1 px on these walls from 16 px beads up, within 0.25 px at 8 px).

`MIN_ROUGHNESS_D` (0.2) is where the table stops applying: the detector's
`grain_roughness_px` / bead px is 0.22-0.39 on these 3-D renders (beads
6-34 px, blur up to 1.25 px; down to 0.15 at 6 px and 1.75 px, where the
smallest top grains fade), and 0.13-0.16 on the renderer's one-layer 2-D
bed (`rough_tops.py`), whose top this table does not describe. The script
prints the share of its renders below it, and what the table leaves on
them: in-sample, and leaving each view out (the table made from the other
16 views), the figure to expect on a view of a bed it has not seen.

It writes ftlab/imaging/_bedtop_table.py and a CSV of the renders beside
this script. Command (about a minute):

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/bedtop_calibration.py
"""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from ftlab.imaging import _bedtop_table as T
from ftlab.imaging import bedtop as B
from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube, track_tube

REPO = Path(__file__).resolve().parents[2]
PILE = REPO / "tests" / "data" / "camera" / "pile_8mm_pos.csv"
AZIMUTHS = tuple(float(a) for a in range(10, 180, 10))
BEADS = (6, 11, 16, 23, 34)
BLURS = (0.3, 0.75, 1.25, 1.75)
MIN_ROUGHNESS_D = 0.2


def pile_run(az_deg: float, work: Path) -> Path:
    """A RUN folder holding the pile turned so that the camera sees it from azimuth `az_deg`."""
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    run = work / f"run_{az_deg:g}"
    if not run.is_dir():
        pos = np.loadtxt(PILE, delimiter=",", skiprows=1)
        a = math.radians(az_deg)  # a camera at azimuth a sees u = x cos a + y sin a: turn the pile by -a
        u = pos[:, 0] * math.cos(a) + pos[:, 1] * math.sin(a)
        v = -pos[:, 0] * math.sin(a) + pos[:, 1] * math.cos(a)
        (run / "snapshots").mkdir(parents=True)
        (run / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
        save_snapshot(run / "snapshots" / "cycle_000.npz",
                      State.spheres(np.column_stack([u, v, pos[:, 2]]), 0.5e-3, 2500.0))
    return run


def measure(img, bead_px):
    """The detector on one frame with the blur from its wall edge; `whole` is grain_top_px before the
    table's bias (the smooth-top refusal off)."""
    g = decode(img)[0]
    geo = detect_tube(g)
    _, info = track_tube(g, geo)
    m = measure_interfaces(g, geo, DetectOptions(bead_px=float(bead_px)), blur_px=info["blur_px"])
    return dict(raw=m["grain_row_px"], top=m["grain_top_px"], ok=m["grain_ok"], flag=m["grain_flag"],
                rough_d=m["grain_roughness_px"] / bead_px, blur_meas=info["blur_px"],
                whole=m["grain_top_px"] + B.top_bias(bead_px, info["blur_px"]))


def render_grid(azimuths, beads, blurs):
    """Yield (azimuth, bead px, blur px, frame, truth grain_row_px) for one render of the DEM
    pile per combination (noise 1.5 %, seed 1), each view's run prepared once."""
    import cv2

    from ftlab.imaging.render_run import render_run

    with tempfile.TemporaryDirectory() as tmp:
        for az in azimuths:
            run = pile_run(az, Path(tmp))
            for px in beads:
                for blur in blurs:
                    res = render_run(run, Path(tmp) / "frames", mm_per_px=1.0 / px, frames_per_cycle=1,
                                     noise=0.015, blur_px=blur, seed=1, overwrite=True)
                    img = cv2.imread(str(res["frames"][0]), cv2.IMREAD_UNCHANGED)
                    yield az, px, blur, img, float(res["truth"]["grain_row_px"].iloc[0])


def main(argv=None):
    rows = []
    saved = T.MIN_ROUGHNESS_D
    T.MIN_ROUGHNESS_D = 0.0
    try:
        for az, px, blur, img, truth in render_grid(AZIMUTHS, BEADS, BLURS):
            r = measure(img, px)
            rows.append(dict(azimuth_deg=az, bead_px=px, blur_px=blur, truth_def=truth,
                             bias=r["whole"] - truth, **r))
            print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in rows[-1].items()},
                  file=sys.stderr, flush=True)
    finally:
        T.MIN_ROUGHNESS_D = saved
    t = pd.DataFrame(rows)
    good = t[t.ok]
    bias = [[float(good[(good.bead_px == px) & (good.blur_px == b)].bias.mean()) for b in BLURS] for px in BEADS]
    src = ['"""Tables of the bed-top correction, written by benchmarks/imaging/bedtop_calibration.py (do not edit;',
           'rerun it: see its docstring for the renders and the command)."""',
           f"BEAD_PX = {tuple(float(v) for v in BEADS)!r}",
           f"BLUR_PX = {tuple(float(v) for v in BLURS)!r}  # optical blur (Gaussian sigma, px)",
           "BIAS_PX = (  # whole_width_mean - the true whole-width mean, px; rows: BEAD_PX, columns: BLUR_PX",
           *[f"    {tuple(round(v, 4) for v in e)!r}," for e in bias], ")",
           f"MIN_ROUGHNESS_D = {MIN_ROUGHNESS_D!r}  # grain_roughness_px / bead px below this: not a rough 3-D top",
           ""]
    (REPO / "ftlab" / "imaging" / "_bedtop_table.py").write_text("\n".join(src))
    print("\n".join(src))
    # what the table leaves on the renders it came from (in-sample), by bead size and blur
    t["resid"] = t.bias - [bias[BEADS.index(p)][BLURS.index(b)] for p, b in zip(t.bead_px, t.blur_px)]
    print("in-sample residual (px) by bead size: mean, sd, max |.|; blur read at the wall: mean - true, sd")
    print(t[t.ok].groupby("bead_px").resid.agg(["mean", "std", lambda v: v.abs().max()]).round(3).to_string())
    # leave one view out: each render against the table made from the other views (its mean without it)
    n = t.groupby(["bead_px", "blur_px"]).bias.transform("count")
    t["loo"] = t.resid * n / (n - 1)
    print("leave-one-view-out residual (px) by bead size: sd, share within +-0.3 px, max |.|")
    print(t[t.ok].groupby("bead_px").loo.agg(["std", lambda v: (v.abs() <= 0.3).mean(), lambda v: v.abs().max()])
          .round(3).to_string())
    low = t.rough_d < MIN_ROUGHNESS_D
    print(f"renders below MIN_ROUGHNESS_D = {MIN_ROUGHNESS_D}: {int(low.sum())} of {len(t)}",
          t[low][["azimuth_deg", "bead_px", "blur_px", "rough_d"]].to_string(index=False) if low.any() else "")
    print(t.assign(db=t.blur_meas - t.blur_px).groupby(["bead_px", "blur_px"]).db.agg(["mean", "std"]).round(3).to_string())
    t.to_csv(Path(__file__).with_suffix(".csv"), index=False, float_format="%.4f")


if __name__ == "__main__":
    main()
