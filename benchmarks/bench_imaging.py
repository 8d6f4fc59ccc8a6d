"""Imaging benchmark: frames/s and the speed/accuracy of the detector's options.

    nice -n 10 .venv/bin/python benchmarks/bench_imaging.py [--frames 24] [--repeats 3] [--styles-only]
    nice -n 10 .venv/bin/python benchmarks/bench_imaging.py --speed-only       # process CPU time, frames/s
    nice -n 10 .venv/bin/python benchmarks/bench_imaging.py --degradations     # hard-frame accuracy table
    nice -n 10 .venv/bin/python benchmarks/bench_imaging.py --offsets          # bed-top offset: beads x defocus

Prints markdown tables (copied into docs/imaging.md):
1. frames/s for 1280x1024 8- and 16-bit PNG frames: decode only, detection
   only (decoded frame in memory), both; 1 process and 2 (process pool via
   ``process_frames(workers=2)``, pool start included).
2. per option (columns averaged, sub-pixel method, smoothing, ROI): detection
   time per frame and the error against the renderer's truth (mean absolute
   row error and frame-to-frame displacement RMS, both interfaces), at noise
   0.01 and 0.03.
3. renderer styles (bead rim profiles, meniscus band shapes, light, beads,
   tilt, JPEG): signed worst absolute error and displacement RMS against
   truth, and the flags raised, at 1280x1024 -- how much the accuracy
   depends on what the scene looks like.
Times are medians over repeats of the CPU time of this process and its
children (so the 2-process column is total CPU per frame, not wall time).
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _cpu():
    """CPU seconds of this process and its finished children (the machine is shared: wall time is not ours)."""
    import resource

    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + c.ru_utime + c.ru_stime


def _median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = _cpu()
        fn()
        ts.append(_cpu() - t)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--styles-only", action="store_true")
    ap.add_argument("--speed-only", action="store_true")
    ap.add_argument("--degradations", action="store_true")
    ap.add_argument("--offsets", action="store_true")
    a = ap.parse_args()
    if a.offsets:
        offsets()
        return
    if a.styles_only:
        styles()
        return
    if a.speed_only:
        speed()
        return
    if a.degradations:
        degradations()
        return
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
    styles()


STYLES = {
    "default": {},
    "wide dark rim (power 1.5)": dict(bead_rim_power=1.5),
    "soft rim (rim 0.35, centre 0.8)": dict(bead_t_rim=0.35, bead_t_centre=0.8),
    "thin rim, clear centre (power 6)": dict(bead_t_centre=1.0, bead_t_rim=0.1, bead_rim_power=6),
    "meniscus as a 0.3 mm line": dict(band_style="line", band_mm=0.3),
    "meniscus as a faint 0.12 mm line": dict(band_style="line", band_mm=0.12, band_t=0.4),
    "dim light (30 %), noise 2 %": dict(panel_level=0.3, noise=0.02),
    "strong light gradient + vignetting": dict(gradient=(0.4, 0.3), vignetting=0.4),
    "tilt 1 deg": dict(tilt_deg=1.0),
    "beads 0.9 mm": dict(bead_mm=0.9),
    "beads 0.3 mm": dict(bead_mm=0.3),
    "blur 2 px": dict(blur_px=2.0),
    "axis 40 px off centre": dict(axis_offset_px=40),
    "flat meniscus (rise 0.4 mm)": dict(meniscus_rise_mm=0.4),
    "JPEG q60": dict(jpeg_quality=60),
    "plain walls": dict(wall_style="plain"),
    "graded walls": dict(wall_style="soft"),
}


def styles(size=(1280, 1024), n=5):
    from ftlab.imaging import synth
    from ftlab.imaging.interfaces import measure_interfaces
    from ftlab.imaging.io import decode
    from ftlab.imaging.tube import detect_tube

    print(f"\n## renderer styles ({size[0]}x{size[1]}, {n} frames, shifts 0.4/0.3 px per frame)\n")
    print("| style | grain worst err px | grain disp RMS px | water worst err px | water disp RMS px | flags |")
    print("|---|---|---|---|---|---|")
    for name, kw in STYLES.items():
        cfg = synth.SceneConfig(image_size=size, **kw)
        scene = synth.make_scene(cfg, seed=7, max_rise_px=5)
        rng = np.random.default_rng(2)
        geo, eg, ew, flags = None, [], [], set()
        for k in range(n):
            img, tr = synth.render_frame(scene, 0.4 * k, 0.3 * k, rng=rng)
            g = decode(img)[0]
            geo = geo or detect_tube(g)
            m = measure_interfaces(g, geo)
            eg.append(m["grain_row_px"] - tr["grain_row_px"])
            ew.append(m["water_row_px"] - tr["water_row_px"])
            flags |= {f for f in (m["grain_flag"], m["water_flag"]) if f}
        eg, ew = np.array(eg), np.array(ew)
        print(f"| {name} | {eg[np.argmax(np.abs(eg))]:+.3f} | {np.sqrt(np.mean(np.diff(eg) ** 2)):.3f} | "
              f"{ew[np.argmax(np.abs(ew))]:+.3f} | {np.sqrt(np.mean(np.diff(ew) ** 2)):.3f} | "
              f"{', '.join(sorted(flags)) or 'none'} |")


def speed_frames(d: Path, n: int) -> None:
    """The speed benchmarks' frames: n 1280x1024 8-bit PNGs of the renderer's bed in folder d."""
    import cv2

    from ftlab.imaging import synth

    scene = synth.make_scene(synth.SceneConfig(bit_depth=8), seed=1, max_rise_px=5)
    rng = np.random.default_rng(0)
    for i in range(n):
        img, _ = synth.render_frame(scene, 0.3 * i, 0.2 * i, rng=rng)
        cv2.imwrite(str(d / f"f{i:03d}.png"), img)


def speed(n=12, repeats=5):
    """decode + track + detect, 1 process, 1280x1024 8-bit PNG: median process CPU time per frame."""
    import platform

    import cv2

    from ftlab.imaging.process import process_frames

    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        speed_frames(d, n)
        process_frames(d, mm_per_px=0.025, fps=1, segment=False)  # compile
        ts = []
        for _ in range(repeats):
            t = time.process_time()
            process_frames(d, mm_per_px=0.025, fps=1, segment=False)
            ts.append((time.process_time() - t) / n)
        nt = []
        for _ in range(repeats):
            t = time.process_time()
            process_frames(d, mm_per_px=0.025, fps=1, segment=False, track=False)
            nt.append((time.process_time() - t) / n)
        from ftlab.imaging.interfaces import measure_interfaces
        from ftlab.imaging.io import decode
        from ftlab.imaging.tube import detect_tube, track_tube

        raws = [q.read_bytes() for q in sorted(d.glob("*.png"))]
        g = decode(raws[0])[0]
        ref = detect_tube(g)
        parts = {"decode": lambda: [decode(r) for r in raws], "track_tube": lambda: [track_tube(g, ref) for _ in raws],
                 "measure_interfaces": lambda: [measure_interfaces(g, ref) for _ in raws]}
        part_ms = {k: _median_time(f, repeats) / n * 1e3 for k, f in parts.items()}
    m, mn = statistics.median(ts), statistics.median(nt)
    cpu = platform.processor() or platform.machine()
    print(f"decode + track + detect, 1 process, 1280x1024 8-bit: {1 / m:.1f} frames/s ({m * 1e3:.1f} ms/frame "
          f"process CPU, median of {repeats}); with track=False: {1 / mn:.1f} frames/s ({mn * 1e3:.1f} ms); "
          + ", ".join(f"{k} {v:.1f} ms" for k, v in part_ms.items()) + f"; {cpu}")


#: Degradations of the hard-frame table (1280x1024, 0.037 mm/px: beads 13.5 px, as in the issue's frames).
DEGRADATIONS = {
    "clean (noise 1 %, blur 0.8)": dict(noise=0.01, blur_px=0.8),
    "noise 3 %": dict(noise=0.03, blur_px=0.8),
    "defocus 0.55 px": dict(noise=0.015, blur_px=0.55),
    "defocus 1.35 px": dict(noise=0.015, blur_px=1.35),
    "JPEG q72": dict(noise=0.015, blur_px=1.0, jpeg_quality=72),
    "JPEG q88": dict(noise=0.015, blur_px=1.0, jpeg_quality=88),
    "hot pixels 5e-4": dict(noise=0.015, blur_px=1.0, hot_pixels=5e-4),
    "roll -0.41 deg + drift 0.3 px/frame": dict(noise=0.015, blur_px=1.0, tilt_deg=-0.41, drift_px=0.3),
    "wall bubbles + condensation": dict(noise=0.015, blur_px=1.0, wall_bubbles=12, condensation=0.3),
    "all of them (noise 3 %, defocus 1.35, JPEG q72-88)": dict(
        noise=0.03, blur_px=1.35, jpeg_quality=(72, 88), hot_pixels=3e-4, tilt_deg=-0.41, drift_px=0.3,
        wall_bubbles=12, condensation=0.3),
}


def degradations(n=16, seed=4, options=None):
    """Per degradation: debiased RMS, offset, reject rate and z-score spread of both interfaces
    against the renderer's truth, with the tube tracked per frame as process_frames does."""
    from ftlab.imaging import synth
    from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
    from ftlab.imaging.io import decode
    from ftlab.imaging.tube import detect_tube, track_tube

    opts = options or DetectOptions()
    print(f"\n## hard frames (1280x1024, 0.037 mm/px, {n} frames per row, random bed/water shifts)\n")
    print("| degradation | bed debiased RMS px | bed offset px | bed rejected | bed z sd | "
          "water debiased RMS px | water offset px | water rejected | water z sd |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, kw in DEGRADATIONS.items():
        kw = dict(kw)
        drift = kw.pop("drift_px", 0.0)
        cfg = synth.SceneConfig(image_size=(1280, 1024), mm_per_px=0.037, **kw)
        scene = synth.make_scene(cfg, seed=seed, max_rise_px=8)
        rng, walk = np.random.default_rng(seed + 1), np.random.default_rng(seed + 2)
        shift, ref = np.zeros(2), None
        rec = {"grain": ([], [], []), "water": ([], [], [])}
        for _ in range(n):
            img, tr = synth.render_frame(scene, walk.uniform(0, 6), walk.uniform(0, 4), rng=rng,
                                         camera_shift_px=tuple(shift), after_thaw=True)
            shift = shift + drift * walk.standard_normal(2)
            g = decode(img)[0]
            ref = ref or detect_tube(g)
            geom, info = track_tube(g, ref)
            m = measure_interfaces(g, geom, opts, camera_dx_px=info["tube_shift_px"])
            for key, (e, s, ok) in rec.items():
                e.append(m[f"{key}_row_px"] - tr[f"{key}_row_px"])
                s.append(m[f"{key}_err_px"])
                ok.append(m[f"{key}_ok"])
        cells = []
        for key, (e, s, ok) in rec.items():
            e, s, ok = np.array(e), np.array(s), np.array(ok)
            cells += [f"{e.std():.3f}", f"{e.mean():+.3f}", f"{int((~ok).sum())}/{n}", f"{((e - e.mean()) / s).std():.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def offsets(n=6, seed=4):
    """Bed-top offset from the renderer's mean top-surface row, beads 8-30 px x defocus 0.5-1.5 px."""
    from ftlab.imaging import synth
    from ftlab.imaging.interfaces import measure_interfaces
    from ftlab.imaging.io import decode
    from ftlab.imaging.tube import detect_tube

    blurs = (0.5, 1.0, 1.5)
    print("\n| beads (px across) | " + " | ".join(f"defocus {b} px" for b in blurs) + " |")
    print("|---" * (len(blurs) + 1) + "|")
    for bead_px in (8, 14, 30):
        cells = []
        for blur in blurs:
            cfg = synth.SceneConfig(image_size=(1280, 1024), mm_per_px=0.037, bead_mm=bead_px * 0.037,
                                    noise=0.015, blur_px=blur)
            scene = synth.make_scene(cfg, seed=seed, max_rise_px=8)
            rng, walk = np.random.default_rng(seed + 1), np.random.default_rng(seed + 2)
            geo, err = None, []
            for _ in range(n):
                img, tr = synth.render_frame(scene, walk.uniform(0, 6), walk.uniform(0, 4), rng=rng)
                g = decode(img)[0]
                geo = geo or detect_tube(g)
                err.append(measure_interfaces(g, geo)["grain_row_px"] - tr["grain_row_px"])
            cells.append(f"{np.mean(err):+.2f}")
        print(f"| {bead_px} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
