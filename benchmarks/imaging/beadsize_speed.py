"""What `bead_px='auto'` costs per frame: `bench_imaging.py --speed-only`'s frames (1280x1024 8-bit PNG,
the renderer's bed, 12 frames), `process_frames` with one process, process CPU time per frame, the
default and 'auto' interleaved (median of 5 each), and `estimate_bead_px` alone.

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/beadsize_speed.py
"""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path



def main(n=12, repeats=5):
    import cv2

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from bench_imaging import speed_frames

    from ftlab.imaging.beadsize import estimate_bead_px
    from ftlab.imaging.interfaces import measure_interfaces
    from ftlab.imaging.io import decode
    from ftlab.imaging.process import process_frames
    from ftlab.imaging.tube import detect_tube

    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        speed_frames(d, n)  # the frames of bench_imaging.py --speed-only
        process_frames(d, mm_per_px=0.025, fps=1, segment=False, bead_px="auto")  # compile
        ts = {None: [], "auto": []}
        for _ in range(repeats):
            for bp in ts:
                t = time.process_time()
                process_frames(d, mm_per_px=0.025, fps=1, segment=False, bead_px=bp)
                ts[bp].append((time.process_time() - t) / n)
        g = decode((d / "f000.png").read_bytes())[0]
        ref = detect_tube(g)
        m = measure_interfaces(g, ref)
        y = m["grain_row_px"]
        il, ir = float(ref.col("inner_left", y)), float(ref.col("inner_right", y))
        te = []
        for _ in range(repeats):
            t = time.process_time()
            for _ in range(n):
                estimate_bead_px(g, y, il, ir, 0.8, m["grain_roughness_px"])
            te.append((time.process_time() - t) / n)
    a, b, e = statistics.median(ts[None]), statistics.median(ts["auto"]), statistics.median(te)
    print(f"default: {1 / a:.1f} frames/s ({a * 1e3:.1f} ms/frame); bead_px='auto': {1 / b:.1f} frames/s "
          f"({b * 1e3:.1f} ms/frame, +{(b - a) * 1e3:.1f} ms); estimate_bead_px alone {e * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
