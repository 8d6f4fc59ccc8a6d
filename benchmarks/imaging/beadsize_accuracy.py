"""Accuracy of the bead-size estimate (`bead_px_est`) and of `grain_top_px` with `--bead-px auto`.

Renders with known bead size and known mean-surface height (the renderer's
`grain_row_px`: the mean over every inner column of the topmost drawn bead
row):

* 3-D: the DEM-settled pile of tests/data/camera through the virtual camera
  (`render_run`) from azimuth 0, the view the template
  (`beadsize_calibration.py`, azimuths 10-170) and the `grain_top_px` table
  (`bedtop_calibration.py`) were not made from; beads 8, 12, 16, 22, 30 px,
  blur 0.5, 1.0, 1.5 px, noise 1.5 %; and at blur 1.0 the same frames
  through JPEG q72 and q88 and with 1e-4 hot pixels (saturated);
* 2-D: the renderer's own one-layer bed (`synth.make_scene`, 1280x1024,
  0.037 mm/px), beads 8, 16, 30 px, blur 0.5, 1.0, 1.5, JPEG q72 or none.

For each frame: the estimate over the true size, its flag, and `grain_top_px`
minus the truth with the true size given and with `auto`. Then the
sensitivity: how far an error in the bead size moves `grain_top_px` (it
enters only through `top_bias`, and through the `smooth_top` refusal).

Command (about half a minute; `--out CSV` writes the per-frame table):

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/beadsize_accuracy.py

With `--views`, instead: the pile from azimuths 0, 20, ..., 160 (views 20-160 are among the template's
and the grain_top table's: in-sample for the tables, but each view is its own arrangement of top grains),
beads 8, 16, 30 px x blur 0.5, 1.0, 1.5: how often the estimate is sure, and grain_top_px with auto and
with the true size against the definition (about a minute).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bedtop_calibration import pile_run  # noqa: E402

import ftlab.imaging.synth as S  # noqa: E402
from ftlab.imaging.bedtop import top_bias  # noqa: E402
from ftlab.imaging.interfaces import DetectOptions, measure_interfaces  # noqa: E402
from ftlab.imaging.io import decode  # noqa: E402
from ftlab.imaging.tube import detect_tube, track_tube  # noqa: E402


def variants(img):
    import cv2

    yield "png", img
    for q in (72, 88):
        yield f"jpeg{q}", cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])[1], cv2.IMREAD_UNCHANGED)
    rng = np.random.default_rng(3)
    hot = img.copy()
    n = max(1, int(1e-4 * hot.size))
    hot[rng.integers(0, hot.shape[0], n), rng.integers(0, hot.shape[1], n)] = 255
    yield "hot1e-4", hot


def measure(img, bead_px):
    g = decode(img)[0]
    geo = detect_tube(g)
    geo_t, info = track_tube(g, geo)
    given = measure_interfaces(g, geo_t, DetectOptions(bead_px=float(bead_px)), blur_px=info["blur_px"])
    auto = measure_interfaces(g, geo_t, DetectOptions(bead_px="auto"), blur_px=info["blur_px"])
    return dict(est=auto["bead_px_est"], ratio=auto["bead_px_est"] / bead_px, match=auto["bead_px_match"],
                est_flag=auto["bead_px_flag"], top_given=given["grain_top_px"], top_auto=auto["grain_top_px"],
                top_flag_given=given["grain_top_flag"], top_flag_auto=auto["grain_top_flag"],
                row=given["grain_row_px"], blur_meas=info["blur_px"], grain_ok=auto["grain_ok"])


def main(argv=None):
    import cv2

    from ftlab.imaging.render_run import render_run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path)
    ap.add_argument("--views", action="store_true")
    args = ap.parse_args(argv)
    if args.views:
        return views()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        run = pile_run(0.0, Path(tmp))
        for px in (8, 12, 16, 22, 30):
            for blur in (0.5, 1.0, 1.5):
                res = render_run(run, Path(tmp) / "frames", mm_per_px=1.0 / px, frames_per_cycle=1, noise=0.015,
                                 blur_px=blur, seed=1, overwrite=True)
                img = cv2.imread(str(res["frames"][0]), cv2.IMREAD_UNCHANGED)
                truth = float(res["truth"]["grain_row_px"].iloc[0])
                for name, im in (variants(img) if blur == 1.0 else [("png", img)]):
                    rows.append(dict(bed="3-D", bead_px=px, blur_px=blur, variant=name, truth=truth, **measure(im, px)))
        for px in (8, 16, 30):
            for blur in (0.5, 1.0, 1.5):
                for jq in (None, 72):
                    cfg = S.SceneConfig(image_size=(1280, 1024), mm_per_px=0.037, bead_mm=px * 0.037, noise=0.015,
                                        blur_px=blur, jpeg_quality=jq)
                    img, tr = S.render_frame(S.make_scene(cfg, seed=4, max_rise_px=4), rng=np.random.default_rng(1))
                    rows.append(dict(bed="2-D", bead_px=px, blur_px=blur, variant=f"jpeg{jq}" if jq else "png",
                                     truth=tr["grain_row_px"], **measure(img, px)))
    t = pd.DataFrame(rows)
    t["err_given"], t["err_auto"] = t.top_given - t.truth, t.top_auto - t.truth
    if args.out:
        t.to_csv(args.out, index=False, float_format="%.4f")
    print("| bed | beads px | blur px | frame | bead_px_est / true | match | bead_px_flag | grain_top_px − definition, "
          "size given | with auto | grain_top_flag (auto) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    def f(v):
        return f"{v:+.2f}" if np.isfinite(v) else "—"

    for r in t.itertuples():
        print(f"| {r.bed} | {r.bead_px} | {r.blur_px:.1f} | {r.variant} | {r.ratio:.3f} | {r.match:.2f} | "
              f"{r.est_flag or '—'} | {f(r.err_given)} | {f(r.err_auto)} | {r.top_flag_auto or '—'} |")
    print("\nsensitivity: grain_top_px change (px) for a bead size off by -20 / -10 / +10 / +20 % (top_bias)")
    print("| beads px | blur px | −20 % | −10 % | +10 % | +20 % |")
    print("|---|---|---|---|---|---|")
    for px in (8, 12, 16, 22, 30):
        for blur in (0.5, 1.0, 1.5):
            b0 = top_bias(px, blur)
            cells = [f"{b0 - top_bias(px * (1 + e), blur):+.3f}" for e in (-0.2, -0.1, 0.1, 0.2)]
            print(f"| {px} | {blur:.1f} | " + " | ".join(cells) + " |")


def views():
    import cv2

    from ftlab.imaging.render_run import render_run

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for az in range(0, 180, 20):
            run = pile_run(float(az), Path(tmp))
            for px in (8, 16, 30):
                for blur in (0.5, 1.0, 1.5):
                    res = render_run(run, Path(tmp) / "frames", mm_per_px=1.0 / px, frames_per_cycle=1,
                                     noise=0.015, blur_px=blur, seed=1, overwrite=True)
                    img = cv2.imread(str(res["frames"][0]), cv2.IMREAD_UNCHANGED)
                    truth = float(res["truth"]["grain_row_px"].iloc[0])
                    rows.append(dict(azimuth_deg=az, bead_px=px, blur_px=blur, truth=truth, **measure(img, px)))
    t = pd.DataFrame(rows)
    t["err_given"], t["err_auto"] = t.top_given - t.truth, t.top_auto - t.truth
    print("| beads px | blur px | sure | bead_px_est / true (sure) | grain_top_px filled, auto | "
          "within ±0.3 px, auto (of filled) | within ±0.3 px, size given | max abs(auto − given) px |")
    print("|---|---|---|---|---|---|---|---|")
    for (px, blur), g in t.groupby(["bead_px", "blur_px"]):
        sure = g[g.est_flag == ""]
        fill = g[np.isfinite(g.err_auto)]
        print(f"| {px} | {blur:.1f} | {len(sure)}/{len(g)} | {sure.ratio.min():.3f}–{sure.ratio.max():.3f} | "
              f"{len(fill)}/{len(g)} | {(fill.err_auto.abs() <= 0.3).sum()}/{len(fill)} | "
              f"{(g.err_given.abs() <= 0.3).sum()}/{len(g)} | {(fill.err_auto - fill.err_given).abs().max():.3f} |")


if __name__ == "__main__":
    main()
