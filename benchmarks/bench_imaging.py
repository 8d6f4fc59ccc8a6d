"""Imaging benchmark: frames/s and the speed/accuracy of the detector's options.

    nice -n 10 .venv/bin/python benchmarks/bench_imaging.py [--frames 8] [--repeats 3]

Prints markdown tables (copied into docs/imaging.md):
1. frames/s for 1280x1024 8- and 16-bit PNG frames: decode only, detection
   only (decoded frame in memory), both; 1 process and 2 (process pool via
   ``process_frames(workers=2)``, pool start included).
2. per option (columns averaged, sub-pixel method, smoothing, ROI): detection
   time per frame and the error against the renderer's truth (mean absolute
   row error and frame-to-frame displacement RMS, both interfaces), at noise
   0.01 and 0.03.
Times are medians over repeats; run on an otherwise idle machine.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    import cv2

    from ftlab.imaging import synth
    from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
    from ftlab.imaging.io import decode
    from ftlab.imaging.process import process_frames
    from ftlab.imaging.tube import detect_tube

    cv2.setNumThreads(1)
    n = a.frames
    print("## frames/s, 1280x1024\n")
    print("| bit depth | decode only | detect only | decode + detect, 1 process | decode + detect, 2 processes |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for bits in (8, 16):
            d = Path(tmp) / f"b{bits}"
            d.mkdir()
            cfg = synth.SceneConfig(bit_depth=bits)
            scene = synth.make_scene(cfg, seed=1, max_rise_px=5)
            rng = np.random.default_rng(0)
            for i in range(n):
                img, _ = synth.render_frame(scene, 0.3 * i, 0.2 * i, rng=rng)
                cv2.imwrite(str(d / f"f{i:03d}.png"), img)
            raws = [p.read_bytes() for p in sorted(d.glob("*.png"))]
            grey = [decode(r)[0] for r in raws]
            geo = detect_tube(grey[0])
            measure_interfaces(grey[0], geo)  # compile
            t_dec = _median_time(lambda: [decode(r) for r in raws], a.repeats) / n
            t_det = _median_time(lambda: [measure_interfaces(g, geo) for g in grey], a.repeats) / n
            t1 = _median_time(lambda: process_frames(d, mm_per_px=0.025, fps=1, segment=False), a.repeats) / n
            t2 = _median_time(lambda: process_frames(d, mm_per_px=0.025, fps=1, segment=False, workers=2),
                              a.repeats) / n
            print(f"| {bits} | {1 / t_dec:.0f} ({t_dec * 1e3:.1f} ms) | {1 / t_det:.0f} ({t_det * 1e3:.1f} ms) "
                  f"| {1 / t1:.1f} | {1 / t2:.1f} |")
    print("\n(`process_frames` also finds the tube on the median of the first 3 frames, once per series.)\n")
    print("## options: time and error against truth (1280x1024, 8-bit)\n")
    print("| option | noise | detect ms/frame | grain abs err px | grain disp RMS px | water abs err px | water disp RMS px |")
    print("|---|---|---|---|---|---|---|")
    variants = [("default (gauss, smooth 1, every column)", DetectOptions()),
                ("col_step=2", DetectOptions(col_step=2)), ("col_step=4", DetectOptions(col_step=4)),
                ("col_step=8", DetectOptions(col_step=8)),
                ("subpixel=parabola", DetectOptions(subpixel="parabola")),
                ("subpixel=centroid", DetectOptions(subpixel="centroid")),
                ("smooth_px=0", DetectOptions(smooth_px=0.0)), ("smooth_px=2", DetectOptions(smooth_px=2.0)),
                ("roi_rows=(150, 800)", DetectOptions(roi_rows=(150, 800)))]
    for noise in (0.01, 0.03):
        cfg = synth.SceneConfig(noise=noise, blur_px=1.0)
        scene = synth.make_scene(cfg, seed=2, max_rise_px=5)
        rng = np.random.default_rng(1)
        frames, truth = [], []
        for i in range(n):
            img, tr = synth.render_frame(scene, 0.37 * i, 0.23 * i, rng=rng)
            frames.append(decode(img)[0])
            truth.append(tr)
        geo = detect_tube(frames[0])
        tg = np.array([t["grain_row_px"] for t in truth])
        tw = np.array([t["water_row_px"] for t in truth])
        for name, opt in variants:
            res = [measure_interfaces(f, geo, opt) for f in frames]
            t = _median_time(lambda: [measure_interfaces(f, geo, opt) for f in frames], a.repeats) / n
            eg = np.array([r["grain_row_px"] for r in res]) - tg
            ew = np.array([r["water_row_px"] for r in res]) - tw
            print(f"| {name} | {noise} | {t * 1e3:.1f} | {np.abs(eg).mean():.3f} | "
                  f"{np.sqrt(np.mean(np.diff(eg) ** 2)):.3f} | {np.abs(ew).mean():.3f} | "
                  f"{np.sqrt(np.mean(np.diff(ew) ** 2)):.3f} |")


if __name__ == "__main__":
    main()
