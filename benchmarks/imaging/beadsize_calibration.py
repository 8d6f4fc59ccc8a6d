"""Calibration of the bead-size estimate (`bead_px_est`, ftlab.imaging.beadsize) on renders with known d.

The renders: the DEM-settled pile of tests/data/camera (400 grains of 1 mm in
an 8 mm tube) seen by the virtual camera (`render_run`) from azimuths 10, 30,
..., 170 degrees (the pile turned about the tube's axis, as
`bedtop_calibration.py` does; azimuth 0, the view `rough_tops.py`,
`beadsize_accuracy.py` and the tests measure, is left out), beads 6, 11, 16,
23 and 34 px across, blur 0.3, 0.75, 1.25 and 1.75 px, noise 1.5 %, one
frame each. For each, the band's spectrum (`band_spectrum`, the blur that
`track_tube` reads at the wall edge divided out) sampled at u = k d on the
template's grid, a straight line in log u taken off (`template_samples`);
TEMPLATE is their mean, the line taken off again, unit norm. The script
then prints the estimate on the same renders (in-sample; the held-out view
is `beadsize_accuracy.py`'s).

It writes ftlab/imaging/_beadsize_table.py. Command (about a minute):

    NUMBA_NUM_THREADS=1 nice -n 15 python benchmarks/imaging/beadsize_calibration.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bedtop_calibration import render_grid  # noqa: E402

from ftlab.imaging import _beadsize_table as T  # noqa: E402
from ftlab.imaging import beadsize as BS  # noqa: E402
from ftlab.imaging.interfaces import measure_interfaces  # noqa: E402
from ftlab.imaging.io import decode  # noqa: E402
from ftlab.imaging.tube import detect_tube, track_tube  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
AZIMUTHS = tuple(float(a) for a in range(10, 180, 20))
BEADS = (6, 11, 16, 23, 34)
BLURS = (0.3, 0.75, 1.25, 1.75)


def band(img):
    """(grey frame, bed top row, inner edges, blur read at the wall, roughness) of one frame."""
    g = decode(img)[0]
    geo = detect_tube(g)
    geo_t, info = track_tube(g, geo)
    m = measure_interfaces(g, geo_t, blur_px=info["blur_px"])
    y = m["grain_row_px"]
    return g, y, float(geo_t.col("inner_left", y)), float(geo_t.col("inner_right", y)), info["blur_px"], \
        m["grain_roughness_px"]


def main(argv=None):
    rows, samples = [], []
    for az, px, blur, img, _ in render_grid(AZIMUTHS, BEADS, BLURS):
        g, y, il, ir, b, rough = band(img)
        r0 = int(np.floor(y)) + 1
        k, logs, _ = BS.band_spectrum(g[r0:min(g.shape[0] - 2, r0 + BS.BAND_ROWS),
                                     int(np.ceil(il)) + 3:int(np.floor(ir)) - 2], b)
        samples.append(BS.template_samples(k, logs, px))
        rows.append(dict(azimuth_deg=az, bead_px=px, blur_px=blur, g=g, y=y, il=il, ir=ir, b=b, rough=rough))
        print(az, px, blur, file=sys.stderr, flush=True)
    t = BS._PERP @ np.mean(samples, axis=0)
    t = t / np.linalg.norm(t)
    src = ['"""Template of the bed texture\'s spectrum for the bead-size estimate, written by',
           'benchmarks/imaging/beadsize_calibration.py (do not edit; rerun it: see its docstring)."""',
           f"U_MIN = {T.U_MIN!r}", f"U_MAX = {T.U_MAX!r}",
           "TEMPLATE = (  # detrended log k^2 S(k) at u = k d, log-spaced from U_MIN to U_MAX, unit norm",
           *[f"    {', '.join(f'{v:.4f}' for v in t[i:i + 8])}," for i in range(0, t.size, 8)], ")", ""]
    (REPO / "ftlab" / "imaging" / "_beadsize_table.py").write_text("\n".join(src))
    T.TEMPLATE = tuple(t)
    out = []
    for r in rows:
        e = BS.estimate_bead_px(r["g"], r["y"], r["il"], r["ir"], r["b"], r["rough"])
        out.append(dict(azimuth_deg=r["azimuth_deg"], bead_px=r["bead_px"], blur_px=r["blur_px"],
                        ratio=e["bead_px_est"] / r["bead_px"], match=e["bead_px_match"], flag=e["bead_px_flag"]))
    o = pd.DataFrame(out)
    print("in-sample bead_px_est / bead px: by bead size (mean, sd, min, max), unsure share")
    print(o.groupby("bead_px").agg(mean=("ratio", "mean"), sd=("ratio", "std"), lo=("ratio", "min"),
                                   hi=("ratio", "max"), unsure=("flag", lambda f: (f != "").mean())).round(3))


if __name__ == "__main__":
    main()
