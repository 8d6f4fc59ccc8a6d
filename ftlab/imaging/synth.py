"""Synthetic back-lit tube frames with exact ground truth.

The scene is the paper's experiment seen from the side: a bright panel, the
two walls of a borosilicate tube as darker vertical bands, a bed of glass
beads (each a small ball lens: dark rim, bright centre) whose top is rough at
the bead scale, clear water above it, the concave water/air meniscus seen as
a dark curved band whose lowest point lies on the tube axis, and air above.
The renderer draws everything in the tube's axial plane (refraction by the
tube is *not* modelled: the horizontal and vertical scales are both
``mm_per_px``; see ``docs/imaging.md`` for what a real tube does).

Ground truth comes from the geometry that is drawn, not from any detector:

* ``grain_row_px``: mean over the integer columns strictly between the inner
  wall edges of the topmost bead row in each column,
  ``min_i (cy_i - sqrt(r_i**2 - (x - cx_i)**2))`` over the beads covering
  column x (the half-coverage edge of the anti-aliased discs lies exactly
  there); ``grain_roughness_px`` is the standard deviation of that profile.
* ``water_row_px``: the image row of the meniscus apex, the lowest point of
  the drawn surface curve, on the tube axis; ``contact_left_px`` /
  ``contact_right_px``: rows where the surface curve meets the inner walls.

Pixel centres are at integer coordinates; rows grow downwards. Degradations
(blur, noise, vignetting, illumination gradient, tilt, hot pixels, JPEG
artefacts, cloudy or cracked ice) are applied after the geometry.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ftlab.errors import InputError

#: Density of the glass beads, kg/m^3 (soda-lime glass, as in the paper).
GLASS_DENSITY = 2500.0


@dataclass(frozen=True)
class SceneConfig:
    """Static geometry and optics of the synthetic scene.

    Lengths in mm unless the name says px; ``mm_per_px`` defaults to
    ``0.025 * 1280 / width`` so that the field of view (32 mm wide) does not
    depend on the frame size.
    """

    image_size: tuple[int, int] = (1280, 1024)  #: (width, height) px
    mm_per_px: float | None = None
    tube_inner_mm: float = 18.4
    tube_outer_mm: float = 22.0
    bead_mm: float = 0.5
    bead_polydispersity: float = 0.03  #: relative std of bead diameters
    axis_offset_px: float = 0.0  #: tube axis minus image centre column
    tilt_deg: float = 0.0  #: rotation of the whole scene in the image plane
    grain_row_frac: float = 0.62  #: initial bed top, as a fraction of the height
    water_row_frac: float = 0.25  #: meniscus apex at rest, fraction of the height
    meniscus_rise_mm: float = 1.5  #: contact line above the apex
    capillary_length_mm: float = 2.7
    blur_px: float = 0.8  #: Gaussian sigma of the optical blur (defocus)
    noise: float = 0.01  #: noise std relative to the panel level
    vignetting: float = 0.15  #: relative fall-off of the light at the corners
    gradient: tuple[float, float] = (0.08, -0.05)  #: relative light slope across (x, y)
    hot_pixels: float = 2e-5  #: fraction of saturated pixels
    jpeg_quality: int | None = None  #: JPEG round trip (8-bit artefacts)
    bit_depth: int = 8  #: 8 or 16
    colour: bool = False  #: write 3-channel frames (warm panel)
    panel_level: float = 0.8  #: panel brightness as a fraction of full scale
    ice_cloudiness: float = 0.0  #: 0 clear ice .. 1 milky
    ice_cracks: int = 0  #: number of cracks drawn in the ice
    bead_t_centre: float = 0.92  #: transmission at a bead's centre
    bead_t_rim: float = 0.05  #: transmission at its rim
    bead_rim_power: float = 3.0  #: t(rho) = centre + (rim - centre) * rho**power
    band_style: str = "filled"  #: 'filled' (surface curve to flat contact line) or 'line' (band_mm thick)
    band_mm: float = 0.3  #: thickness of a 'line' meniscus band
    band_t: float = 0.22  #: darkest transmission of the meniscus band
    wall_style: str = "bands"  #: 'bands' (dark outer and inner lines), 'plain' (uniform), 'soft' (graded)
    drift_px: float = 0.0  #: camera random walk: std of each frame's step, px, in x and in y (render_series)
    wall_bubbles: int = 0  #: air bubbles stuck on the inner wall above the bed, after the first thaw
    condensation: float = 0.0  #: fraction of the bore above the meniscus covered by droplets, after the first thaw
    frost: float = 0.0  #: fraction of the tube's silhouette covered by frost specks on the outer glass, frozen frames

    def resolved_mm_per_px(self) -> float:
        return float(self.mm_per_px) if self.mm_per_px else 0.025 * 1280.0 / self.image_size[0]


@dataclass
class Scene:
    """A rendered-once bead bed and the geometry in pixels (see make_scene)."""

    cfg: SceneConfig
    mpp: float
    xa0: float  # axis column before tilt
    r_in: float  # inner radius, px
    r_out: float
    bead_x: np.ndarray  # scene coordinates (before tilt), at zero bed shift
    bead_y: np.ndarray
    bead_r: np.ndarray
    grain_row0: float  # nominal bed top row at zero shift (scene coords)
    water_row0: float
    mottle: np.ndarray = field(repr=False)
    seed: int = 0  # for the clutter (bubbles, droplets, frost), drawn from its own stream


def _rot(cfg: SceneConfig):
    W, H = cfg.image_size
    th = math.radians(cfg.tilt_deg)
    return ((W - 1) / 2.0, (H - 1) / 2.0, math.cos(th), math.sin(th))


def _to_image(cfg, xs, ys, shift=(0.0, 0.0)):
    """Scene -> image coordinates: rotation by the camera roll (``tilt_deg``)
    about the frame centre, then the camera's translation ``shift`` (dx, dy) px."""
    xc, yc, c, s = _rot(cfg)
    xs = np.asarray(xs, float) - xc
    ys = np.asarray(ys, float) - yc
    return xc + c * xs - s * ys + shift[0], yc + s * xs + c * ys + shift[1]


def _to_scene(cfg, x, y, shift=(0.0, 0.0)):
    xc, yc, c, s = _rot(cfg)
    x = np.asarray(x) - xc - shift[0]
    y = np.asarray(y) - yc - shift[1]
    return xc + c * x + s * y, yc - s * x + c * y


def _vertical_line_cols(scene, u, rows, shift=(0.0, 0.0)):
    """Image column, at image ``rows``, of the scene's vertical line at ``u`` px from the axis."""
    W, H = scene.cfg.image_size
    xc, yc = (W - 1) / 2.0, (H - 1) / 2.0
    th = math.radians(scene.cfg.tilt_deg)
    return xc + (scene.xa0 + u - xc) / math.cos(th) - math.tan(th) * (np.asarray(rows, float) - shift[1] - yc) + shift[0]


MAX_PIXELS = 64_000_000  #: largest frame the renderer accepts (W * H)


def _check_config(cfg: SceneConfig) -> None:
    """Refuse settings the renderer cannot draw, one line naming the setting."""
    W, H = cfg.image_size
    if W < 64 or H < 64:
        raise InputError(f"image_size={W}x{H}: frames must be at least 64x64 px")
    if W * H > MAX_PIXELS:
        raise InputError(f"image_size={W}x{H}: {W * H / 1e6:.0f} Mpx is more than the renderer's "
                         f"{MAX_PIXELS / 1e6:.0f} Mpx; choose a smaller --size")
    for name in ("noise", "blur_px", "drift_px", "hot_pixels", "ice_cloudiness", "condensation", "frost"):
        v = float(getattr(cfg, name))
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{name}={v}: expected a finite value >= 0")
    for name in ("hot_pixels", "ice_cloudiness", "condensation", "frost"):
        if float(getattr(cfg, name)) > 1:
            raise InputError(f"{name}={getattr(cfg, name)}: expected a fraction in [0, 1]")
    jq = cfg.jpeg_quality
    if jq is not None:
        qs = list(jq) if isinstance(jq, (tuple, list)) else [jq]
        if len(qs) not in (1, 2) or not all(1 <= int(q) <= 100 for q in qs) or int(qs[0]) > int(qs[-1]):
            raise InputError(f"jpeg_quality={jq}: expected a quality 1..100 or a range (low, high)")
    if int(cfg.wall_bubbles) < 0 or int(cfg.ice_cracks) < 0:
        raise InputError("wall_bubbles / ice_cracks: expected counts >= 0")


def make_scene(cfg: SceneConfig = SceneConfig(), seed: int = 0, max_rise_px: float = 0.0) -> Scene:
    """Draw the bead bed once (random, from ``seed``).

    ``max_rise_px`` is the largest upward shift of the bed the series will
    need; the bed is generated that far below the frame so that it never
    shows a bottom edge.
    """
    _check_config(cfg)
    W, H = cfg.image_size
    if cfg.bit_depth not in (8, 16):
        raise InputError(f"bit_depth={cfg.bit_depth}: expected 8 or 16")
    if cfg.wall_style not in ("bands", "plain", "soft"):
        raise InputError(f"wall_style={cfg.wall_style!r}: expected 'bands', 'plain' or 'soft'")
    if cfg.band_style not in ("filled", "line"):
        raise InputError(f"band_style={cfg.band_style!r}: expected 'filled' or 'line'")
    mpp = cfg.resolved_mm_per_px()
    rng = np.random.default_rng(seed)
    xa0 = (W - 1) / 2.0 + cfg.axis_offset_px
    r_in = 0.5 * cfg.tube_inner_mm / mpp
    r_out = 0.5 * cfg.tube_outer_mm / mpp
    if xa0 - r_out < 2 or xa0 + r_out > W - 3:
        raise InputError(
            f"the tube ({cfg.tube_outer_mm} mm at {mpp:.4g} mm/px) does not fit in {W} px; "
            "raise mm_per_px or the width"
        )
    rb = 0.5 * cfg.bead_mm / mpp
    g0 = cfg.grain_row_frac * (H - 1)
    # Surface layer: beads whose centres scatter over one radius below the
    # nominal top, dense enough that every column is covered.
    x_lo, x_hi = xa0 - r_in - rb, xa0 + r_in + rb
    n_top = int(2.5 * (x_hi - x_lo) / (2 * rb)) + 1
    tx = rng.uniform(x_lo, x_hi, n_top)
    ty = g0 + rb + rng.uniform(0.0, 1.0, n_top) * rb
    # Body: about 3.5 projected layers, down past the frame's bottom.
    y_bot = H + max_rise_px + 3 * rb + 8
    area = (x_hi - x_lo) * max(y_bot - (g0 + 1.5 * rb), 1.0)
    n_body = int(3.5 * area / (math.pi * rb * rb)) + 1
    bx = rng.uniform(x_lo, x_hi, n_body)
    by = rng.uniform(g0 + 1.5 * rb, y_bot, n_body)
    xs = np.concatenate([tx, bx])
    ys = np.concatenate([ty, by])
    rs = rb * (1.0 + cfg.bead_polydispersity * rng.standard_normal(xs.size))
    rs = np.clip(rs, 0.6 * rb, 1.4 * rb)
    # Smooth random field for cloudy-ice mottling (low resolution, upsampled later).
    mottle = rng.standard_normal((max(H // 32, 4), max(W // 32, 4))).astype(np.float32)
    return Scene(cfg, mpp, xa0, r_in, r_out, xs, ys, rs, g0, cfg.water_row_frac * (H - 1), mottle, seed)


def _meniscus_drop(scene: Scene, u):
    """Height of the drawn surface above the apex (px) at offset u from the axis."""
    cfg = scene.cfg
    lc = cfg.capillary_length_mm / scene.mpp
    rise = cfg.meniscus_rise_mm / scene.mpp
    a = np.minimum(np.abs(u), scene.r_in) / lc
    return rise * (np.cosh(a) - 1.0) / (math.cosh(scene.r_in / lc) - 1.0)


def _cov(d):
    """Anti-aliasing coverage of a half-plane at signed distance d px (inside > 0)."""
    return np.clip(d + 0.5, 0.0, 1.0)


def _static(scene: Scene, shift=(0.0, 0.0)) -> dict:
    """Per-pixel quantities that do not change from frame to frame (cached on
    the scene for the last camera shift)."""
    st = getattr(scene, "_static_cache", None)
    if st is not None and st["shift"] == tuple(shift):
        return st
    geo = scene.cfg
    W, H = geo.image_size
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    xs, ys = _to_scene(geo, xx, yy, shift)
    u = xs - np.float32(scene.xa0)
    a = np.abs(u)
    w = scene.r_out - scene.r_in
    # walls and panel: transmission as a function of |u|
    inside = _cov(scene.r_in - a)  # 1 inside the bore
    in_wall = _cov(scene.r_out - a) - inside
    if geo.wall_style == "plain":
        wall_t = np.full_like(a, 0.45)
    elif geo.wall_style == "soft":  # darkest at the outer silhouette, lighter towards the bore
        wall_t = 0.25 + 0.45 * np.clip((scene.r_out - a) / w, 0.0, 1.0)
    else:
        wall_t = 0.6 - 0.4 * _cov(a - (scene.r_out - 0.3 * w)) - 0.25 * _cov((scene.r_in + 0.2 * w) - a)
    base = (1.0 - inside - in_wall) + in_wall * wall_t + inside
    rise = geo.meniscus_rise_mm / scene.mpp
    lc = geo.capillary_length_mm / scene.mpp
    slope = rise * np.sinh(np.minimum(a, scene.r_in) / lc) / lc / (math.cosh(scene.r_in / lc) - 1.0)
    st = dict(ys=ys.astype(np.float32), inside=inside.astype(np.float32),
              outside=(base * (1.0 - inside)).astype(np.float32),
              drop=_meniscus_drop(scene, u).astype(np.float32),
              slope_n=np.sqrt(1.0 + slope * slope).astype(np.float32),
              tilt_rows=abs(math.sin(math.radians(geo.tilt_deg))) * W / 2 + 2, xx=xx, yy=yy, shift=tuple(shift))
    scene._static_cache = st
    return st


def _light(scene: Scene, cfg: SceneConfig) -> np.ndarray:
    key = (cfg.gradient, cfg.vignetting)
    cache = scene.__dict__.setdefault("_light_cache", {})
    if key not in cache:
        W, H = scene.cfg.image_size
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        xc, yc = (W - 1) / 2.0, (H - 1) / 2.0
        gx, gy = cfg.gradient
        rr = ((xx - xc) ** 2 + (yy - yc) ** 2) / (xc * xc + yc * yc)
        cache[key] = ((1.0 + gx * (xx - xc) / W + gy * (yy - yc) / H) * (1.0 - cfg.vignetting * rr)).astype(np.float32)
    return cache[key]


def render_frame(scene: Scene, grain_shift_px: float = 0.0, water_shift_px: float = 0.0,
                 *, frozen: bool = False, rng: np.random.Generator | None = None,
                 cfg: SceneConfig | None = None, camera_shift_px: tuple[float, float] = (0.0, 0.0),
                 after_thaw: bool = False) -> tuple[np.ndarray, dict]:
    """Render one frame.

    Parameters
    ----------
    scene : Scene
        From :func:`make_scene`.
    grain_shift_px, water_shift_px : float
        Upward displacement (px, along the tube axis) of the bed and of the
        water surface from their initial positions.
    frozen : bool
        Draw ice (the scene's ``ice_cloudiness`` and ``ice_cracks``) below the
        water surface.
    rng : numpy Generator
        Noise source.
    cfg : SceneConfig, optional
        Overrides the degradation settings of ``scene.cfg`` (blur, noise,
        bit depth, ...); the geometry keeps the scene's.
    camera_shift_px : (dx, dy)
        Translation of the camera's picture (px, right and down): everything
        drawn, truth included, moves by it; the light field stays.
    after_thaw : bool
        Draw what a thawed tube carries (``wall_bubbles``, ``condensation``).

    Returns
    -------
    image : ndarray, uint8 or uint16, (H, W) or (H, W, 3)
    truth : dict
        ``grain_row_px``, ``grain_roughness_px``, ``water_row_px``,
        ``contact_left_px``, ``contact_right_px``, ``axis_col_px`` (axis at
        the apex row), ``inner_left_px``/``inner_right_px`` (inner wall edges
        at the bed row), ``outer_left_px``/``outer_right_px``.
    """
    from ftlab.imaging import _synth_kernels as K
    import cv2

    cfg = cfg or scene.cfg
    geo = scene.cfg
    rng = rng or np.random.default_rng(0)
    W, H = geo.image_size
    shift = (float(camera_shift_px[0]), float(camera_shift_px[1]))
    st = _static(scene, shift)
    ys, inside = st["ys"], st["inside"]
    # --- inside the bore: air / meniscus band / water --------------------------
    v_apex = scene.water_row0 - water_shift_px
    rise = geo.meniscus_rise_mm / scene.mpp
    v_top = v_apex - rise  # contact-line row: the band's flat upper edge
    below = (ys >= v_apex + 1.0).astype(np.float32)  # 1 in water (exact in the band rows below)
    medium = np.where(ys < v_top - 1.0, np.float32(1.0), np.float32(0.93))
    # rows that can hold the band (the tilt spreads a scene row over tilt_rows image rows)
    extra = geo.band_mm / scene.mpp if geo.band_style == "line" else 0.0
    r0 = max(int(math.floor(v_top - extra - 3 - st["tilt_rows"])), 0)
    r1 = min(int(math.ceil(v_apex + 3 + st["tilt_rows"])), H)
    if r1 > r0:
        ysb = ys[r0:r1]
        v_surf = v_apex - st["drop"][r0:r1]  # lower edge of the band (the surface curve)
        bl = _cov((ysb - v_surf) / st["slope_n"][r0:r1])
        if geo.band_style == "line":
            above_top = _cov((v_surf - geo.band_mm / scene.mpp) - ysb)
            band_t = np.float32(geo.band_t)
        else:
            above_top = _cov(v_top - ysb)  # 1 in air
            depth = np.clip((v_surf - ysb) / max(rise, 1.0), 0.0, 1.0)
            band_t = geo.band_t + 0.35 * depth  # darkest at the surface curve
        band = np.clip(1.0 - bl - above_top, 0.0, 1.0)
        medium[r0:r1] = above_top * 1.0 + band * band_t + bl * 0.93
        below[r0:r1] = bl
    trans = (st["outside"] + inside * medium).astype(np.float32)
    # --- beads -----------------------------------------------------------------
    bx, by = _to_image(geo, scene.bead_x, scene.bead_y - grain_shift_px, shift)
    rows = np.arange(H, dtype=float)
    x_lo = _vertical_line_cols(scene, -scene.r_in, rows, shift)
    x_hi = _vertical_line_cols(scene, scene.r_in, rows, shift)
    keep = (by - scene.bead_r < H + 1) & (by + scene.bead_r > -1)
    K.draw_beads(trans, bx[keep], by[keep], scene.bead_r[keep], x_lo, x_hi, geo.bead_t_centre, geo.bead_t_rim,
                 geo.bead_rim_power)
    prof = K.bead_top_profile(bx, by, scene.bead_r, W)
    # truth: columns strictly inside the inner edges at the bed row (iterate once)
    g = float(np.nanmedian(prof[np.isfinite(prof)]))
    for _ in range(2):
        iy = min(max(g, 0.0), H - 1.0)
        xl = float(_vertical_line_cols(scene, -scene.r_in, iy, shift))
        xr = float(_vertical_line_cols(scene, scene.r_in, iy, shift))
        cols = np.arange(int(math.floor(xl)) + 1, int(math.ceil(xr)))
        cols = cols[(cols > xl) & (cols < xr)]
        p = prof[cols]
        g = float(p.mean())
    if not np.all(np.isfinite(p)):  # pragma: no cover - the bed always covers
        raise RuntimeError("bead bed does not cover the inner width")
    _clutter(scene, trans, cfg, shift, x_lo, x_hi, frozen=frozen, after_thaw=after_thaw)
    # --- ice ---------------------------------------------------------------------
    if frozen and (cfg.ice_cloudiness > 0 or cfg.ice_cracks > 0):
        ice = below * inside
        if cfg.ice_cracks > 0:
            cr = np.ones((H, W), np.float32)
            for _ in range(cfg.ice_cracks):
                x0 = rng.uniform(scene.xa0 - 0.8 * scene.r_in, scene.xa0 + 0.8 * scene.r_in)
                y0 = rng.uniform(v_apex + 5, max(g - 2, v_apex + 6))
                ang = rng.uniform(0, math.pi)
                L = rng.uniform(0.2, 0.6) * scene.r_in
                p0 = (int(x0 - L * math.cos(ang)), int(y0 - L * math.sin(ang)))
                p1 = (int(x0 + L * math.cos(ang)), int(y0 + L * math.sin(ang)))
                cv2.line(cr, p0, p1, 0.35, max(1, int(round(0.3 * geo.bead_mm / scene.mpp))), cv2.LINE_AA)
            trans = trans * (1.0 - ice + ice * cr)
        c = float(cfg.ice_cloudiness)
        if c > 0:
            m = cv2.resize(scene.mottle, (W, H), interpolation=cv2.INTER_CUBIC)
            scat = cv2.GaussianBlur(trans, (0, 0), 3.0 + 6.0 * c)
            milky = (1.0 - 0.55 * c) * ((1.0 - c) * trans + c * scat) * (1.0 + 0.15 * c * m)
            trans = trans * (1.0 - ice) + ice * milky
    # --- light, optics, sensor -----------------------------------------------------
    light = _light(scene, cfg)
    img = (np.float32(cfg.panel_level) * light * trans).astype(np.float32)
    if cfg.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), cfg.blur_px)
    if cfg.noise > 0:
        level = cfg.panel_level
        sd = np.float32(cfg.noise) * np.sqrt(np.float32(0.8 * level) * np.maximum(img, np.float32(0.0))
                                             + np.float32(0.2 * level * level))
        img = img + sd * rng.standard_normal(img.shape, dtype=np.float32)
    if cfg.hot_pixels > 0:
        n = rng.binomial(H * W, cfg.hot_pixels)
        img.flat[rng.integers(0, H * W, n)] = 1.0
    full = 255.0 if cfg.bit_depth == 8 else 65535.0
    out = np.clip(np.rint(img * full), 0, full).astype(np.uint8 if cfg.bit_depth == 8 else np.uint16)
    if cfg.jpeg_quality:
        jq = cfg.jpeg_quality
        q = int(rng.integers(int(jq[0]), int(jq[1]) + 1)) if isinstance(jq, (tuple, list)) else int(jq)
        if cfg.bit_depth == 8:
            out = cv2.imdecode(cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, q])[1], cv2.IMREAD_GRAYSCALE)
        else:
            o8 = (out >> 8).astype(np.uint8)
            j = cv2.imdecode(cv2.imencode(".jpg", o8, [cv2.IMWRITE_JPEG_QUALITY, q])[1], cv2.IMREAD_GRAYSCALE)
            out = (j.astype(np.uint16) << 8) | (out & 0xFF)
    if cfg.colour:
        gains = np.array([0.82, 0.97, 1.0])  # BGR: a warm panel
        out = np.clip(out[..., None] * gains, 0, full).astype(out.dtype)
    # --- truth -----------------------------------------------------------------------
    ax_x, ax_y = _to_image(geo, scene.xa0, v_apex, shift)
    _, cl = _to_image(geo, scene.xa0 - scene.r_in, v_top, shift)
    _, crr = _to_image(geo, scene.xa0 + scene.r_in, v_top, shift)
    ol = float(_vertical_line_cols(scene, -scene.r_out, g, shift))
    orr = float(_vertical_line_cols(scene, scene.r_out, g, shift))
    truth = {
        "grain_row_px": g,
        "grain_roughness_px": float(p.std()),
        "water_row_px": float(ax_y),
        "contact_left_px": float(cl),
        "contact_right_px": float(crr),
        "axis_col_px": float(ax_x),
        "inner_left_px": float(xl),
        "inner_right_px": float(xr),
        "outer_left_px": float(ol),
        "outer_right_px": float(orr),
        "camera_dx_px": shift[0],
        "camera_dy_px": shift[1],
    }
    return out, truth


def _clutter_layout(scene: Scene) -> dict:
    """Positions (scene px) and radii of the wall bubbles, condensation droplets
    and frost specks; fixed for a scene (drawn once from its seed)."""
    lay = getattr(scene, "_clutter_cache", None)
    if lay is not None:
        return lay
    cfg = scene.cfg
    W, H = cfg.image_size
    rng = np.random.default_rng(scene.seed + 104729)
    mm = 1.0 / scene.mpp
    rb = 0.5 * cfg.bead_mm * mm
    # bubbles: on the inner wall, between the meniscus and the bed top
    nb = int(cfg.wall_bubbles)
    r_b = rng.uniform(0.08, 0.35, nb) * mm
    side = np.where(rng.uniform(size=nb) < 0.5, -1.0, 1.0)
    u_b = side * (scene.r_in - 0.4 * r_b)
    top = scene.water_row0 + 0.15 * (scene.grain_row0 - scene.water_row0)
    y_b = rng.uniform(top, max(scene.grain_row0 - 3 * rb, top + 1), nb)
    # condensation: droplets on the bore's glass above the contact line
    y_air = scene.water_row0 - cfg.meniscus_rise_mm * mm - 4
    area = max(y_air, 0.0) * 2 * scene.r_in
    r_d = 0.06 * mm
    nd = int(min(cfg.condensation, 0.9) * area / (math.pi * r_d * r_d))
    d_r = rng.uniform(0.5, 1.5, nd) * r_d
    d_u = rng.uniform(-scene.r_in, scene.r_in, nd)
    d_y = rng.uniform(0.0, max(y_air, 1.0), nd)
    # frost: specks over the whole silhouette of the tube
    r_f = 1.5
    nf = int(min(cfg.frost, 0.9) * H * 2 * scene.r_out / (math.pi * r_f * r_f))
    f_r = rng.uniform(0.5, 2.5, nf)
    f_u = rng.uniform(-scene.r_out, scene.r_out, nf)
    f_y = rng.uniform(0.0, H, nf)
    f_t = rng.uniform(0.55, 0.9, nf)
    lay = dict(bubbles=(u_b, y_b, r_b), drops=(d_u, d_y, d_r), frost=(f_u, f_y, f_r, f_t))
    scene._clutter_cache = lay
    return lay


def _clutter(scene, trans, cfg, shift, x_lo, x_hi, *, frozen, after_thaw):
    """Multiply ``trans`` by wall bubbles and condensation (after a thaw) and by
    frost on the outer glass (frozen frames), each drawn as a small ball lens."""
    from ftlab.imaging import _synth_kernels as K

    if not ((after_thaw and (cfg.wall_bubbles > 0 or cfg.condensation > 0)) or (frozen and cfg.frost > 0)):
        return
    lay = _clutter_layout(scene)
    geo = scene.cfg
    if after_thaw:
        for key, tc, tr, pw in (("bubbles", 0.95, 0.12, 4.0), ("drops", 0.97, 0.5, 2.0)):
            u, y, r = lay[key]
            if u.size:
                x, yi = _to_image(geo, scene.xa0 + u, y, shift)
                K.draw_beads(trans, x, yi, r, x_lo, x_hi, tc, tr, pw)
    if frozen and cfg.frost > 0:
        u, y, r, t = lay["frost"]
        rows = np.arange(trans.shape[0], dtype=float)
        o_lo = _vertical_line_cols(scene, -scene.r_out, rows, shift)
        o_hi = _vertical_line_cols(scene, scene.r_out, rows, shift)
        x, yi = _to_image(geo, scene.xa0 + u, y, shift)
        for lo, hi in ((0.55, 0.7), (0.7, 0.9)):  # two speck strengths
            m = (t >= lo) & (t < hi)
            K.draw_beads(trans, x[m], yi[m], r[m], o_lo, o_hi, hi, lo, 1.0)


# ----------------------------------------------------------------------------------
# freeze-thaw history
# ----------------------------------------------------------------------------------

#: Phase boundaries within a cycle (fractions of its period).
PHASES = (
    ("cooling", 0.00, 0.28),  # 24 C down to the supercooled minimum
    ("freezing", 0.28, 0.38),  # ice forms at 0 C, interfaces still
    ("cold", 0.38, 0.50),  # 0 -> -4 C, both interfaces rise
    ("heating", 0.50, 0.55),  # -4 -> 0 C
    ("melting", 0.55, 0.65),  # 0 C plateau, interfaces come down
    ("warming", 0.65, 0.72),  # 0 -> 24 C
    ("warm", 0.72, 1.00),  # end-of-thaw plateau at 24 C
)
T_WARM, T_COLD = 24.0, -4.0


def _phase(s: float) -> str:
    for name, a, b in PHASES:
        if a <= s < b:
            return name
    return "warm"


def _temperature(s, t_super):
    """Pile and air temperature (C) at phase s of a cycle (vectorised)."""
    s = np.asarray(s, float)
    T = np.full(s.shape, T_WARM)
    air = np.full(s.shape, T_WARM)
    m = s < 0.28
    f = s[m] / 0.28
    T[m] = t_super + (T_WARM - t_super) * (1.0 - f) ** 1.5
    air[m] = -6.0 + 30.0 * np.exp(-6 * f)
    m = (s >= 0.28) & (s < 0.38)
    T[m] = -0.05 * (s[m] - 0.28) / 0.10
    air[m] = -6.0
    m = (s >= 0.38) & (s < 0.50)
    T[m] = -0.05 + (T_COLD + 0.05) * (s[m] - 0.38) / 0.12
    air[m] = -6.0
    m = (s >= 0.50) & (s < 0.55)
    T[m] = T_COLD * (1.0 - (s[m] - 0.50) / 0.05)
    air[m] = 30.0
    m = (s >= 0.55) & (s < 0.65)
    T[m] = 0.0
    air[m] = 30.0
    m = (s >= 0.65) & (s < 0.72)
    f = (s[m] - 0.65) / 0.07
    T[m] = T_WARM * (1.0 - np.exp(-4.0 * f)) / (1.0 - math.exp(-4.0))
    air[m] = 30.0 - 6.0 * f
    return T, air


def history(eta_per_cycle: Sequence[float], *, frames_per_cycle: int = 10, period_s: float = 10800.0,
            h0_mm: float = 60.0, water_rise_mm: float = 0.6, grain_heave_mm: float = 0.25,
            log_dt_s: float = 60.0, seed: int = 0):
    """Frame times, states and the temperature log of a freeze-thaw series.

    Cycle 0 is the initial warm state (``max(3, frames_per_cycle // 3)``
    frames); cycles 1..N follow :data:`PHASES`. With the grain mass fixed the
    end-of-thaw bed height of cycle n is ``h0_mm * eta[0] / eta[n]``; during
    the cold phase the bed heaves by ``grain_heave_mm`` and the water rises by
    ``water_rise_mm``, both undone while melting. Supercooling minima are
    drawn uniformly in [-3.5, -2] C.

    Returns
    -------
    frames : pandas.DataFrame
        ``time_s, cycle, phase, s, T_pile_C, T_air_C, h_grain_mm, h_water_rel_mm, frozen``
        (``h_grain_mm`` is the absolute bed height, ``h_water_rel_mm`` the
        water surface displacement).
    log : pandas.DataFrame
        ``time_s, T_pile_C, T_air_C`` every ``log_dt_s`` seconds.
    """
    import pandas as pd

    eta = np.asarray(eta_per_cycle, float)
    if eta.ndim != 1 or eta.size < 1 or not np.all((eta > 0.3) & (eta < 0.75)):
        raise InputError(f"eta_per_cycle: expected packing fractions in (0.3, 0.75), got {eta_per_cycle!r}")
    if frames_per_cycle < 6:
        raise InputError(f"frames_per_cycle={frames_per_cycle}: need at least 6 to see a cycle")
    rng = np.random.default_rng(seed + 7919)
    n_cyc = eta.size - 1
    h = h0_mm * eta[0] / eta
    t_super = rng.uniform(-3.5, -2.0, max(n_cyc, 1))
    dt = period_s / frames_per_cycle
    n0 = max(3, frames_per_cycle // 3)
    t0 = n0 * dt
    rows = []
    for k in range(n0):
        rows.append(dict(time_s=(k + 0.5) * dt, cycle=0, phase="warm", s=np.nan, T_pile_C=T_WARM,
                         T_air_C=T_WARM, h_grain_mm=h[0], h_water_rel_mm=0.0, frozen=False))
    for n in range(1, n_cyc + 1):
        for k in range(frames_per_cycle):
            s = (k + 0.5) / frames_per_cycle
            T, air = _temperature(np.array([s]), t_super[n - 1])
            g, wr = h[n - 1], 0.0
            if 0.38 <= s < 0.50:
                f = (s - 0.38) / 0.12
                g, wr = h[n - 1] + f * grain_heave_mm, f * water_rise_mm
            elif 0.50 <= s < 0.55:
                g, wr = h[n - 1] + grain_heave_mm, water_rise_mm
            elif 0.55 <= s < 0.65:
                f = (s - 0.55) / 0.10
                g = (1 - f) * (h[n - 1] + grain_heave_mm) + f * h[n]
                wr = (1 - f) * water_rise_mm
            elif s >= 0.65:
                g = h[n]
            rows.append(dict(time_s=t0 + (n - 1) * period_s + s * period_s, cycle=n, phase=_phase(s), s=s,
                             T_pile_C=float(T[0]), T_air_C=float(air[0]), h_grain_mm=g, h_water_rel_mm=wr,
                             frozen=bool(0.28 <= s < 0.62)))
    frames = pd.DataFrame(rows)
    t_end = t0 + n_cyc * period_s
    tl = np.arange(0.0, t_end + log_dt_s, log_dt_s)
    T = np.full(tl.shape, T_WARM)
    air = np.full(tl.shape, T_WARM)
    for n in range(1, n_cyc + 1):
        m = (tl >= t0 + (n - 1) * period_s) & (tl < t0 + n * period_s)
        T[m], air[m] = _temperature((tl[m] - t0 - (n - 1) * period_s) / period_s, t_super[n - 1])
    T = T + 0.03 * rng.standard_normal(T.shape)
    air = air + 0.1 * rng.standard_normal(air.shape)
    log = pd.DataFrame({"time_s": tl, "T_pile_C": np.round(T, 3), "T_air_C": np.round(air, 3)})
    return frames, log


def render_series(out_dir, eta_per_cycle: Sequence[float], *, frames_per_cycle: int = 10,
                  tube_inner_mm: float = 18.4, tube_outer_mm: float = 22.0, bead_mm: float = 0.5,
                  image_size: tuple[int, int] = (640, 512), noise: float = 0.01, blur_px: float = 0.8,
                  tilt_deg: float = 0.0, bit_depth: int = 8, colour: bool = False,
                  jpeg_quality: int | None = None, ice_cloudiness: float = 0.0, ice_cracks: int = 0,
                  h0_mm: float = 60.0, water_rise_mm: float = 0.6, grain_heave_mm: float = 0.25,
                  period_s: float = 10800.0, fmt: str = "png", seed: int = 0, overwrite: bool = False,
                  progress: bool = False, **scene_kw) -> dict:
    """Render a freeze-thaw series of frames with its logs and exact truth.

    Parameters
    ----------
    out_dir : path
        Created if needed; must not already hold a different series unless
        ``overwrite``.
    eta_per_cycle : sequence of float
        Packing fraction at the end of each cycle, cycle 0 (initial) first.
        The grain mass is fixed, so end-of-thaw bed heights are
        ``h0_mm * eta[0] / eta[n]``.
    frames_per_cycle : int
        Frames per freeze-thaw cycle (cycle 0 gets ``max(3, F // 3)``).
    image_size : (W, H)
        Frame size in px; the field of view is fixed (32 mm wide), so
        ``mm_per_px = 0.025 * 1280 / W`` unless ``mm_per_px`` is given.
    noise, blur_px, tilt_deg, bit_depth, colour, jpeg_quality, ice_cloudiness, ice_cracks
        Degradations (see :class:`SceneConfig`); ice is drawn on frozen frames.
        ``tilt_deg`` is the camera roll; ``jpeg_quality`` may be a (low, high)
        range, drawn per frame.
    **scene_kw
        Any other :class:`SceneConfig` field: ``hot_pixels``, ``drift_px``
        (camera random walk, px per frame), ``wall_bubbles`` and
        ``condensation`` (from the end of the first thaw on), ``frost``
        (frozen frames), bead and meniscus looks.
    h0_mm : float
        Absolute initial bed height (mm above the tube bottom).
    seed : int
        Same seed, same frames and truth.

    Returns
    -------
    dict
        ``frames`` (list of paths), ``times_csv``, ``temperature_csv``,
        ``truth_csv``, ``calibration_json``, ``truth`` (DataFrame, one row
        per frame), ``calibration`` (dict).

    Files
    -----
    ``frame_NNNNN.png|tif``, ``times.csv`` (``file,time_s``),
    ``temperature.csv`` (``time_s,T_pile_C,T_air_C``), ``truth.csv`` and
    ``calibration.json`` (``mm_per_px``, tube, bead, grain mass, h0, seed,
    the resolved scene configuration).
    """
    import cv2
    import pandas as pd

    from ftlab.provenance import versions, write_json

    if fmt not in ("png", "tif"):
        raise InputError(f"fmt={fmt!r}: expected 'png' or 'tif'")
    cfg = SceneConfig(image_size=tuple(image_size), tube_inner_mm=tube_inner_mm, tube_outer_mm=tube_outer_mm,
                      bead_mm=bead_mm, noise=noise, blur_px=blur_px, tilt_deg=tilt_deg, bit_depth=bit_depth,
                      colour=colour, jpeg_quality=jpeg_quality, ice_cloudiness=ice_cloudiness,
                      ice_cracks=ice_cracks, **scene_kw)
    _check_config(cfg)
    frames, log = history(eta_per_cycle, frames_per_cycle=frames_per_cycle, period_s=period_s, h0_mm=h0_mm,
                          water_rise_mm=water_rise_mm, grain_heave_mm=grain_heave_mm, seed=seed)
    mpp = cfg.resolved_mm_per_px()
    dh = frames["h_grain_mm"].to_numpy() - frames["h_grain_mm"].iloc[0]
    max_rise = max(float(dh.max()) / mpp, 0.0) + 2.0
    scene = make_scene(cfg, seed=seed, max_rise_px=max_rise)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file; give a folder for the frames")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the output folder ({exc.strerror or exc}); choose another") from None
    calib_path = out / "calibration.json"
    calib = {
        "mm_per_px": mpp,
        "tube_inner_mm": tube_inner_mm,
        "tube_outer_mm": tube_outer_mm,
        "bead_mm": bead_mm,
        "grain_density_kg_m3": GLASS_DENSITY,
        "h0_mm": h0_mm,
        "eta0": float(eta_per_cycle[0]),
        "grain_mass_g": GLASS_DENSITY * float(eta_per_cycle[0]) * math.pi * (tube_inner_mm / 2) ** 2 * h0_mm * 1e-6,
        "eta_per_cycle": [float(e) for e in eta_per_cycle],
        "frames_per_cycle": frames_per_cycle,
        "seed": seed,
        "scene": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "refraction": "not modelled: horizontal and vertical scales are both mm_per_px",
        "versions": versions(),
    }
    if calib_path.exists() and not overwrite:
        try:
            old = json.loads(calib_path.read_text())
        except (ValueError, OSError):
            raise InputError(f"{calib_path}: unreadable; remove it or pass --force to render a new series") from None
        same = {k: old.get(k) for k in ("seed", "eta_per_cycle", "scene", "frames_per_cycle")} == \
               {k: calib[k] for k in ("seed", "eta_per_cycle", "scene", "frames_per_cycle")}
        if not same:
            raise InputError(f"{out}: holds a different synthetic series; choose another folder or overwrite=True")
    stale = sorted(q for q in out.iterdir() if q.is_file() and q.suffix.lower() in (".png", ".tif", ".tiff"))
    if stale and not calib_path.exists() and not overwrite:
        raise InputError(f"{out}: already holds {len(stale)} image files that are not a synthetic series; "
                         "choose an empty folder")
    for q in stale:  # an older series (same settings or overwrite=True): its frames go
        if q.name.startswith("frame_"):
            q.unlink()
    rng = np.random.default_rng(seed + 1)
    # camera drift: a random walk of the picture, its own stream (same frames otherwise)
    steps = np.random.default_rng(seed + 65537).standard_normal((len(frames), 2)) * float(cfg.drift_px)
    steps[0] = 0.0
    drift = np.cumsum(steps, axis=0)
    truth_rows, paths = [], []
    it = range(len(frames))
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(it, desc="render", file=__import__("sys").stderr)
    for i in it:
        fr = frames.iloc[i]
        thawed = int(fr.cycle) >= 2 or (int(fr.cycle) == 1 and float(fr.s) >= 0.62)
        img, tr = render_frame(scene, float(dh[i]) / mpp, float(fr.h_water_rel_mm) / mpp,
                               frozen=bool(fr.frozen), rng=rng, camera_shift_px=tuple(drift[i]),
                               after_thaw=thawed)
        name = f"frame_{i:05d}.{fmt}"
        if not cv2.imwrite(str(out / name), img):  # pragma: no cover
            raise InputError(f"{out / name}: could not write the frame")
        paths.append(out / name)
        degraded = bool(fr.frozen) and (ice_cloudiness >= 0.3 or ice_cracks > 0 or cfg.frost > 0)
        truth_rows.append(dict(frame=i, file=name, time_s=float(fr.time_s), cycle=int(fr.cycle), phase=fr.phase,
                               T_pile_C=float(fr.T_pile_C), h_grain_mm=float(fr.h_grain_mm),
                               h_water_rel_mm=float(fr.h_water_rel_mm), frozen=bool(fr.frozen),
                               degraded=degraded,
                               eta=float(calib["grain_mass_g"]) * 1e-3 / (GLASS_DENSITY * math.pi *
                                                                          (tube_inner_mm * 5e-4) ** 2 *
                                                                          fr.h_grain_mm * 1e-3),
                               **tr))
    truth = pd.DataFrame(truth_rows)
    pd.DataFrame({"file": truth.file, "time_s": truth.time_s}).to_csv(out / "times.csv", index=False)
    log.to_csv(out / "temperature.csv", index=False)
    truth.to_csv(out / "truth.csv", index=False, float_format="%.6f")
    write_json(calib_path, calib)
    return {"frames": paths, "times_csv": out / "times.csv", "temperature_csv": out / "temperature.csv",
            "truth_csv": out / "truth.csv", "calibration_json": calib_path, "truth": truth, "calibration": calib,
            "scene": scene}

