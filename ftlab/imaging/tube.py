"""Finding the tube in a frame: outer and inner wall edges, axis, tilt, scale.

Each wall edge is located in horizontal bands of rows as a peak of the
row-median of the horizontal intensity gradient (the outermost strong one
for the outer edges, the innermost for the inner edges) (the median rejects the bead
texture, whose gradients have random sign, and keeps the walls, whose edges
run through every row), refined to sub-pixel by a parabola, and fitted with
a straight line x = x0 + slope * (y - yc) across the bands. The axis is the
mid-line of the two outer edges (outer edges are seen undistorted, inner
edges are magnified by the tube's refraction); the tilt is the mean slope.

Calibration: ``mm_per_px`` directly, or ``tube_outer_mm / outer width`` (the
width measured perpendicular to the axis). See ``docs/imaging.md`` for why
the vertical scale on the axis differs slightly from this horizontal one.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ftlab.errors import InputError


@dataclass(frozen=True)
class TubeGeometry:
    """Tube edges as lines x = x0 + slope * (y - yc), in image px.

    ``slope`` is shared by all edges (the tube is straight); ``yc`` is the
    image's middle row.
    """

    outer_left: float
    outer_right: float
    inner_left: float
    inner_right: float
    slope: float
    yc: float
    edge_strength: float = float("nan")  # outer-edge contrast / noise

    def col(self, which: str, y) -> np.ndarray:
        return getattr(self, which) + self.slope * (np.asarray(y, float) - self.yc)

    def axis(self, y) -> np.ndarray:
        return 0.5 * (self.col("outer_left", y) + self.col("outer_right", y))

    @property
    def tilt_deg(self) -> float:
        return math.degrees(math.atan(self.slope))

    @property
    def outer_width_px(self) -> float:
        return (self.outer_right - self.outer_left) * math.cos(math.atan(self.slope))

    def as_dict(self) -> dict:
        return asdict(self)


def _band_profiles(img: np.ndarray, n_bands: int):
    import cv2

    H, W = img.shape
    sm = cv2.GaussianBlur(img, (0, 0), 1.2)
    gx = np.zeros_like(sm)
    gx[:, 1:-1] = 0.5 * (sm[:, 2:] - sm[:, :-2])
    edges = np.linspace(0, H, n_bands + 1).astype(int)
    prof = np.stack([np.median(gx[a:b:2], axis=0) for a, b in zip(edges[:-1], edges[1:])])
    centres = 0.5 * (edges[:-1] + edges[1:] - 1)
    return prof, centres, gx


def _subpix_peak(p: np.ndarray, i: int) -> float:
    if 0 < i < p.size - 1:
        a, b, c = p[i - 1], p[i], p[i + 1]
        den = a - 2 * b + c
        if den != 0:
            return i + float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return float(i)


def _first_peak(q: np.ndarray, lo: int, hi: int, step: int, frac: float = 0.5) -> int:
    """Index of the first local maximum of q[lo:hi], scanning from ``lo``
    (step +1) or from ``hi - 1`` (step -1), among values above ``frac`` times
    the largest one."""
    seg = q[lo:hi]
    thr = frac * float(seg.max())
    idx = np.flatnonzero(seg > thr)
    if idx.size == 0:  # no edge of this sign at all (seg.max() <= 0): the least negative; the band fits judge it
        return lo + int(np.argmax(seg))
    i = lo + int(idx[0] if step > 0 else idx[-1])
    while lo <= i + step < hi and q[i + step] >= q[i]:
        i += step
    return i


def detect_tube(img: np.ndarray, *, n_bands: int = 16, name: str = "frame") -> TubeGeometry:
    """Find the tube walls in one grey frame (float, any scale).

    Parameters
    ----------
    img : ndarray (H, W)
        Grey frame; rows grow downwards.
    n_bands : int
        Horizontal bands of rows in which each edge is located.
    name : str
        Used in error messages.

    Returns
    -------
    TubeGeometry

    Raises
    ------
    InputError
        No pair of consistent vertical wall edges ("no tube in view").
    """
    H, W = img.shape
    prof, yb, gx = _band_profiles(img.astype(np.float32), n_bands)
    # noise of the gradient, from the median absolute deviation over the frame
    noise = 1.4826 * float(np.median(np.abs(gx[::4, ::4]))) + 1e-9
    level = float(np.percentile(img, 95)) + 1e-9
    half = W // 2
    ol, orr, il, ir, strength = [], [], [], [], []
    for k in range(n_bands):
        p = prof[k]
        # outer edges: the outermost strong edge of each half (a wall can hold
        # further, even stronger, internal edges; the silhouette is the outermost)
        i_l = _first_peak(-p, 0, half, +1)
        i_r = _first_peak(p, half, W, -1)
        s = min(-p[i_l], p[i_r])
        ol.append(_subpix_peak(-p, i_l))
        orr.append(_subpix_peak(p, i_r))
        width = i_r - i_l
        # inner edges: the innermost strong opposite-sign edge of each wall zone
        a0, a1 = i_l + 2, i_l + max(int(0.3 * width), 4)
        b0, b1 = i_r - max(int(0.3 * width), 4), i_r - 1
        j_l = _first_peak(p, a0, a1, -1) if a1 > a0 + 2 else i_l
        j_r = _first_peak(-p, b0, b1, +1) if b1 > b0 + 2 else i_r
        il.append(_subpix_peak(p, j_l))
        ir.append(_subpix_peak(-p, j_r))
        strength.append(s)
    ol, orr, il, ir, strength = map(np.asarray, (ol, orr, il, ir, strength))
    good = strength > max(8.0 * noise / math.sqrt(max(H / n_bands / 2, 1)), 0.03 * level)
    if good.sum() < max(3, n_bands // 3):
        raise InputError(f"{name}: no tube in view (no pair of dark vertical wall edges found; "
                         "give --inner-cols/--axis-col to set the tube by hand)")
    yc = (H - 1) / 2.0
    # common slope from all four edges, robust to a few bad bands
    ys = yb[good] - yc
    cols = [ol[good], orr[good], il[good], ir[good]]
    slope = 0.0
    keep = np.ones(ys.size, bool)
    for _ in range(3):
        num = sum(np.sum((ys[keep] - ys[keep].mean()) * (c[keep] - c[keep].mean())) for c in cols[:2])
        den = 2 * np.sum((ys[keep] - ys[keep].mean()) ** 2) + 1e-12
        slope = num / den
        res = np.concatenate([c - slope * ys - np.median(c[keep] - slope * ys[keep]) for c in cols[:2]])
        res = np.abs(res).reshape(2, -1).max(axis=0)
        keep = res < max(1.5, 3 * 1.4826 * np.median(res))
        if keep.sum() < 3:
            keep[:] = True
            break
    x0 = [float(np.median(c[keep] - slope * ys[keep])) for c in cols]
    width = x0[1] - x0[0]
    if width < 0.15 * W or not (x0[0] < x0[2] < x0[3] < x0[1]):
        raise InputError(f"{name}: no tube in view (edges found at columns {x0[0]:.0f} and {x0[1]:.0f} "
                         "do not bound a tube; give --inner-cols/--axis-col to set it by hand)")
    if abs(math.degrees(math.atan(slope))) > 3.0:
        raise InputError(f"{name}: the tube looks tilted by {math.degrees(math.atan(slope)):.1f} deg; "
                         "straighten the camera (tilts under 1 deg are handled)")
    return TubeGeometry(x0[0], x0[1], x0[2], x0[3], float(slope), yc, float(np.median(strength[good]) / noise))


def manual_tube(width: int, height: int, inner_cols: tuple[float, float], axis_col: float | None = None,
                outer_cols: tuple[float, float] | None = None) -> TubeGeometry:
    """Tube geometry from options (no tilt): inner columns, optional axis and outer edges."""
    a, b = map(float, inner_cols)
    if not (0 <= a < b <= width - 1):
        raise InputError(f"--inner-cols {a:g} {b:g}: expected 0 <= left < right <= {width - 1}")
    ax = 0.5 * (a + b) if axis_col is None else float(axis_col)
    if not a < ax < b:
        raise InputError(f"--axis-col {ax:g}: expected between the inner columns {a:g} and {b:g}")
    if outer_cols is None:
        ol, orr = 2 * ax - b - 0.0, 2 * ax - a
        ol, orr = min(a, ol), max(b, orr)
    else:
        ol, orr = map(float, outer_cols)
    # keep the axis where it was asked for: outer edges symmetric about it
    half = max(ax - ol, orr - ax)
    return TubeGeometry(ax - half, ax + half, a, b, 0.0, (height - 1) / 2.0)


def calibration(geom: TubeGeometry, mm_per_px: float | None, tube_outer_mm: float | None) -> tuple[float, str]:
    """Resolve the horizontal scale (mm/px) and say where it came from."""
    if mm_per_px is not None:
        if not mm_per_px > 0:
            raise InputError(f"--mm-per-px {mm_per_px}: expected a positive scale")
        return float(mm_per_px), "given"
    if tube_outer_mm is not None:
        if not tube_outer_mm > 0:
            raise InputError(f"--tube-outer-mm {tube_outer_mm}: expected a positive diameter")
        return float(tube_outer_mm) / geom.outer_width_px, f"tube outer diameter {tube_outer_mm:g} mm"
    raise InputError("calibration missing: give --mm-per-px V or --tube-outer-mm D (the tube's outer diameter)")


#: Smoothing (px) applied before the horizontal gradient when tracking the walls.
TRACK_SMOOTH_PX = 1.2
_TRACK_KERNEL = np.exp(-0.5 * (np.arange(-4, 5) / TRACK_SMOOTH_PX) ** 2).astype(np.float32)
_TRACK_KERNEL /= _TRACK_KERNEL.sum()
_X1 = np.arange(-2.0, 3.0)
_X2 = _X1 ** 2 - 2.0


def _edge_peak(q: np.ndarray, lo: int, hi: int) -> tuple[float, float]:
    """Sub-pixel position and Gaussian sigma of the largest peak of q[lo:hi]:
    a least-squares parabola through the logarithms of the five samples
    around it (NaN sigma when they are not all positive)."""
    lo, hi = max(lo, 2), min(hi, q.size - 2)
    if hi - lo < 3:
        return float("nan"), float("nan")
    i = lo + int(np.argmax(q[lo:hi]))
    v = q[i - 2:i + 3].astype(np.float64)
    if not (v[2] > v[1] and v[2] >= v[3]):
        return float("nan"), float("nan")
    if np.all(v > 0):
        lv = np.log(v)
        # least squares on x = -2..2 with the orthogonal polynomials x and x^2 - 2
        c1 = float(lv @ _X1) / 10.0
        c2 = float(lv @ _X2) / 14.0
        if c2 < 0:
            return i + float(np.clip(-c1 / (2 * c2), -0.5, 0.5)), math.sqrt(-1.0 / (2 * c2))
    return _subpix_peak(q, i), float("nan")


def track_tube(img: np.ndarray, ref: TubeGeometry, *, n_bands: int = 8,
               search_px: float = 6.0) -> tuple[TubeGeometry, dict]:
    """Re-locate the tube in one frame near a reference geometry (camera drift, roll).

    The two outer wall edges (the silhouette, undistorted by refraction) are
    found in ``n_bands`` bands of rows as the peak of the row-median
    horizontal gradient within ``search_px`` of the reference lines, and
    fitted with two lines of one common slope. The inner edges move with
    their wall. The edge's Gaussian width gives the frame's blur: a blurred
    step seen through the tracking filter has sigma^2 = blur^2 + 1.2^2 (the
    smoothing) + f (1 - f) (the pixel's area and the one-pixel difference,
    f the edge's place in its pixel; 1/6 on average over f), after the tail
    of the wall's next, lighter step inwards is fitted and taken off (a
    narrow dark band at the silhouette); see :func:`_blur_from_profiles`.

    Parameters
    ----------
    img : ndarray (H, W)
        Grey frame.
    ref : TubeGeometry
        The series' geometry (from :func:`detect_tube`).
    n_bands, search_px : int, float
        Bands of rows; how far (px) an edge may have moved from ``ref``.

    Returns
    -------
    geom : TubeGeometry
        This frame's geometry; ``ref`` itself when fewer than 3 bands found
        both edges consistently.
    info : dict
        ``tube_tracked`` (bool), ``tube_shift_px`` (axis shift from ``ref`` at
        the middle row, px, + right), ``tube_tilt_deg`` (the tube's angle in
        this frame), ``blur_px`` (Gaussian sigma of the optics, px; NaN if the
        edge is too sharp or too noisy to tell).
    """
    import cv2

    H, W = img.shape
    yc = ref.yc
    edges = np.linspace(0, H, n_bands + 1).astype(int)
    yb = 0.5 * (edges[:-1] + edges[1:] - 1)
    pos = {}
    prof = []  # each band's edge profile: (side, the row-median difference, the peak in it, the edge's column)
    for side, sign in (("outer_left", -1.0), ("outer_right", 1.0)):
        xr = ref.col(side, yb)
        a = max(int(math.floor(xr.min() - search_px)) - 4, 0)
        b = min(int(math.ceil(xr.max() + search_px)) + 5, W)
        if b - a < 8:
            return ref, dict(tube_tracked=False, tube_shift_px=0.0, tube_tilt_deg=ref.tilt_deg, blur_px=NAN_T)
        # every 2nd row, smoothed along the row only (the band's row-median does the vertical averaging)
        strip = np.ascontiguousarray(img[::2, a:b], dtype=np.float32)
        strip = cv2.sepFilter2D(strip, -1, _TRACK_KERNEL, np.ones(1, np.float32), borderType=cv2.BORDER_REPLICATE)
        gx = np.zeros_like(strip)
        gx[:, 1:] = (strip[:, 1:] - strip[:, :-1]) * sign  # at x - 1/2: one-pixel box, the least non-Gaussian
        xs = np.full(n_bands, np.nan)
        for k in range(n_bands):
            q = np.median(gx[edges[k] // 2:(edges[k + 1] + 1) // 2], axis=0)
            c = xr[k] - a
            x, s = _edge_peak(q, int(math.floor(c - search_px)), int(math.ceil(c + search_px)) + 1)
            xs[k] = x + a - 0.5
            if np.isfinite(x):
                prof.append((side, q, x, xs[k]))
        pos[side] = xs
    ok = np.isfinite(pos["outer_left"]) & np.isfinite(pos["outer_right"])
    if ok.sum() < 3:
        return ref, dict(tube_tracked=False, tube_shift_px=0.0, tube_tilt_deg=ref.tilt_deg, blur_px=NAN_T)
    ys = yb - yc
    keep = ok.copy()
    for _ in range(2):
        L, R, y = pos["outer_left"][keep], pos["outer_right"][keep], ys[keep]
        dy = y - y.mean()
        slope = float((dy @ (L - L.mean()) + dy @ (R - R.mean())) / (2 * (dy @ dy) + 1e-12))
        res = np.maximum(np.abs(pos["outer_left"] - L.mean() - slope * (ys - y.mean())),
                         np.abs(pos["outer_right"] - R.mean() - slope * (ys - y.mean())))
        new = ok & (res < max(1.0, 3 * 1.4826 * float(np.median(res[keep]))))
        if new.sum() < 3 or np.array_equal(new, keep):
            break
        keep = new
    l0 = float(np.mean(pos["outer_left"][keep] - slope * ys[keep]))
    r0 = float(np.mean(pos["outer_right"][keep] - slope * ys[keep]))
    if abs(math.degrees(math.atan(slope)) - ref.tilt_deg) > 0.5 or abs(0.5 * (l0 + r0) - 0.5 * (ref.outer_left + ref.outer_right)) > search_px:
        return ref, dict(tube_tracked=False, tube_shift_px=0.0, tube_tilt_deg=ref.tilt_deg, blur_px=NAN_T)
    dl, dr = l0 - ref.outer_left, r0 - ref.outer_right
    geom = TubeGeometry(l0, r0, ref.inner_left + dl, ref.inner_right + dr, slope, yc, ref.edge_strength)
    blur = _blur_from_profiles(prof, 0.5 * (ref.inner_left - ref.outer_left + ref.outer_right - ref.inner_right),
                               abs(slope) * float((edges[1:] - edges[:-1]).mean()))
    return geom, dict(tube_tracked=True, tube_shift_px=0.5 * (dl + dr), tube_tilt_deg=geom.tilt_deg, blur_px=blur)


NAN_T = float("nan")
_TRACK_VAR = float((_TRACK_KERNEL * np.arange(-4, 5) ** 2).sum())  # the sampled kernel's variance (px^2)


_LAGS = np.arange(0.5, 12.01, 0.5)  # the wall's outer dark band widths tried (px); Gauss-Newton refines
_WIDTHS = np.arange(0.8, 4.01, 0.1)  # the edge widths tried (sigma, px)


def _two_edges(t, q, m) -> np.ndarray:
    """The wall's second (inner, lighter) step in an outer-edge profile q(t) peaking near ``m``:
    q(t) = A g(t - m) - B g(t - m - L), g a Gaussian of sigma S, B >= 0, least squares in A and B for
    every S of ``_WIDTHS`` and L of ``_LAGS`` (a grid: a few thousand 2x2 solves), the best kept.
    Returns B g(t - m - L) at t (zeros where no second step helps: a plain wall)."""
    S = _WIDTHS[:, None, None]
    g1 = np.exp(-0.5 * ((t[None, None, :] - m) / S) ** 2)  # (nS, 1, n)
    g2 = np.exp(-0.5 * ((t[None, None, :] - m - _LAGS[None, :, None]) / S) ** 2)  # (nS, nL, n)
    a11 = (g1 * g1).sum(-1)
    a12 = -(g1 * g2).sum(-1)
    a22 = (g2 * g2).sum(-1)
    b1, b2 = (g1 * q).sum(-1), -(g2 * q).sum(-1)
    det = a11 * a22 - a12 * a12
    with np.errstate(divide="ignore", invalid="ignore"):
        A = (a22 * b1 - a12 * b2) / det
        B = (a11 * b2 - a12 * b1) / det
        res = ((A[..., None] * g1 - B[..., None] * g2 - q) ** 2).sum(-1)
    res[~(np.isfinite(res) & (B > 0) & (A > 0))] = np.inf
    k = np.unravel_index(int(np.argmin(res)), res.shape)
    one = float((((b1[:, 0] / a11[:, 0])[:, None] * g1[:, 0] - q) ** 2).sum(-1).min())  # one edge alone
    if not res[k] < one:
        return np.zeros_like(t)
    # Gauss-Newton on all five from the grid's best (the peak m moves too: the second step's tail shifts
    # it), a step kept only where it lowers the residual (halved up to 5 times)
    lo, hi = np.array([0.0, -np.inf, 0.3, 0.0, 0.5]), np.array([np.inf, np.inf, 6.0, np.inf, 12.0])

    def model(p):
        a, mm, ss, b, L = p
        u1, u2 = (t - mm) / ss, (t - mm - L) / ss
        e1, e2 = np.exp(-0.5 * u1 * u1), np.exp(-0.5 * u2 * u2)
        return a * e1 - b * e2 - q, (e1, e2, u1, u2)

    p = np.array([A[k], m, _WIDTHS[k[0]], B[k], _LAGS[k[1]]])
    r, (e1, e2, u1, u2) = model(p)
    cost = float(r @ r)
    for _ in range(8):
        a, mm, ss, b, L = p
        J = np.stack([e1, (a * e1 * u1 - b * e2 * u2) / ss, (a * e1 * u1 * u1 - b * e2 * u2 * u2) / ss,
                      -e2, -b * e2 * u2 / ss], axis=1)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        for _ in range(6):
            pn = np.clip(p + step, lo, hi)
            rn, aux = model(pn)
            if float(rn @ rn) < cost:
                break
            step = 0.5 * step
        else:
            break
        p, r, (e1, e2, u1, u2), cost = pn, rn, aux, float(rn @ rn)
    a, mm, ss, b, L = p
    return b * np.exp(-0.5 * ((t - mm - L) / ss) ** 2)


def _blur_from_profiles(prof, wall_px, span=0.0) -> float:
    """The optics' Gaussian sigma (px) from the outer wall edges' band profiles (see :func:`track_tube`).

    Each band's profile is read with a 5-point log-parabola around its peak: sigma^2 = blur^2 + the
    tracking kernel's variance + f (1 - f); the median over the bands and sides is taken. f (1 - f)
    is the pixel's area and the one-pixel difference together: a step at a fraction f of a pixel
    (from its left boundary) covers it by f, so the sampled difference of the unblurred step has the
    two samples f and 1 - f, variance f (1 - f) (1/6 on average over f, 0 when the edge lies on a
    pixel boundary, 1/4 at a pixel's centre); f comes from the band's edge position, averaged over
    the ``span`` px a roll moves the edge along the band. On a narrow wall the lighter step at the end
    of its dark outer band lies a few px inwards and its tail narrows the peak: it is fitted on the
    bands' median profile (:func:`_two_edges`) and taken off every band first. ``wall_px``: the
    wall's width, which bounds the window inwards.
    """
    b2 = []
    for side in ("outer_left", "outer_right"):
        ps = [p for p in prof if p[0] == side]
        if len(ps) < 3:
            continue
        # aligned on the first band's peak pixel, each moved by whole pixels only (their sub-pixel offsets
        # from it are the bands' spread; rounding each on its own would split bands whose peak sits between
        # two pixels into two groups half a pixel either side)
        x0 = ps[0][2]
        i0 = [int(round(x0)) + int(round(p[2] - x0)) for p in ps]
        room_l, room_r = min(i0), min(p[1].size - 1 - i for p, i in zip(ps, i0))
        # 6 samples outwards (the clear background), up to 9 inwards but not into the inner 40 % of the wall
        # (its inner edge and whatever lines the bore: another pair of steps the model does not hold)
        n_in = int(np.clip(math.floor(0.6 * wall_px), 3, 9))
        n_l, n_r = (min(room_l, 6), min(room_r, n_in)) if side == "outer_left" else (min(room_l, n_in), min(room_r, 6))
        Q = np.array([p[1][i - n_l:i + n_r + 1] for p, i in zip(ps, i0)], np.float64)
        at = np.array([p[3] for p in ps])
        if side == "outer_right":
            Q, n_l, n_r, at = Q[:, ::-1], n_r, n_l, -at  # inwards is +t on both sides
        t = np.arange(-n_l, n_r + 1, dtype=np.float64)
        # the lighter step's tail, fitted once on the bands' median profile, taken off every band
        q = np.median(Q, axis=0)
        m, _ = _edge_peak(q, n_l - 1, n_l + 2)
        shift = 0.0
        if np.isfinite(m) and q[t >= 3].size and q[t >= 3].min() < -0.05 * q[n_l]:
            Q = Q + _two_edges(t, q, m - n_l)[None, :]  # a lighter step within the window: its tail reaches the peak
            m1, _ = _edge_peak(np.median(Q, axis=0), n_l - 1, n_l + 2)
            shift = m1 - m if np.isfinite(m1) else 0.0  # the tail had pulled the peaks outwards too
        # each band's width from the 5-point log-parabola around its peak (a least-squares Gaussian is
        # biased by the pixel's asymmetric [f, 1 - f]; the log-parabola is not), less its own pixel
        # term; a roll spreads a band's rows over span px of phase, their mean term
        u = np.linspace(-0.5, 0.5, 9) * span
        f = np.mod(at[:, None] + shift + u[None, :] + 0.5, 1.0)
        pix = (f * (1.0 - f)).mean(axis=1)
        for k in range(Q.shape[0]):
            _, s1 = _edge_peak(Q[k], n_l - 1, n_l + 2)
            b2.append(s1 * s1 - pix[k] - _TRACK_VAR)
    b2 = [v for v in b2 if np.isfinite(v)]
    if len(b2) < 3:
        return NAN_T
    v = float(np.median(b2))
    return math.sqrt(v) if v > 0 else 0.0
