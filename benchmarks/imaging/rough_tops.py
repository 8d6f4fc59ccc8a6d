"""Bed-top offsets on rough tops: bead size in px x blur x roughness.

Two beds: the renderer's own 2-D bed (`synth.make_scene`: top beads scattered
over one radius, 1280x1024, 0.037 mm/px) and a 3-D bed, the DEM-settled pile
of tests/data/camera (400 grains of 1 mm in an 8 mm tube) filmed by the
virtual camera (`render_run`: every grain drawn at its projected position, so
the top is the highest grain along each line of sight). For each, the
detector's `grain_row_px` against the drawn truth:

* offset (definition): against the mean over *all* inner columns of the
  topmost drawn bead row (the renderer's `grain_row_px`, = the packing's
  side profile, `eta_height`'s definition);
* offset (kept columns): against the same mean over the columns the
  detector reads (the inner width less `wall_margin_px` at each wall), i.e.
  the silhouette estimate alone; the difference of the two is what the
  columns next to the walls, which the detector does not read, hold;
* `grain_top_px` (definition): the whole-width top (`ftlab.imaging.bedtop`,
  given the bead size in px and the blur `track_tube` measures at the wall
  edge) against the definition. Its table comes from other views of the same
  pile (`bedtop_calibration.py`, azimuths 10-170 degrees); this is azimuth 0.
  On a top smoother than `MIN_ROUGHNESS_D` (the 2-D bed) it is refused
  (NaN, `grain_top_flag` = `smooth_top`).

Positive offsets: the estimate lies below the truth (rows grow downwards).

Command (prints a markdown table; `--out CSV` also writes it):

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/rough_tops.py --out benchmarks/imaging/rough_tops.csv
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

import ftlab.imaging.synth as S
from ftlab.imaging import _synth_kernels as SK
from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube, track_tube

REPO = Path(__file__).resolve().parents[2]
PILE = REPO / "tests" / "data" / "camera" / "pile_8mm_pos.csv"


def _kept_truth(prof, tr, margin):
    """Mean of the drawn top profile over the columns the detector reads."""
    xl, xr = tr["inner_left_px"] + margin, tr["inner_right_px"] - margin
    cols = np.arange(int(math.floor(xl)) + 1, int(math.ceil(xr)))
    return float(prof[cols].mean())


def _measure(frames, margin, bead_px):
    geo, rows = None, []
    opts = DetectOptions(bead_px=float(bead_px))
    for img, tr, prof in frames:
        g = decode(img)[0]
        geo = geo or detect_tube(g)
        _, info = track_tube(g, geo)  # the blur measured at the wall edge, as `images process` does
        m = measure_interfaces(g, geo, opts, blur_px=info["blur_px"])
        rows.append(dict(err_def=m["grain_row_px"] - tr["grain_row_px"], err_top=m["grain_top_px"] - tr["grain_row_px"],
                         blur_meas=info["blur_px"],
                         err_kept=m["grain_row_px"] - _kept_truth(prof, tr, margin),
                         rough=tr["grain_roughness_px"], ok=m["grain_ok"], flag=m["grain_flag"],
                         rough_meas_d=m["grain_roughness_px"] / bead_px, top_flag=m["grain_top_flag"]))
    return pd.DataFrame(rows)


def _capture():
    """Wrap synth.render_frame so that each frame's drawn top profile is kept."""
    cap = []
    orig = S.render_frame

    def wrapped(scene, *a, **k):
        img, tr = orig(scene, *a, **k)
        bx, by = S._to_image(scene.cfg, scene.bead_x, scene.bead_y - (a[0] if a else k.get("grain_shift_px", 0.0)),
                             k.get("camera_shift_px", (0.0, 0.0)))
        cap.append((img, tr, SK.bead_top_profile(bx, by, scene.bead_r, scene.cfg.image_size[0])))
        return img, tr
    S.render_frame = wrapped
    return cap


def synth_bed(cap, bead_px, blur, n=3):
    cfg = S.SceneConfig(image_size=(1280, 1024), mm_per_px=0.037, bead_mm=bead_px * 0.037, noise=0.015, blur_px=blur)
    scene = S.make_scene(cfg, seed=4, max_rise_px=4)
    rng = np.random.default_rng(1)
    cap.clear()
    for k in range(n):
        S.render_frame(scene, 0.7 * k, 0.4 * k, rng=rng)
    return list(cap)


def dem_bed(cap, bead_px, blur, work, n=3):
    from ftlab.imaging.render_run import render_run
    from ftlab.sim.io import save_snapshot
    from ftlab.sim.state import State

    run = work / "run"
    if not run.is_dir():
        (run / "snapshots").mkdir(parents=True)
        (run / "scene.toml").write_text('[container]\nkind = "cylinder"\ndiameter = 0.008\n')
        pos = np.loadtxt(PILE, delimiter=",", skiprows=1)
        save_snapshot(run / "snapshots" / "cycle_000.npz", State.spheres(pos, 0.5e-3, 2500.0))
    cap.clear()
    render_run(run, work / "frames", mm_per_px=1.0 / bead_px, frames_per_cycle=n, noise=0.015, blur_px=blur,
               seed=1, overwrite=True)
    return list(cap)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--beads", default="8,16,30")
    ap.add_argument("--blurs", default="0.5,1.0,1.5")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    margin = DetectOptions().wall_margin_px
    cap = _capture()
    res = []
    with tempfile.TemporaryDirectory() as tmp:
        for bed in ("2-D (synth)", "3-D (DEM pile)"):
            for px in [int(v) for v in args.beads.split(",")]:
                for blur in [float(v) for v in args.blurs.split(",")]:
                    frames = synth_bed(cap, px, blur) if bed.startswith("2") else dem_bed(cap, px, blur, Path(tmp))
                    df = _measure(frames, margin, px)
                    res.append(dict(bed=bed, bead_px=px, blur_px=blur, roughness_d=df.rough.mean() / px,
                                    offset_def_px=df.err_def.mean(), offset_kept_px=df.err_kept.mean(),
                                    offset_top_px=df.err_top.mean(), blur_meas_px=df.blur_meas.mean(),
                                    spread_px=df.err_def.std(), rejected=f"{(~df.ok).sum()}/{len(df)}",
                                    rough_meas_d=df.rough_meas_d.mean(),
                                    top_refused=f"{(df.top_flag != '').sum()}/{len(df)}",
                                    flags=";".join(sorted(set(";".join(df.flag).split(";")) - {""})) or "none"))
                    print(res[-1], file=sys.stderr, flush=True)
    t = pd.DataFrame(res)
    if args.out:
        t.to_csv(args.out, index=False, float_format="%.3f")
    print("| bed | beads px | blur px (measured) | roughness d (measured) | grain_row_px − definition | "
          "grain_row_px − kept columns | grain_top_px − definition | spread px | rejected |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in t.itertuples():
        top = f"{r.offset_top_px:+.2f}" if np.isfinite(r.offset_top_px) else f"refused {r.top_refused} (smooth_top)"
        print(f"| {r.bed} | {r.bead_px} | {r.blur_px:.1f} ({r.blur_meas_px:.2f}) | {r.roughness_d:.2f} ({r.rough_meas_d:.2f}) | "
              f"{r.offset_def_px:+.2f} | {r.offset_kept_px:+.2f} | {top} | {r.spread_px:.3f} | {r.rejected} |")


if __name__ == "__main__":
    main()
