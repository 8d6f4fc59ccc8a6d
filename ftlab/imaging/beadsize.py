"""The bead diameter in px, estimated from the bed's texture below its top (``bead_px_est``).

Why the spectrum and not the top profile or the pores: the top profile holds
only the ~8-15 grain caps a tube 8 beads across shows (circle fits to them
scattered by +-40 % on the DEM renders), and the pores between grains are
not a size at all on a 3-D bed (grains overlap in projection). The texture
below the top holds hundreds of grains: each one is the same dark-rimmed,
bright-centred disk, so the band's power spectrum is, up to the arrangement
of the grains (their structure factor, which is broad for grains seen
through several layers), the spectrum of one grain, a fixed shape in k·d
whose dips (the grain's form-factor zeros, at k·d ~ 1.0 and 2.0 for this
look) and peak between them move with 1/d and with nothing else. The
estimate is the d that best lays a template of that shape
(:mod:`ftlab.imaging._beadsize_table`, the mean shape on renders with known
d) over the frame's spectrum:

    c(d) = corr( P⊥ log S(u/d), T(u) ),  u = k·d in [0.4, 2.4],

where S(k) = k² (P(k) − floor) exp(4π² σ² k²) is the radially averaged power
of the band (row and column means taken off, a Hann window, the brightest
0.5 % clipped: hot pixels), its white-noise floor (the median power above
0.42 cycles/px) taken off and the optics' Gaussian blur σ (``blur_px``,
:func:`ftlab.imaging.tube.track_tube`) divided out, and P⊥ takes off a
straight line in log u (the overall slope of the spectrum is the
arrangement's and the lighting's, not the size's). ``bead_px_est`` is the
maximising d (parabolic refinement on a 0.5 % grid from 4.8 to 64 px),
``bead_px_match`` = c at it.

It is unsure (``bead_px_flag``) when the match is weak (c < ``MIN_MATCH``),
when a rival d more than 25 % away matches within ``MIN_MARGIN`` as well
(``ambiguous``: the spectrum's low-k shape can mimic the template at 2.5-5
times the true size), or when the band is too small. Candidates are kept
where the detector's top roughness (``grain_roughness_px``) is 0.08-0.6 bead
diameters (any bed's top: 0.13-0.16 on the renderer's 2-D bed, 0.15-0.39 on
the DEM renders), which removes most of the large-d mimics.

Accuracy and the calibration: docs/imaging.md, "The bead size from the
frame"; the template from `benchmarks/imaging/beadsize_calibration.py`.
"""
from __future__ import annotations

import math

import numpy as np

from ftlab.imaging import _beadsize_table as T

MIN_MATCH = 0.6  #: c below this: 'weak_match'
MIN_MARGIN = 0.1  #: a rival more than RIVAL_FRAC away within this of the best: 'ambiguous'
RIVAL_FRAC = 0.25
MIN_SNR = 4.0  #: the band's power over its noise floor (median over u = k d in SNR_U) below this: 'weak_texture'
SNR_U = (0.5, 1.6)
ROUGH_D = (0.08, 0.6)  #: plausible grain_roughness_px / bead px (any bed's top)
BAND_ROWS = 256  #: rows of the bed read below its top
D_GRID = np.exp(np.arange(math.log(4.8), math.log(64.0), 0.005))
N_FFT = 512
_U = np.exp(np.linspace(math.log(T.U_MIN), math.log(T.U_MAX), len(T.TEMPLATE)))
_A = np.column_stack([np.ones_like(_U), np.log(_U)])
_PERP = np.eye(_U.size) - _A @ np.linalg.pinv(_A)  # takes off a straight line in log u
_Q = np.linalg.qr(_A)[0]  # orthonormal basis of that line's span
_BINS: dict = {}


def _radial_bins(m, n):
    """Radial bins (width 1/n cycles/px) of an (m, n) real FFT; m <= n."""
    if (m, n) not in _BINS:
        k = np.hypot(np.fft.fftfreq(m)[:, None], np.fft.rfftfreq(n)[None, :])
        kb = np.rint(k * n).astype(np.intp)
        kb[kb >= n // 2] = n // 2  # corners: one bin, dropped
        _BINS[(m, n)] = (kb.ravel(), np.maximum(np.bincount(kb.ravel(), minlength=n // 2 + 1), 1))
    return _BINS[(m, n)]


def band_spectrum(band: np.ndarray, blur_px: float | None):
    """k (cycles/px) and log S(k) of a bed band (see the module docstring); rows grow downwards."""
    x = np.asarray(band, np.float64)
    x = np.minimum(x, np.partition(x.ravel(), int(0.995 * (x.size - 1)))[int(0.995 * (x.size - 1))])  # hot pixels
    x = x - x.mean(1, keepdims=True)
    x = x - x.mean(0, keepdims=True)
    h, w = x.shape
    x = x * np.outer(np.hanning(h), np.hanning(w))
    n = N_FFT
    m = BAND_ROWS if h <= BAND_ROWS else n  # the band's rows padded to BAND_ROWS only: half the work
    kb, cnt = _radial_bins(m, n)
    from scipy import fft

    f = fft.rfft2(x.astype(np.float32), (m, n), workers=1)
    p = (np.bincount(kb, (f.real ** 2 + f.imag ** 2).ravel(), minlength=n // 2 + 1) / cnt)[: n // 2]
    k = np.arange(n // 2) / n
    floor = float(np.median(p[int(0.42 * n):]))
    s = blur_px if blur_px is not None and math.isfinite(blur_px) else 0.0
    q = np.maximum(p - floor, 0.05 * floor) * k ** 2 * np.exp(4 * math.pi ** 2 * s ** 2 * k ** 2)
    return k, np.log(np.maximum(q, 1e-300)), p / max(floor, 1e-300)


def template_samples(k, logs, d):
    """log S at u/d on the template's u grid, a straight line in log u taken off, unit norm."""
    r = _PERP @ np.interp(_U / d, k, logs)
    return r / np.linalg.norm(r)


def match_curve(k, logs):
    """c(d) on :data:`D_GRID` (module docstring)."""
    y = np.interp(_U[None, :] / D_GRID[:, None], k, logs)
    # with t = P T (the stored template is rounded), y.t = (P y).T; |P y|^2 = |y|^2 - |Q'y|^2 (sums, no
    # matrix products: a BLAS call per frame costs more than the sums on a busy machine)
    t = np.einsum("uv,v->u", _PERP, np.asarray(T.TEMPLATE))
    q = np.einsum("du,uj->dj", y, _Q)
    n2 = np.einsum("du,du->d", y, y) - np.einsum("dj,dj->d", q, q)
    return np.einsum("du,u->d", y, t) / np.sqrt(np.maximum(n2, 1e-300))


def estimate_bead_px(img: np.ndarray, top_row: float, il: float, ir: float, blur_px: float | None,
                     roughness_px: float | None = None) -> dict:
    """The bead diameter (px) from the texture of the bed below its top.

    Parameters
    ----------
    img : ndarray (H, W)
        Grey frame, rows growing downwards.
    top_row : float
        The bed's top (``grain_row_px``); the band read is the ``BAND_ROWS`` rows below it.
    il, ir : float
        Inner wall edges (columns) at that row; the band is 3 px inside each.
    blur_px : float or None
        The optics' Gaussian sigma (px), divided out of the spectrum (None/NaN: none).
    roughness_px : float, optional
        ``grain_roughness_px``; keeps candidates with roughness / d in ``ROUGH_D``.

    Returns
    -------
    dict
        ``bead_px_est`` (px; NaN where there is no band), ``bead_px_match`` (c at it), ``bead_px_flag``
        ('' when sure; else 'weak_match', 'ambiguous', 'no_bed_texture').
    """
    out = dict(bead_px_est=float("nan"), bead_px_match=float("nan"), bead_px_snr=float("nan"),
               bead_px_flag="no_bed_texture")
    H = img.shape[0]
    r0, c0, c1 = int(math.floor(top_row)) + 1, int(math.ceil(il)) + 3, int(math.floor(ir)) - 2
    if c1 - c0 > N_FFT:  # the middle N_FFT columns
        c0 += (c1 - c0 - N_FFT) // 2
        c1 = c0 + N_FFT
    r1 = min(H - 2, r0 + BAND_ROWS)
    if not (math.isfinite(top_row) and r1 - r0 >= 24 and c1 - c0 >= 24):
        return out
    k, logs, snr = band_spectrum(img[r0:r1, c0:c1], blur_px)
    c = match_curve(k, logs)
    keep = D_GRID <= min(r1 - r0, c1 - c0) / 2.0  # two grains across the band at least
    if roughness_px is not None and math.isfinite(roughness_px) and roughness_px > 0:
        keep &= (roughness_px / D_GRID >= ROUGH_D[0]) & (roughness_px / D_GRID <= ROUGH_D[1])
    if not keep.any():
        return out
    cc = np.where(keep, c, -np.inf)
    i = int(np.argmax(cc))
    li = math.log(D_GRID[i])
    if 0 < i < D_GRID.size - 1 and np.isfinite(cc[i - 1]) and np.isfinite(cc[i + 1]):
        a, b, e = cc[i - 1:i + 2]
        den = a - 2 * b + e
        if den < 0:
            li += 0.5 * (a - e) / den * 0.005
    peak = np.zeros(c.size, bool)
    peak[1:-1] = (c[1:-1] >= c[:-2]) & (c[1:-1] >= c[2:])
    rival = keep & peak & (np.abs(np.log(D_GRID / D_GRID[i])) > math.log(1 + RIVAL_FRAC))
    d = math.exp(li)
    band_snr = float(np.median(snr[(k >= SNR_U[0] / d) & (k <= SNR_U[1] / d)]))
    flag = ""
    if not band_snr >= MIN_SNR:
        flag = "weak_texture"
    elif cc[i] < MIN_MATCH:
        flag = "weak_match"
    elif rival.any() and c[rival].max() > cc[i] - MIN_MARGIN:
        flag = "ambiguous"
    return dict(bead_px_est=d, bead_px_match=float(cc[i]), bead_px_snr=band_snr, bead_px_flag=flag)
