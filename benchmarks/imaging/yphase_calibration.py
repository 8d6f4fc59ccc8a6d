"""Calibration of ``grain_yphase_k``: the bed error that follows the bed's own sub-pixel row phase.

A bed that moves up or down by a fraction of a pixel between frames (every
freeze-thaw series does: the bed compacts) puts each column's top edge at a
new sub-pixel phase. On flat stretches of the top that changes nothing; on
the steep flanks of the top beads (adjacent columns' tops a pixel or more
apart) the detector's edge in a column can move by up to a pixel, or step to
the neighbouring bead's flank. That error is not noise: it is there on a
noiseless frame (swept through a pixel of bed shift, the column-mean moves by
0.002-0.012 px on these beds), so the noise-propagated ``grain_err_px``
misses it, by up to 2x on the beds with the most steep flanks.

Its variance on the column mean is modelled as ``grain_yphase_k`` times the
sum over adjacent kept columns of their row step squared, over n^2 (the form
of the sideways-drift term, ``grain_phase_k``; the detector's own columns,
no truth needed). This script renders 8 beds (seeds 4, 31-37) x defocus
0.55 / 0.8 / 1.0 / 1.35 px at 1280x1024, 0.037 mm/px (beads 13.5 px),
noise 1.5 %, 16 frames each at random bed shifts of 0-6 px, measures each
frame's error against the renderer's truth, and chooses k so that the
z-scores (error - the bed's mean error) / grain_err_px pooled over all the
frames have a spread of 1. It prints the pooled spread per blur for k = 0 and
the chosen k, and writes yphase_calibration.csv beside itself.

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/yphase_calibration.py   # about 2 minutes
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from ftlab.imaging import interfaces as IF
from ftlab.imaging import synth
from ftlab.imaging.io import decode
from ftlab.imaging.tube import detect_tube, track_tube

SEEDS = (4, 31, 32, 33, 34, 35, 36, 37)
BLURS = (0.55, 0.8, 1.0, 1.35)


def _slope_sum(x, r, col_step):
    adj = np.diff(x) == col_step
    d = np.diff(r)[adj] / col_step
    return float(d @ d) / r.size ** 2


def measure(n=16):
    cap = {}
    orig = IF._saturation

    def keep_cols(img, pr, opts, out, g, w):  # the kept columns, before measure_interfaces drops them
        cap["cols"] = out.get("_cols")
        return orig(img, pr, opts, out, g, w)

    opts = IF.DetectOptions(grain_yphase_k=0.0)
    rows = []
    IF._saturation = keep_cols
    try:
        for blur in BLURS:
            for seed in SEEDS:
                cfg = synth.SceneConfig(image_size=(1280, 1024), mm_per_px=0.037, noise=0.015, blur_px=blur)
                scene = synth.make_scene(cfg, seed=seed, max_rise_px=8)
                rng, walk = np.random.default_rng(seed + 1), np.random.default_rng(seed + 2)
                ref = None
                for k in range(n):
                    img, tr = synth.render_frame(scene, walk.uniform(0, 6), walk.uniform(0, 4), rng=rng)
                    g = decode(img)[0]
                    ref = ref or detect_tube(g)
                    geom, info = track_tube(g, ref)
                    m = IF.measure_interfaces(g, geom, opts, camera_dx_px=info["tube_shift_px"])
                    x, r = cap["cols"]
                    rows.append(dict(blur_px=blur, seed=seed, frame=k, err_px=m["grain_row_px"] - tr["grain_row_px"],
                                     grain_err0_px=m["grain_err_px"], slope_sum=_slope_sum(x, r, opts.col_step)))
                print(f"blur {blur} seed {seed}: done", file=sys.stderr, flush=True)
    finally:
        IF._saturation = orig
    return pd.DataFrame(rows)


def z_spread(df, k):
    dev = df["err_px"] - df.groupby(["blur_px", "seed"])["err_px"].transform("mean")
    z = dev / np.sqrt(df["grain_err0_px"] ** 2 + k * df["slope_sum"])
    # per (blur, seed): 16 frames give 15 degrees of freedom about their own mean
    return float(np.sqrt((z ** 2).sum() / (len(df) - df.groupby(["blur_px", "seed"]).ngroups)))


def main():
    df = measure()
    k = brentq(lambda kk: z_spread(df, kk) - 1.0, 0.0, 1.0) if z_spread(df, 0.0) > 1.0 else 0.0
    df.to_csv(Path(__file__).with_suffix(".csv"), index=False, float_format="%.6g")
    print(f"grain_yphase_k = {k:.4f} (pooled z spread 1 over {len(df)} frames; k = 0: {z_spread(df, 0.0):.2f})")
    print("| defocus px | z spread, k = 0 | z spread, k chosen | per-bed z spread, k chosen (min-max) |")
    print("|---|---|---|---|")
    for blur, sub in df.groupby("blur_px"):
        per = [z_spread(s, k) for _, s in sub.groupby("seed")]
        print(f"| {blur} | {z_spread(sub, 0.0):.2f} | {z_spread(sub, k):.2f} | {min(per):.2f}-{max(per):.2f} |")


if __name__ == "__main__":
    main()
