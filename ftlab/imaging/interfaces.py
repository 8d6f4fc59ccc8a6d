"""Locating the bed top and the meniscus in one frame, with quality flags.

Both interfaces are edges crossed by each image column, found as the peak
of the vertical intensity derivative (a Gaussian-blurred step has its
steepest slope exactly on the edge, whatever its contrast, the local
illumination or a slow gradient of it):

* bed top (``grain_row_px``): in each column strictly inside the inner wall
  edges (minus ``wall_margin_px``), the *first* darkening edge met coming
  down from the clear water, i.e. the outer rim of the topmost bead; the
  mean over the columns, after rejecting columns whose edge was not found
  or lies implausibly far from the others; ``grain_roughness_px`` is the
  standard deviation over the columns;
* meniscus (``water_row_px``): in the columns within
  ``axis_halfwidth_frac`` of the inner radius around the axis, the first
  brightening edge met coming *up* from the water, i.e. the lower edge of
  the dark meniscus band, which is the water surface; a robust quadratic fit
  of that curve against the column, evaluated on the axis, gives the apex;
  ``water_contact_*_px`` are the upper edge of the band next to each wall.

Coarse positions come from two row profiles over the central columns: the
mean intensity (the meniscus is a dark band) and the mean absolute
horizontal difference (the bead bed is the only textured region). Every
threshold is relative to contrasts and noise measured in the same frame.
Rows count from the top edge, pixel centres at integers.

Flags (``*_flag``, ``*_ok`` False) say the value is wrong: occluded,
ambiguous, cloudy ice, too few columns, low contrast, clipped. Notes
(``*_note``) say the frame was hard (texture in the water, a missing cue,
noise) while the value stands; the per-frame errors ``*_err_px``, propagated
from the noise and its correlation measured in the frame, carry it.

Stages (one function each, in data-flow order): :func:`_profiles` (coarse
row profiles), :func:`_bed_coarse`, :func:`_meniscus_coarse`,
:func:`_bed_fine`, :func:`_meniscus_fine`, :func:`_contact_lines`,
:func:`_clarity`, :func:`_saturation`.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ftlab.imaging.tube import TubeGeometry

SUBPIXEL = {"parabola": 0, "gauss": 1, "centroid": 2}


@dataclass(frozen=True)
class DetectOptions:
    """Settings of the interface detector (px unless stated)."""

    smooth_px: float = 1.0  #: Gaussian sigma applied before differentiating
    col_step: int = 1  #: use every n-th column (speed against noise averaging)
    subpixel: str = "gauss"  #: 'gauss', 'parabola' or 'centroid'
    wall_margin_px: float = 3.0  #: columns excluded next to each inner wall edge
    axis_halfwidth_frac: float = 0.3  #: meniscus columns: |x - axis| < frac * inner radius
    edge_frac: float = 0.04  #: edge threshold as a fraction of the interface contrast
    noise_k: float = 5.0  #: ... and at least this many noise sigmas
    err_max_px: float = 0.15  #: note 'noisy' when the standard error exceeds this (the value is kept)
    err_scale: float = 1.0  #: factor on the propagated standard errors (calibrated on renders, docs/imaging.md)
    grain_floor_col_px: float = 0.03  #: per-column error of the sub-pixel estimator on a noiseless edge (renders)
    water_floor_px: float = 0.008  #: apex error floor: near the axis every column has the same sub-pixel phase
    grain_phase_k: float = 1.0 / 12.0  #: a column's row variance per (bed slope, px/px)^2 once the camera has moved sideways
    grain_phase_ramp_px: float = 0.1  #: ... in full from this tracked sideways shift (px) on; (shift / this)^2 of it below
    grain_yphase_k: float = 0.034  #: a column's row variance per (bed slope, px/px)^2 from the bed's own sub-pixel row phase
    max_clutter_frac: float = 0.05  #: flag 'cluttered' when more columns than this have an edge in the water just above the bed
    occluded_frac: float = 0.25  #: flag 'occluded' when more columns than this find an edge far above the bed
    min_cols_frac: float = 0.6  #: flag when fewer columns than this found the edge
    min_contrast: float = 0.12  #: flag when contrast / water level is below this
    cloudy_ratio: float = 0.75  #: flag ice when water level / air level is below this
    max_saturated_frac: float = 0.02  #: flag an interface when more of its band than this sits at the frame's top value (clipped)
    max_edge_sigma_px: float = 4.0  #: flag an edge blurred wider than this
    silhouette_frac: float = 1.0 / 3.0  #: a column's silhouette top: darker than the water by this share of the bed contrast
    join_frac: float = 0.15  #: ... and the bed's silhouette joins pixels darker than the water by this share (a lone small grain)
    roi_rows: tuple[int, int] | None = None  #: restrict the search to these rows
    bead_px: float | str | None = None  #: bead diameter (px), or 'auto' (estimated per frame, ftlab.imaging.beadsize); when given, ``grain_top_px`` (ftlab.imaging.bedtop) is reported

    def __post_init__(self):
        from ftlab.errors import InputError

        if self.subpixel not in SUBPIXEL:
            raise InputError(f"subpixel={self.subpixel!r}: expected one of {', '.join(SUBPIXEL)}")
        if self.col_step < 1:
            raise InputError(f"col_step={self.col_step}: expected >= 1")
        if not (math.isfinite(self.grain_phase_k) and self.grain_phase_k >= 0):
            raise InputError(f"grain_phase_k={self.grain_phase_k}: expected a finite value >= 0")
        if not (math.isfinite(self.grain_yphase_k) and self.grain_yphase_k >= 0):
            raise InputError(f"grain_yphase_k={self.grain_yphase_k}: expected a finite value >= 0")
        if not (math.isfinite(self.grain_phase_ramp_px) and self.grain_phase_ramp_px > 0):
            raise InputError(f"grain_phase_ramp_px={self.grain_phase_ramp_px}: expected a shift in px > 0")
        if isinstance(self.bead_px, str):
            if self.bead_px != "auto":
                raise InputError(f"bead_px={self.bead_px!r}: expected a bead diameter in px > 0 or 'auto'")
        elif self.bead_px is not None and not (math.isfinite(self.bead_px) and self.bead_px > 0):
            raise InputError(f"bead_px={self.bead_px}: expected a bead diameter in px > 0 or 'auto'")
        if self.roi_rows is not None and not (len(self.roi_rows) == 2 and 0 <= self.roi_rows[0] < self.roi_rows[1]):
            raise InputError(f"roi_rows={tuple(self.roi_rows)}: expected (top, bottom) rows with 0 <= top < bottom")


NAN = float("nan")


def _smooth1(v, n=5):
    """Running mean over n samples, edges repeated."""
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(np.asarray(v, np.float64), n, mode="nearest")


def _deriv(img, r0, r1, c0, c1, smooth, sign, across=True):
    """Vertical derivative (sign=+1: brighter downwards) of a median-filtered,
    smoothed ROI img[r0:r1, c0:c1] (with a 4-px apron that is cut off);
    ``across=False``: both filters along the columns only (3x1 median, 1-D
    Gaussian), so that no column borrows its neighbours' edges."""
    import cv2

    H, W = img.shape
    a0, a1 = max(r0 - 4, 0), min(r1 + 4, H)
    b0, b1 = max(c0 - 4, 0), min(c1 + 4, W)
    roi = np.ascontiguousarray(img[a0:a1, b0:b1])
    if not across:
        from scipy.ndimage import gaussian_filter1d

        a, b, c = roi[:-2], roi[1:-1], roi[2:]  # a 3x1 median (hot pixels), min/max form
        roi = roi.copy()
        roi[1:-1] = np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))
        if smooth > 0:
            roi = gaussian_filter1d(roi, smooth, axis=0, mode="nearest", truncate=4.0)
        d = np.zeros_like(roi)
        d[1:-1] = 0.5 * (roi[2:] - roi[:-2]) * sign
        return d[r0 - a0:r1 - a0, c0 - b0:c1 - b0], roi[r0 - a0:r1 - a0, c0 - b0:c1 - b0]
    roi = cv2.medianBlur(roi, 3)  # hot pixels
    if smooth > 0:
        roi = cv2.GaussianBlur(roi, (0, 0), smooth)
    d = np.zeros_like(roi)
    d[1:-1] = 0.5 * (roi[2:] - roi[:-2]) * sign
    return d[r0 - a0:r1 - a0, c0 - b0:c1 - b0], roi[r0 - a0:r1 - a0, c0 - b0:c1 - b0]


def _run(resp, start, stop, step, tau, method):
    from ftlab.imaging import _kernels as K

    m = resp.shape[1]
    rows, curv, width, peak = (np.empty(m) for _ in range(4))
    K.first_edges(np.ascontiguousarray(resp, dtype=np.float64), int(start), int(stop), int(step), float(tau),
                  int(method), rows, curv, width, peak)
    # a peak cut by the window (no curvature) is not an edge we can locate
    bad = ~(curv < 0)
    rows[bad] = np.nan
    return rows, curv, width, peak


def measure_interfaces(img: np.ndarray, geom: TubeGeometry, opts: DetectOptions = DetectOptions(),
                       blur_px: float | None = None, camera_dx_px: float | None = None) -> dict:
    """Measure ``grain_row_px`` and ``water_row_px`` in one grey frame.

    Parameters
    ----------
    img : ndarray (H, W), float32
        Grey frame (any scale; rows grow downwards).
    geom : TubeGeometry
        From :func:`ftlab.imaging.tube.detect_tube` or ``manual_tube`` (or
        :func:`ftlab.imaging.tube.track_tube` for this frame).
    opts : DetectOptions
    blur_px : float, optional
        The frame's optical blur (px; :func:`ftlab.imaging.tube.track_tube`
        measures it at the wall edge), for ``grain_top_px``.
    camera_dx_px : float, optional
        How far the frame has moved sideways from the series' reference (px;
        ``tube_shift_px`` of :func:`ftlab.imaging.tube.track_tube`). A moved
        camera samples the bed's columns at another sub-pixel phase in x, and
        where the bed's top is steep that moves the kept-column mean from frame
        to frame: ``grain_err_px`` gets that term (``grain_phase_k`` times the
        bed's squared column-to-column steps, over the columns squared), in
        full from ``grain_phase_ramp_px`` on, (shift / it)^2 of it below. None
        or 0: a still camera (the phase, the same in every frame, gives an
        offset, not a scatter).

    Returns
    -------
    dict
        ``grain_row_px``, ``grain_roughness_px``, ``grain_err_px``,
        ``grain_cols_frac``, ``grain_contrast``, ``grain_ok``, ``grain_flag``,
        ``grain_note``, ``water_row_px``, ``water_err_px``, ``water_curvature``,
        ``water_contact_left_px``, ``water_contact_right_px``, ``water_contrast``,
        ``water_ok``, ``water_flag``, ``water_note``, ``axis_col_px``,
        ``grain_top_px`` (with ``opts.bead_px``: the bed top over the whole
        inner width, wall columns included, edge bias removed; see
        :mod:`ftlab.imaging.bedtop`; NaN without it), ``grain_top_flag``
        (why ``grain_top_px`` is NaN although a bead size was given:
        ``smooth_top``, a top smoother than the rough 3-D tops its table
        is for; ``no_bed_interface``; with ``bead_px='auto'``
        ``bead_px_unsure``, the estimate below is unsure; else empty);
        with ``bead_px='auto'`` also ``bead_px_est``, ``bead_px_match``,
        ``bead_px_flag`` (:func:`ftlab.imaging.beadsize.estimate_bead_px`;
        NaN / empty otherwise). A flagged
        interface (the value cannot be trusted) keeps its estimate where one
        exists (NaN where none) with ``*_ok`` False and the reasons,
        ';'-separated, in ``*_flag``; ``*_note`` says what made the frame hard
        without making the value wrong (its error bar says how much).
    """
    img = np.asarray(img, dtype=np.float32)
    out = dict(grain_row_px=NAN, grain_roughness_px=NAN, grain_err_px=NAN, grain_cols_frac=0.0,
               grain_contrast=NAN, water_row_px=NAN, water_err_px=NAN, water_curvature=NAN,
               water_contact_left_px=NAN, water_contact_right_px=NAN, water_contrast=NAN, axis_col_px=NAN,
               grain_top_px=NAN, grain_top_flag="", bead_px_est=NAN, bead_px_match=NAN, bead_px_snr=NAN,
               bead_px_flag="")
    g = _Marks()
    w = _Marks()
    pr = _profiles(img, geom, opts)
    bed = _bed_coarse(pr, g)
    men = _meniscus_coarse(img, geom, pr, bed, out)
    bed_in = copy.copy(bed)  # _bed_fine narrows bed.y_clean; grain_top_px's read starts from the same state
    _bed_fine(img, geom, opts, pr, bed, men, out, g, dx_px=camera_dx_px)
    tau = _meniscus_fine(img, geom, opts, pr, bed, men, out, w)
    if men.a_c is not None:
        _contact_lines(img, geom, opts, pr, men, tau, out)
    _clarity(pr, bed, men, opts, g)
    _saturation(img, pr, opts, out, g, w)
    if out.pop("_cols", None) is not None and opts.bead_px is not None:
        _grain_top(img, geom, opts, pr, bed_in, men, blur_px, out)
    for key, m in (("grain", g), ("water", w)):
        flags = list(dict.fromkeys(m.flags))
        out[f"{key}_ok"] = not flags
        out[f"{key}_flag"] = ";".join(flags)
        out[f"{key}_note"] = ";".join(dict.fromkeys(m.notes))
    return out


def _grain_top(img, geom, opts, pr, bed, men, blur_px, out):
    """``grain_top_px``: the bed top over the whole inner width (:mod:`ftlab.imaging.bedtop`), from a
    second read of the bed's edges in every inner column, its filters along the columns only."""
    from dataclasses import replace

    from ftlab.imaging import bedtop as B

    d = opts.bead_px
    if d == "auto":
        from ftlab.imaging.beadsize import estimate_bead_px

        y = out["grain_row_px"]
        out.update(estimate_bead_px(img, y, float(geom.col("inner_left", y)), float(geom.col("inner_right", y)),
                                    blur_px, out["grain_roughness_px"]))
        if out["bead_px_flag"]:
            out["grain_top_flag"] = "bead_px_unsure"  # no size to correct with: no grain_top_px
            return
        d = out["bead_px_est"]
    if not out["grain_roughness_px"] / d >= B.T.MIN_ROUGHNESS_D:
        out["grain_top_flag"] = "smooth_top"  # not a rough 3-D bed's top: the table does not apply
        return
    read = dict(out)
    read.pop("_cols", None)
    _bed_fine(img, geom, replace(opts, wall_margin_px=0.0), pr, bed, men, read, _Marks(), across=False)
    if read.get("_cols") is None:
        out["grain_top_flag"] = "no_bed_interface"
        return
    y = out["grain_row_px"]
    il, ir = float(geom.col("inner_left", y)), float(geom.col("inner_right", y))
    out["grain_top_px"] = B.whole_width_mean(il, ir, *read["_cols"]) - B.top_bias(d, blur_px)


def _phase_var(x, r, opts, dx_px) -> float:
    """The kept-column mean's variance from the columns' sub-pixel phase in x, once the camera has moved
    sideways by ``dx_px`` from the reference: as if each column's place were uncertain by a uniform
    +-1/2 px (variance 1/12) times the bed's local slope (its step to the next column), independently;
    ``grain_phase_k`` = 1/12 is the mean over noiseless renders swept through a pixel of shift (3 beds x
    3 blurs x 2 scales; the single beds' values 0.02-0.19: a few steep flanks of the top beads carry it).
    In full once the frame has moved ``grain_phase_ramp_px`` (0.1 px, some 30 times the tracked shift's own
    sd on a still camera's renders): a drifting camera's frames each carry their own phase, and the
    series' mean, the offset, is over all of them; (shift / ramp)^2 of it below, so tracking noise on a
    still camera adds next to nothing. Plus, always, ``grain_yphase_k`` times the same slope sum: the bed's
    own sub-pixel row phase, new in every frame as the bed moves up or down between frames
    (benchmarks/imaging/yphase_calibration.py: 0.034 gives a pooled z spread of 1 over 8 beds x 4 blurs)."""
    if r.size < 2:
        return 0.0
    adj = np.diff(x) == opts.col_step
    d = np.diff(r)[adj] / opts.col_step
    s2 = float(d @ d) / r.size ** 2
    if dx_px is None or not math.isfinite(dx_px) or dx_px == 0.0:
        w = 0.0
    else:
        w = min((float(dx_px) / opts.grain_phase_ramp_px) ** 2, 1.0)
    return (w * opts.grain_phase_k + opts.grain_yphase_k) * s2


@dataclass
class _Marks:
    """Reasons collected for one interface: flags (the value is wrong) and notes
    (the frame is hard; the error bar carries it)."""

    flags: list = field(default_factory=list)
    notes: list = field(default_factory=list)


@dataclass
class _Profiles:
    """Row profiles over the central columns of the search rows ``ytop:ybot``."""

    ytop: int
    ybot: int
    c0: int
    c1: int
    win: float
    P: np.ndarray  # mean intensity per row
    Ps: np.ndarray  # ... smoothed
    Ss: np.ndarray  # texture (mean |horizontal difference|) per row, smoothed
    nb: int  # rows at the bottom taken as 'inside the bed'
    s_bed: float
    s_clear: float


@dataclass
class _Bed:
    g_c: int | None  # coarse bed top (row within the search rows)
    y_clean: int | None  # last clear-water row above it
    g_p: int | None  # the darkness cue's bed top
    p_top: float
    walk_capped: bool = False  # the texture went on above the bed top as far as the coarse walk looks


@dataclass
class _Men:
    a_c: int | None  # coarse water surface (row within the search rows)
    air: float  # air level above the meniscus


def _profiles(img, geom, opts) -> _Profiles:
    import cv2

    H, W = img.shape
    ytop, ybot = (0, H) if opts.roi_rows is None else (max(0, int(opts.roi_rows[0])), min(H, int(opts.roi_rows[1])))
    if ytop >= ybot:
        from ftlab.errors import InputError

        raise InputError(f"roi_rows={tuple(opts.roi_rows)}: outside the frame (rows 0 to {H - 1})")
    ym = 0.5 * (ytop + ybot)
    il, ir = float(geom.col("inner_left", ym)), float(geom.col("inner_right", ym))
    win = ir - il
    c0, c1 = int(math.ceil(il + 0.1 * win)), int(math.floor(ir - 0.1 * win))
    sub = img[ytop:ybot]
    P = sub[:, c0:c1:2].mean(axis=1)
    # texture: horizontal differences of a median-then-box smoothed copy; the
    # median removes hot pixels and most JPEG ringing, the box averages noise
    # (on an 8-bit copy scaled to the frame's top value: the 3x3 median is several times faster there)
    top = float(sub[:, c0:c1].max()) + 1e-12
    u8 = cv2.convertScaleAbs(np.ascontiguousarray(sub[:, c0:c1]), alpha=255.0 / top)
    blk = cv2.blur(cv2.medianBlur(u8, 3), (3, 3)).astype(np.float32) * np.float32(top / 255.0)
    S = np.abs(blk[:, 4::2] - blk[:, :-4:2]).mean(axis=1)
    Ps, Ss = _smooth1(P), _smooth1(S)
    nb = max(4, Ps.size // 20)
    return _Profiles(ytop, ybot, c0, c1, win, P, Ps, Ss, nb, float(np.median(Ss[-nb:])),
                     float(np.percentile(Ss, 10)))


# ---------------- bed: coarse --------------------------------------------------
def _texture_top(pr: _Profiles):
    """Bed top from the texture profile (the bed is the only textured region):
    (half-texture row, last clear row above it, whether the walk up to that
    clear row was cut short)."""
    Ss, n = pr.Ss, pr.Ss.size
    if not pr.s_bed > 1.5 * pr.s_clear + 0.002 * float(np.max(pr.Ps)):
        return None, None, False
    low = Ss < pr.s_clear + 0.5 * (pr.s_bed - pr.s_clear)
    g_c = None
    for y in range(n - 1, 3, -1):
        if low[y] and low[y - 1] and low[y - 2] and low[y - 3]:
            g_c = y + 1
            break
    if g_c is None or g_c >= n - 2:
        return None, None, False
    th15 = pr.s_clear + 0.15 * (pr.s_bed - pr.s_clear)
    y_clean = g_c
    lim_walk = max(g_c - int(0.08 * n) - 4, 0)
    while y_clean > lim_walk and Ss[y_clean] >= th15:
        y_clean -= 1
    # texture goes on far above the bed top: in the water, or the bed's own top grains (_bed_fine tells)
    return g_c, y_clean, bool(y_clean == lim_walk and Ss[y_clean] >= th15)


def _darkness_top(pr: _Profiles):
    """Bed top from the mean-intensity profile (the bed is darker than the water)."""
    Ps, n = pr.Ps, pr.Ps.size
    p_bed, p_top = float(np.median(Ps[-pr.nb:])), float(np.max(Ps))
    if not p_top - p_bed > 0.1 * p_top:
        return None
    thr = p_bed + 0.35 * (p_top - p_bed)
    for y in range(n - 1, 3, -1):
        if Ps[y] > thr and Ps[y - 1] > thr and Ps[y - 2] > thr:
            return y + 1 if y + 1 < n - 2 else None
    return None


def _bed_coarse(pr: _Profiles, g: _Marks) -> _Bed:
    g_c, y_clean, capped = _texture_top(pr)
    g_p = _darkness_top(pr)
    n = pr.Ps.size
    tol = max(10, 0.03 * n)
    if g_c is None and g_p is not None:
        g.notes.append("no_bed_texture")
    elif g_c is not None and g_p is None:
        g.flags.append("ambiguous_bed")  # texture without the darker bed: a textured band, not the bed
    elif g_c is not None and abs(g_c - g_p) > tol:
        # texture and darkness disagree (noise, haze, a textured band): the darkness cue, an average over
        # most of the width, is the robust one; the fine search and the clarity checks judge the result
        g.notes.append("cues_disagree")
        g_c = None
    if g_c is None and g_p is not None:
        # carry on from the darkness cue so the meniscus search stays above the bed
        g_c = y_clean = g_p
        p_bed = float(np.median(pr.Ps[-pr.nb:]))
        p_w = p_bed + 0.85 * (float(np.median(pr.Ps[max(g_p - int(0.1 * n), 0):max(g_p - 3, 1)])) - p_bed)
        while y_clean > 0 and pr.Ps[y_clean] < p_w:
            y_clean -= 1
    return _Bed(g_c, y_clean, g_p, float(np.max(pr.Ps)), capped)


# ---------------- meniscus: coarse ---------------------------------------------
def _meniscus_coarse(img, geom, pr: _Profiles, bed: _Bed, out) -> _Men:
    """The dark meniscus band in the mean profile of the columns near the axis."""
    sub = img[pr.ytop:pr.ybot]
    ym = 0.5 * (pr.ytop + pr.ybot)
    ax_mid = float(geom.axis(ym))
    acols = np.arange(int(ax_mid - 0.1 * pr.win), int(ax_mid + 0.1 * pr.win) + 1)
    n = pr.Ps.size
    lim = (bed.y_clean - 6) if bed.y_clean is not None else n
    if lim <= 12:
        return _Men(None, NAN)
    Pa = _smooth1(sub[:lim, acols].mean(axis=1))
    w_lvl = float(np.median(Pa[int(0.8 * lim):])) if bed.y_clean is not None else float(np.percentile(Pa, 80))
    y_min = int(np.argmin(Pa))
    p_min = float(Pa[y_min])
    c_w = w_lvl - p_min
    out["water_contrast"] = c_w / max(w_lvl, 1e-9)
    if not c_w > 0.08 * w_lvl:
        return _Men(None, NAN)
    y = y_min
    while y < lim - 1 and Pa[y] < p_min + 0.5 * c_w:
        y += 1
    air = float(np.percentile(Pa[:y_min], 90)) if y_min > 5 else NAN
    return _Men(y if y < lim - 3 else None, air)


# ---------------- bed: fine ------------------------------------------------------
def _noise_stats(resp):
    """Noise of an edge-response patch holding no edge: robust sigma, the
    correlation of samples 2 rows apart, and the integrated autocorrelation
    along a row (how many neighbouring columns share one noise value)."""
    if resp.shape[0] < 2 or resp.shape[1] < 8:
        return 1e-12, 0.0, 1.0
    sd = 1.4826 * float(np.median(np.abs(resp))) + 1e-12
    r = np.clip(resp, -5 * sd, 5 * sd).astype(np.float64)
    r = r - r.mean()
    v = float(np.mean(r * r)) + 1e-30
    rho_v2 = float(np.mean(r[2:] * r[:-2]) / v) if r.shape[0] > 2 else 0.0
    tau = 1.0
    for k in range(1, min(16, r.shape[1] // 4)):
        rho = float(np.mean(r[:, k:] * r[:, :-k]) / v)
        if rho < 0.05:
            break
        tau += 2.0 * rho
    return sd, min(max(rho_v2, -0.9), 0.95), tau


def _water_level(sm, rows):
    """Water level per column from the clear rows ``rows`` of the smoothed
    window: the 75th percentile over the rows (a grain standing into them in a
    few rows does not move it), then a running median over a quarter of the
    width (a grain covering a column's rows does not either; the light varies
    slowly across the tube)."""
    from scipy.ndimage import median_filter

    W = np.percentile(sm[rows], 75, axis=0)
    k = max(3, (W.size // 4) | 1)
    return median_filter(W, size=k, mode="nearest")


def _silhouette_tops(sm, W, contrast, noise_sd, frac=1.0 / 3.0, join_frac=0.15, reach=3):
    """Per column, the first row of the bed's silhouette in the window ``sm``.

    A pixel belongs to a silhouette when it is darker than the column's water
    level by ``join_frac`` of the bed's contrast (and by 5 noise sigmas); the
    bed is the silhouette connected (8-neighbours) to the window's bottom
    rows, which lie inside the bed. A grain standing high above its
    neighbours is part of it (it rests on them: in projection it touches
    them); a bubble, a droplet or a speck in the water is not. The bed's
    contrast is that of many grains seen one behind another: a lone small
    grain standing on the bed, blurred, can stay lighter than a third of it,
    so the joining level is low. A column's top is where it first reaches
    ``frac`` of the contrast within ``reach`` rows below its first bed pixel
    (the level the window around the edge is placed on), else that first
    pixel (a grain that never gets darker).

    Returns ``tops`` (the top of each column, NaN where there is none),
    ``run_tops`` (the top of the bed's run that reaches up from the
    window's bottom, once the bed's holes are filled: water enclosed by grains,
    a bead's bright centre, a gap you see through between grains; a thin
    object that only touches the bed, a crack or a fibre, leaves water open to
    the clear water above between it and the bed), ``firsts`` (each
    column's first bed pixel, where the clear water ends) and ``deep`` (its
    first bed pixel at the ``frac`` level, wherever it lies)."""
    import cv2

    cap = W - 5.0 * noise_sd
    thr = np.minimum(W * (1.0 - frac * contrast), cap)
    thr_j = np.minimum(W * (1.0 - min(join_frac, frac) * contrast), cap)
    mask = (sm < thr_j[None, :]).astype(np.uint8)
    n_lab, lab = cv2.connectedComponents(mask, connectivity=8)
    pick = np.zeros(n_lab, bool)
    pick[lab[-3:].ravel()] = True  # the components in the bottom rows (label 0: the background)
    pick[0] = False
    bed = pick[lab]
    has = bed.any(axis=0)
    first = np.argmax(bed, axis=0)
    strong = sm < thr[None, :]
    cols, n = np.arange(sm.shape[1]), sm.shape[0]
    off = np.zeros(sm.shape[1], np.int64)
    for k in range(reach, -1, -1):  # the nearest strong row within `reach` rows below the first bed row
        off = np.where(strong[np.minimum(first + k, n - 1), cols], k, off)
    tops = np.where(has, np.minimum(first + off, n - 1), np.nan).astype(np.float64)
    n_w, wl = cv2.connectedComponents((~bed).astype(np.uint8), connectivity=4)
    open_w = np.zeros(n_w, bool)
    open_w[wl[0]] = True  # water components reaching the window's top row
    open_w[0] = False
    filled = ~open_w[wl]
    # from the bottom up, the first row that is open water: the run above it reaches the bottom
    rev = ~filled[::-1]
    open_any = rev.any(axis=0)
    run_tops = np.where(open_any, filled.shape[0] - np.argmax(rev, axis=0), 0).astype(np.float64)
    run_tops[~has] = np.nan
    bs = bed & strong
    deep = np.where(bs.any(axis=0), np.argmax(bs, axis=0), np.nan).astype(np.float64)
    return tops, run_tops, np.where(has, first, np.nan).astype(np.float64), deep


def _bed_fine(img, geom, opts, pr: _Profiles, bed: _Bed, men: _Men, out, g: _Marks, across=True, dx_px=None):
    """Per column, the top of the bed's silhouette: the darkening edge where
    the column enters the silhouette connected to the bed (see
    :func:`_silhouette_tops`), located as the first strong peak of the
    darkening derivative around that row."""
    from ftlab.imaging import _kernels as K

    if bed.g_c is None:
        g.flags.append("no_bed_interface")
        return
    H = img.shape[0]
    ytop, P = pr.ytop, pr.P
    g_abs, yc_abs = bed.g_c + ytop, bed.y_clean + ytop
    # the window starts in the clear water above the bed and never reaches into the meniscus band
    top_lim = max(men.a_c + ytop + 4 if men.a_c is not None else ytop + 1, ytop + 1)
    r1 = min(g_abs + max(4 * (g_abs - yc_abs), int(0.06 * H)) + 12, pr.ybot - 1)
    xl = float(geom.col("inner_left", g_abs)) + opts.wall_margin_px
    xr = float(geom.col("inner_right", g_abs)) - opts.wall_margin_px
    x0, x1 = int(math.floor(xl)) + 1, int(math.ceil(xr))
    w_lvl = float(np.median(P[max(bed.y_clean - 12, 0):max(bed.y_clean - 2, 1)]))
    b_lvl = float(np.median(P[-pr.nb:]))
    contrast = (w_lvl - b_lvl) / max(w_lvl, 1e-9)
    out["grain_contrast"] = contrast
    # rows of the edge's rise above and below the silhouette's first row (the third-contrast level lies
    # within a pixel of the edge on a step; the blur and the smoothing spread the edge's peak below it)
    s_tot = math.hypot(opts.smooth_px, 1.5)
    a_up, b_dn = 3, 3 + int(math.ceil(2.0 * s_tot))
    clear_need = 12 + a_up  # clear rows wanted above the highest grain (noise, clutter, water level)
    r0 = max(yc_abs - max(8, g_abs - yc_abs) - 12, top_lim)
    for _ in range(3):
        resp, sm = _deriv(img, r0, r1, x0, x1, opts.smooth_px, -1.0, across)
        resp, sm = resp[:, ::opts.col_step], sm[:, ::opts.col_step]
        n_w = max(min(yc_abs - 2 - r0, 24), 3)  # rows above the coarse cues' clear-water row
        W = _water_level(sm, slice(0, n_w))
        nsd = 1.4826 * float(np.median(np.abs(sm[:n_w] - W[None, :]))) + 1e-12
        tops, run_tops, firsts, deep = _silhouette_tops(sm, W, max(contrast, 0.0), nsd, opts.silhouette_frac, opts.join_frac)
        env = float(np.nanmin(firsts)) if np.isfinite(firsts).any() else float("nan")
        if not (np.isfinite(env) and env < clear_need and r0 > top_lim):
            break
        r0 = max(top_lim, r0 - int(clear_need - env) - 16)  # a grain stands higher: open the window upwards
    if not np.isfinite(env):
        g.flags.append("no_bed_interface")
        if bed.walk_capped:
            g.notes.append("textured_water")
        return
    env_i = int(env)
    if env_i < 2:
        # the bed's silhouette reaches the top of the window: no clear water between the bed and the meniscus
        g.flags.append("no_clear_water")
    # clear water just above the highest grain: noise statistics, water level, clutter
    c_lo, c_hi = max(env_i - a_up - 12, 0), max(env_i - a_up, 0)
    if c_hi - c_lo >= 3:
        W = _water_level(sm, slice(c_lo, c_hi))
        nsd = 1.4826 * float(np.median(np.abs(sm[c_lo:c_hi] - W[None, :]))) + 1e-12
        tops, run_tops, firsts, deep = _silhouette_tops(sm, W, max(contrast, 0.0), nsd, opts.silhouette_frac, opts.join_frac)
    noise = resp[c_lo:c_hi]
    sd, rho_v2, tau_h = _noise_stats(noise) if noise.shape[0] > 1 else (1e-12, 0.0, 1.0)
    tau = max(opts.edge_frac * (w_lvl - b_lvl), opts.noise_k * sd)
    # clutter in the clear water above the bed (specks, frost, droplets, a band): the share of columns with an
    # edge there says how often such an edge also sits on the bed's top, where no test can tell it apart
    clutter = float((noise > tau).any(axis=0).mean()) if noise.shape[0] > 1 else NAN
    out["grain_clutter_frac"] = clutter
    if clutter > opts.max_clutter_frac:
        g.flags.append("cluttered")
    if clutter > opts.occluded_frac:
        g.flags.append("occluded")  # something in front of the bed over much of the width
    if float(np.median(W)) / max(bed.p_top, 1e-12) < opts.cloudy_ratio:
        g.flags.append("cloudy_ice")  # the water (or ice) just above the bed against the brightest rows (air)
    bed.y_clean = min(bed.y_clean, r0 + c_hi - ytop)  # for the clarity checks: above the highest grain
    if bed.walk_capped:
        # the coarse texture went on above the bed's half-texture row: texture in the water, unless it was the
        # bed's own top grains (then the rows above the highest grain are clear)
        ss = pr.Ss[max(r0 + c_lo - ytop, 0):max(r0 + c_hi - ytop, 1)]
        if not ss.size or float(np.max(ss)) >= pr.s_clear + 0.15 * (pr.s_bed - pr.s_clear):
            g.notes.append("textured_water")
    # a column whose top stands far above the others (4 MAD + 2 px) and is not joined to the bed below it by
    # silhouette (a crack, a fibre, a bubble touching the bed) is read where the bed's run from below begins
    fin = np.isfinite(tops)
    early_cols = np.zeros(tops.shape, bool)
    if fin.sum() >= 3:
        med = float(np.median(tops[fin]))
        mad = 1.4826 * float(np.median(np.abs(tops[fin] - med)))
        with np.errstate(invalid="ignore"):
            early_cols = fin & (med - tops > 4.0 * mad + 2.0) & (run_tops > tops + 1.0)
        tops = np.where(early_cols, run_tops, tops)
    early = float(early_cols.mean()) if early_cols.size else 0.0
    if early > opts.occluded_frac:
        g.flags.append("occluded")  # edges well above the bed in many columns: something in front of it
    elif early > 0.05:
        g.notes.append("textured_water")
    m = resp.shape[1]
    lo = np.where(np.isfinite(tops), np.nan_to_num(tops) - a_up, -1).astype(np.int64)
    hi = np.where(np.isfinite(tops), np.nan_to_num(tops) + b_dn + 1, -1).astype(np.int64)
    rows, curv, width, peak = (np.empty(m) for _ in range(4))
    K.window_edges(np.ascontiguousarray(resp, dtype=np.float64), lo, hi, float(tau), 0.5, SUBPIXEL[opts.subpixel],
                   rows, curv, width, peak)
    rows[~(curv < 0)] = np.nan  # a peak cut by the window (no curvature) is not an edge we can locate
    # a column whose first bed pixel was only at the joining level (a lone faint grain, or a notch the blur of
    # its neighbours darkens) and no edge around it: the edge where the column reaches the silhouette level
    redo = ~np.isfinite(rows) & np.isfinite(tops) & np.isfinite(deep) & (deep > tops) & ~early_cols
    if redo.any():
        lo2 = np.where(redo, np.nan_to_num(deep) - a_up, -1).astype(np.int64)
        hi2 = np.where(redo, np.nan_to_num(deep) + b_dn + 1, -1).astype(np.int64)
        r2, c2, w2, p2 = (np.empty(m) for _ in range(4))
        K.window_edges(np.ascontiguousarray(resp, dtype=np.float64), lo2, hi2, float(tau), 0.5,
                       SUBPIXEL[opts.subpixel], r2, c2, w2, p2)
        use = redo & (c2 < 0) & np.isfinite(r2)
        rows, curv, width, peak = (np.where(use, b, a) for a, b in ((rows, r2), (curv, c2), (width, w2), (peak, p2)))
    ok = np.isfinite(rows)
    frac = float(ok.mean()) if ok.size else 0.0
    out["grain_cols_frac"] = frac
    if ok.sum() < 3:
        g.flags.append("no_bed_interface")
    else:
        r = rows[ok] + r0
        out["grain_row_px"] = float(r.mean())
        out["_cols"] = (x0 + opts.col_step * np.flatnonzero(ok), r)  # for grain_top_px (popped by the caller)
        out["grain_roughness_px"] = float(r.std())
        # 3-point peak offset 0.5 (a - d) / curv: its noise is sd sqrt(2 (1 - rho_2)) / (2 |curv|) per column;
        # the mean over the kept columns has n / tau_h independent samples (tau_h: the noise's correlation)
        sig_loc = sd * math.sqrt(2.0 * (1.0 - rho_v2)) / (2.0 * np.maximum(np.abs(curv[ok]), 1e-12))
        n_eff = max(ok.sum() / tau_h, 1.0)
        var = (np.mean(sig_loc ** 2) + opts.grain_floor_col_px ** 2) / n_eff
        # the inner width's ends fall between pixels: a column entering or leaving the mean (drift, roll)
        # moves it by (its row - the mean) / n; the outermost kept columns say how far (a rough bed: far)
        ends = np.concatenate([r[:3], r[-3:]]) - r.mean()
        var += 0.5 * float(np.mean(ends ** 2)) / r.size ** 2
        var += _phase_var(out["_cols"][0], r, opts, dx_px)
        out["grain_err_px"] = float(opts.err_scale * np.sqrt(var))
        wmed = float(np.nanmedian(width[ok])) if np.isfinite(width[ok]).any() else NAN
        if wmed > opts.max_edge_sigma_px:
            g.flags.append("blurred")
        # the edge found must be the top of the bed: a few rows below each column's edge the frame is as dark as
        # the bed, not back to the water's level (a dark band in front of the bed: debris, a crack, a bubble row)
        cols = np.flatnonzero(ok)
        k = np.rint(rows[cols]).astype(np.int64)[:, None] + 4 + np.arange(8)[None, :]  # rows 4-11 below the edge
        inside = k < sm.shape[0]
        vals = np.where(inside, sm[np.minimum(k, sm.shape[0] - 1), cols[:, None]], 0.0)
        cnt = inside.sum(axis=1)
        has_seg = cnt > 0
        seg_mean = vals.sum(axis=1)[has_seg] / cnt[has_seg]
        Wc = W[cols[has_seg]]
        below = (seg_mean - b_lvl * Wc / max(w_lvl, 1e-9)) / np.maximum(Wc * contrast, 1e-9)
        if below.size and float(np.median(below)) > 0.75:
            g.flags.append("occluded")
    if frac < opts.min_cols_frac and "no_bed_interface" not in g.flags:
        g.flags.append("few_columns")
    if contrast < opts.min_contrast:
        g.flags.append("low_contrast")
    if np.isfinite(out["grain_err_px"]) and out["grain_err_px"] > opts.err_max_px:
        g.notes.append("noisy")


# ---------------- meniscus: fine -------------------------------------------------
def _quadratic_apex(xs, y, ok):
    """Robust quadratic fit y = c0 + c1 x + c2 x^2 (iterative 4-MAD rejection):
    coefficients, covariance (from the residuals and their correlation along
    x) and the kept mask; None if fewer than 5 points."""
    keep = ok.copy()
    coef = None
    for _ in range(4):
        X = np.stack([np.ones(keep.sum()), xs[keep], xs[keep] ** 2], axis=1)
        coef, *_ = np.linalg.lstsq(X, y[keep], rcond=None)
        res = y - (coef[0] + coef[1] * xs + coef[2] * xs ** 2)
        s = 1.4826 * np.median(np.abs(res[keep])) + 0.02
        new = ok & (np.abs(res) < 4 * s + 0.5)
        if new.sum() < 5 or np.array_equal(new, keep):
            break
        keep = new
    X = np.stack([np.ones(keep.sum()), xs[keep], xs[keep] ** 2], axis=1)
    res = y[keep] - X @ coef
    dof = max(keep.sum() - 3, 1)
    s2 = float(res @ res) / dof
    # neighbouring columns share noise (blur, smoothing, JPEG blocks): integrated autocorrelation of the residuals
    tau = 1.0
    v = float(res @ res) / max(res.size, 1) + 1e-30
    for k in range(1, min(20, res.size // 4)):
        rho = float(res[k:] @ res[:-k]) / (res.size - k) / v
        if rho < 0.05:
            break
        tau += 2.0 * rho
    cov = s2 * tau * np.linalg.inv(X.T @ X)
    return coef, cov, keep


def _meniscus_fine(img, geom, opts, pr: _Profiles, bed: _Bed, men: _Men, out, w: _Marks) -> float:
    """Per column near the axis, the first brightening edge coming up from the
    water (the surface); a robust quadratic through them, read on the axis."""
    if men.a_c is None:
        w.flags.append("no_meniscus")
        return NAN
    ytop = pr.ytop
    a_abs = men.a_c + ytop
    ax = float(geom.axis(a_abs))
    out["axis_col_px"] = ax
    rin = 0.5 * (float(geom.col("inner_right", a_abs)) - float(geom.col("inner_left", a_abs)))
    half = opts.axis_halfwidth_frac * rin
    x0, x1 = int(math.ceil(ax - half)), int(math.floor(ax + half)) + 1
    dwin = int(0.06 * 2 * rin + 8)
    r_lo = max(a_abs - dwin, ytop + 1)
    r_hi = min(a_abs + 12, (bed.y_clean + ytop - 3) if bed.y_clean is not None else pr.ybot - 1)
    resp, _ = _deriv(img, r_lo, r_hi, x0, x1, opts.smooth_px, +1.0)
    resp = resp[:, ::opts.col_step]
    xs = np.arange(x0, x1)[::opts.col_step] - ax
    nbot = min(5, resp.shape[0] // 4)
    sd = 1.4826 * float(np.median(np.abs(resp[-nbot:]))) + 1e-12 if nbot >= 2 else 1e-12
    cw = float(out["water_contrast"]) * w_lvl_guess(pr.P, bed.y_clean)
    tau = max(opts.edge_frac * cw, opts.noise_k * sd)
    rows, curv, width, peak = _run(resp, resp.shape[0] - 1, -1, -1, tau, SUBPIXEL[opts.subpixel])
    ok = np.isfinite(rows)
    frac = float(ok.mean())
    if ok.sum() >= 5:
        coef, cov, keep = _quadratic_apex(xs, rows + r_lo, ok)
        out["water_row_px"] = float(coef[0])
        out["water_err_px"] = float(opts.err_scale * math.sqrt(cov[0, 0] + opts.water_floor_px ** 2))
        out["water_curvature"] = float(coef[2])
        frac = float(keep.mean())
        if coef[2] > 3 * math.sqrt(cov[2, 2]) and coef[2] * half ** 2 > 1.0:
            w.flags.append("not_concave")
    else:
        w.flags.append("no_meniscus")
    if frac < opts.min_cols_frac and "no_meniscus" not in w.flags:
        w.flags.append("few_columns")
    if np.isfinite(out["water_err_px"]) and out["water_err_px"] > opts.err_max_px:
        w.notes.append("noisy")
    if out["water_contrast"] < opts.min_contrast:
        w.flags.append("low_contrast")
    return tau


def _contact_lines(img, geom, opts, pr: _Profiles, men: _Men, tau, out):
    """Upper edge of the meniscus band next to each wall."""
    a_abs = men.a_c + pr.ytop
    rin = 0.5 * (float(geom.col("inner_right", a_abs)) - float(geom.col("inner_left", a_abs)))
    top = max(int(a_abs - 1.2 * rin), pr.ytop + 1)
    if a_abs - top <= 6:
        return
    for side, sgn in (("left", +1), ("right", -1)):
        e = float(geom.col("inner_" + side, a_abs)) + sgn * (opts.wall_margin_px + 1)
        e2 = e + sgn * 0.08 * 2 * rin
        c_a, c_b = int(min(e, e2)), int(max(e, e2)) + 1
        resp, _ = _deriv(img, top, a_abs, c_a, c_b, opts.smooth_px, -1.0)
        rows, *_ = _run(resp, 0, resp.shape[0], 1, tau, SUBPIXEL[opts.subpixel])
        if np.isfinite(rows).mean() >= 0.3:
            out[f"water_contact_{side}_px"] = float(np.nanmedian(rows) + top)


# ---------------- ice / clarity checks ---------------------------------------------
def _clarity(pr: _Profiles, bed: _Bed, men: _Men, opts, g: _Marks):
    """See below; also: texture in the water *and* disagreeing cues leave no
    trustworthy bed top (dense frost or debris): ``ambiguous_bed``."""
    _clarity_levels(pr, bed, men, opts, g)
    if "cues_disagree" in g.notes and "textured_water" in g.notes:
        g.flags.append("ambiguous_bed")


def _clarity_levels(pr: _Profiles, bed: _Bed, men: _Men, opts, g: _Marks):
    """Between the meniscus and the bed: dim water is cloudy ice (its
    scattering moves the edge: a flag); texture there (bubbles, cracks,
    droplets) is a note, as the bed search judges its own columns."""
    if men.a_c is None or bed.y_clean is None or bed.y_clean - men.a_c <= 16:
        return
    wr = slice(men.a_c + 6, bed.y_clean - 6)
    if np.isfinite(men.air) and men.air > 0:
        if float(np.median(pr.P[wr])) / men.air < opts.cloudy_ratio:
            g.flags.append("cloudy_ice")
    if float(np.percentile(pr.Ss[wr], 90)) > pr.s_clear + 0.3 * (pr.s_bed - pr.s_clear):
        g.notes.append("textured_water")


# ---------------- saturation: clipped pixels carry no edge position -----------------
def _saturation(img, pr: _Profiles, opts, out, g: _Marks, w: _Marks):
    H = img.shape[0]
    top_val = float(img.max())
    for key, marks in (("grain_row_px", g), ("water_row_px", w)):
        r = out[key]
        if np.isfinite(r):
            band = img[max(int(r) - 8, 0):min(int(r) + 9, H), pr.c0:pr.c1]
            # hot pixels are single saturated pixels, not a clipped band: count what survives a 3x3 median
            if band.size and float((band >= top_val * (1 - 1e-6)).mean()) > opts.max_saturated_frac:
                import cv2

                med = cv2.medianBlur(np.ascontiguousarray(band), 3)
                if float((med >= top_val * (1 - 1e-6)).mean()) > opts.max_saturated_frac:
                    marks.flags.append("saturated")


def w_lvl_guess(P, y_clean):
    """Water level from the central-columns row profile, just above the bed."""
    if y_clean is None:
        return float(np.percentile(P, 80))
    return float(np.median(P[max(y_clean - 12, 0):max(y_clean - 2, 1)]))
