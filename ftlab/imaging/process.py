"""A series of frames -> the ``heights.csv`` table (DESIGN.md, "Frames -> heights").

Columns: ``frame`` (0-based, sorted order), ``file``, ``time_s``,
``grain_row_px`` (the bed top over the whole inner width where the series
has ``grain_top_px``, else the mean over the detector's kept columns:
``grain_row_source``, ``grain_row_kept_px``), ``water_row_px``,
``h_grain_mm``, ``h_water_mm`` (up
positive, relative to the first frame whose interface is good, or absolute
when ``h_grain0_mm`` / ``h_water0_mm`` are given), the quality columns
``frame_ok, frame_flag, grain_ok, grain_flag, water_ok, water_flag`` and
diagnostics (``grain_roughness_px``, ``grain_err_px``, ``grain_cols_frac``,
``grain_contrast``, ``water_err_px``, ``water_curvature``,
``water_contact_left_px``, ``water_contact_right_px``, ``water_contrast``,
``axis_col_px``), the notes ``grain_note, water_note`` (what made a frame
hard without making its value wrong) and the tube tracked in each frame
(``tube_tracked, tube_shift_px, tube_tilt_deg, blur_px``); with a
temperature log also ``T_pile_C`` (``T_air_C``), and ``cycle``, ``phase``
when cycles can be segmented. The table's ``attrs`` hold the reference tube
geometry and calibration (also written to ``heights.json`` by the CLI).

A frame that cannot be read, or whose size differs from the series' (the
size most of its frames have), is a flagged row naming why; the series goes
on.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ftlab.errors import InputError
from ftlab.imaging.interfaces import DetectOptions, measure_interfaces
from ftlab.imaging.io import decode, frame_times, open_frames, read_temperature, temperature_at
from ftlab.imaging.tube import calibration, detect_tube, manual_tube, track_tube

COLUMNS = ["frame", "file", "time_s", "grain_row_px", "water_row_px", "h_grain_mm", "h_water_mm",
           "frame_ok", "frame_flag", "grain_ok", "grain_flag", "water_ok", "water_flag",
           "grain_roughness_px", "grain_err_px", "grain_cols_frac", "grain_contrast",
           "water_err_px", "water_curvature", "water_contact_left_px", "water_contact_right_px",
           "water_contrast", "axis_col_px", "grain_note", "water_note",
           "tube_tracked", "tube_shift_px", "tube_tilt_deg", "blur_px", "grain_err_mm", "water_err_mm", "grain_clutter_frac",
           "grain_top_px", "grain_top_flag", "bead_px_est", "bead_px_match", "bead_px_snr", "bead_px_flag",
           "grain_row_kept_px", "grain_row_source"]

#: share of the accepted frames (``grain_ok``) that must have ``grain_top_px`` for ``grain_row_px`` to be
#: the whole-width bed top over the series (docs/imaging.md, "The bed-top height")
MIN_WHOLE_WIDTH_FRAC = 0.5


def _worker(args):
    raw, reason, geom, opts, shape, track = args
    img, why = (None, reason) if reason else decode(raw)
    if img is None:
        return None, why
    if shape is not None and img.shape != shape:
        return None, (f"size {img.shape[1]}x{img.shape[0]} differs from the series' {shape[1]}x{shape[0]} "
                      "(the size most of its frames have)")
    try:
        if track:
            geom, info = track_tube(img, geom)
        else:
            info = dict(tube_tracked=False, tube_shift_px=0.0, tube_tilt_deg=geom.tilt_deg, blur_px=float("nan"))
        return {**measure_interfaces(img, geom, opts, blur_px=info["blur_px"], camera_dx_px=info["tube_shift_px"]),
                **info}, ""
    except (ValueError, IndexError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # one odd frame must not stop the series: it becomes a flagged row
        return None, f"detector error: {type(exc).__name__}: {exc}"


def _init_worker():
    import cv2

    cv2.setNumThreads(1)


BATCH = 64  # frames held in memory at a time


def process_frames(frames, *, times=None, fps: float | None = None, temperature=None,
                   mm_per_px: float | None = None, tube_outer_mm: float | None = None,
                   inner_cols: tuple[float, float] | None = None, axis_col: float | None = None,
                   vertical_scale: float = 1.0, h_grain0_mm: float | None = None,
                   h_water0_mm: float | None = None, options: DetectOptions | None = None,
                   segment: bool = True, workers: int = 1, progress: bool = False, track: bool = True,
                   bead_mm: float | None = None, **detect_kw):
    """Measure both interfaces in every frame of a series.

    Parameters
    ----------
    frames : path, list of paths, or list of arrays
        A folder of PNG/TIFF frames (sorted by name), a video file, an explicit
        list of files, or in-memory uint8/uint16 arrays.
    times : path or sequence, optional
        CSV ``file,time_s`` or one time (s) per frame; else ``fps``; else file
        modification times.
    fps : float, optional
    temperature : path or DataFrame, optional
        Log ``time_s, T_pile_C[, T_air_C]``, interpolated at the frame times.
    mm_per_px : float, optional
        Scale (mm/px). Or ``tube_outer_mm``: the tube's outer diameter, whose
        image width then gives the scale. One of the two is required.
    inner_cols, axis_col : optional
        Set the tube by hand (no tilt) instead of detecting it.
    vertical_scale : float
        Ratio of the vertical to the horizontal scale on the tube axis (1 for
        a telecentric lens; see docs/imaging.md for refraction and perspective).
    h_grain0_mm, h_water0_mm : float, optional
        Absolute heights of the reference frame's interfaces; heights are
        relative to the reference frame otherwise.
    options : DetectOptions, optional
        Detector settings; keyword arguments (``col_step=2``, ...) override them.
    segment : bool
        Add ``cycle`` and ``phase`` where cycles can be segmented.
    workers : int
        Processes decoding and measuring frames in parallel.
    progress : bool
        tqdm bar on stderr.
    track : bool
        Re-locate the tube's outer walls in every frame (camera drift and
        roll; :func:`ftlab.imaging.tube.track_tube`); off with a hand-set tube.
    bead_mm : float, optional
        The beads' diameter (mm): the bead size in px for ``grain_top_px`` is
        then ``bead_mm`` / the scale, instead of ``bead_px`` (which must then
        be left at its default); the size every lab knows, where the frame's
        texture may not tell it (``bead_px_flag``).

    Returns
    -------
    pandas.DataFrame
        The heights table (columns above); ``df.attrs`` holds ``tube``,
        ``mm_per_px``, ``calibration``, ``reference_frame``.
    """
    import pandas as pd

    if bead_mm is not None:
        if not (math.isfinite(bead_mm) and bead_mm > 0):
            raise InputError(f"--bead-mm {bead_mm}: expected the beads' diameter in mm (> 0)")
        if "bead_px" in detect_kw or (options is not None and options.bead_px is not None):
            raise InputError("--bead-mm and --bead-px both give the bead size: give one")
    opts = _options(options, detect_kw)
    if not vertical_scale > 0:
        raise InputError(f"vertical_scale={vertical_scale}: expected a positive ratio")
    for flag, v in (("--h-grain0-mm", h_grain0_mm), ("--h-water0-mm", h_water0_mm)):
        if v is not None and not math.isfinite(v):
            raise InputError(f"{flag} {v}: expected a finite height (mm)")
    src = open_frames(frames)
    t = frame_times(src, times, fps)
    log = None
    if temperature is not None:
        log = temperature if isinstance(temperature, pd.DataFrame) else read_temperature(temperature)
    geom, shape = _reference(src, inner_cols, axis_col)
    mpp, how = calibration(geom, mm_per_px, tube_outer_mm)
    if bead_mm is not None:
        from dataclasses import replace

        opts = replace(opts, bead_px=float(bead_mm) / mpp)
    jobs = ((raw, reason, geom, opts, shape, track and inner_cols is None) for raw, reason in src.iter_raw())
    df = _table(src, t, _measure_all(jobs, len(src), workers, progress))
    _series_checks(df)
    grain_row = _whole_width(df)
    scale_v = mpp * vertical_scale / math.cos(math.atan(geom.slope))  # mm per image row along the tube axis
    ref_frame = _heights(df, scale_v, h_grain0_mm, h_water0_mm)
    if log is not None:
        for c, v in temperature_at(log, df["time_s"].to_numpy()).items():
            df[c] = v
    df = df[COLUMNS + [c for c in df.columns if c not in COLUMNS]]
    df.attrs.update(tube=geom.as_dict(), tilt_deg=geom.tilt_deg, mm_per_px=mpp, calibration=how,
                    vertical_scale=vertical_scale, reference_frame=ref_frame, grain_row=grain_row,
                    h_grain0_mm=h_grain0_mm, h_water0_mm=h_water0_mm,
                    options={k: getattr(opts, k) for k in DetectOptions.__dataclass_fields__})
    if segment:
        _segment(df)
    return df


def _options(options, detect_kw) -> DetectOptions:
    opts = options or DetectOptions()
    if detect_kw:
        from dataclasses import replace

        bad = [k for k in detect_kw if k not in DetectOptions.__dataclass_fields__]
        if bad:
            raise InputError(f"process_frames: unknown option {bad[0]!r}")
        opts = replace(opts, **detect_kw)
    return opts


def median3(a, b, c):
    """The pixel-wise median of three images by min/max, without sorting: np.median's value exactly (its
    dtype too), at 2-4 % of its cost (float32, AMD EPYC: 3.4 ms against 83 ms at 1280x1024)."""
    return np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))


def _reference(src, inner_cols, axis_col):
    """The series' frame size (its frames' majority) and the tube found on the
    median of its first three readable frames of that size (or set by hand)."""
    shape = src.majority_shape()
    first_reason = ""
    ref_imgs = []
    for raw, reason in src.iter_raw():
        img, why = (None, reason) if reason else decode(raw)
        if img is None:
            first_reason = first_reason or why
            continue
        if shape is None:
            shape = img.shape
        if img.shape == shape:
            ref_imgs.append(img)
        if len(ref_imgs) >= 3:
            break
    if not ref_imgs:
        raise InputError(f"{src.names[0]}: no frame of the series could be read ({first_reason})")
    if inner_cols is not None:
        return manual_tube(shape[1], shape[0], inner_cols, axis_col), shape
    if len(ref_imgs) == 3:
        ref = median3(*ref_imgs)
    else:
        ref = np.median(np.stack(ref_imgs), axis=0) if len(ref_imgs) > 1 else ref_imgs[0]
    return detect_tube(ref, name=src.names[0]), shape


def _measure_all(jobs, n, workers, progress):
    """(result, reason) per frame, in order; in a process pool when workers > 1."""
    bar = _progress(n, progress)
    results = []
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, initializer=_init_worker) as ex:
            while True:
                batch = [j for _, j in zip(range(BATCH), jobs)]
                if not batch:
                    break
                for r in ex.map(_worker, batch, chunksize=max(1, len(batch) // (4 * workers))):
                    results.append(r)
                    bar.update(1)
    else:
        for j in jobs:
            results.append(_worker(j))
            bar.update(1)
    bar.close()
    return results


def _table(src, t, results):
    """One row per frame; unreadable frames flagged with their reason."""
    import pandas as pd

    rows = []
    for i, (res, why) in enumerate(results):
        row = dict(frame=i, file=src.names[i], time_s=float(t[i]))
        if res is None:
            row.update(frame_ok=False, frame_flag=why, grain_ok=False, grain_flag="unreadable_frame",
                       water_ok=False, water_flag="unreadable_frame")
        else:
            row.update(frame_ok=True, frame_flag="", **res)
        rows.append(row)
    df = pd.DataFrame(rows)
    for c in COLUMNS:
        if c not in df:
            df[c] = np.nan
    for c in ("grain_note", "water_note"):
        df[c] = df[c].fillna("").astype(str)
    df["tube_tracked"] = df["tube_tracked"].fillna(False).astype(bool)
    return df


def _heights(df, scale_v, h_grain0_mm, h_water0_mm) -> dict:
    """h_*_mm relative to the first good frame (or absolute), *_err_mm; the reference frames."""
    ref_frame = {}
    for name in ("grain", "water"):
        df[f"{name}_err_mm"] = df[f"{name}_err_px"] * scale_v
    for name, h0 in (("grain", h_grain0_mm), ("water", h_water0_mm)):
        good = df[f"{name}_ok"].astype(bool) & df[f"{name}_row_px"].notna()
        if good.any():
            k = int(np.flatnonzero(good.to_numpy())[0])
            r0 = float(df[f"{name}_row_px"].iloc[k])
            ref_frame[name] = k
            df[f"h_{name}_mm"] = (r0 - df[f"{name}_row_px"]) * scale_v + (h0 or 0.0)
        else:
            warnings.warn(f"no frame has a good {name} interface; h_{name}_mm left empty", stacklevel=3)
            df[f"h_{name}_mm"] = np.nan
    return ref_frame


def _segment(df):
    from ftlab.imaging.cycles import segment_cycles

    try:
        cyc, phase, how_seg = segment_cycles(df)
        df["cycle"] = cyc
        df["phase"] = phase
        df.attrs["segmentation"] = how_seg
    except InputError as exc:
        df.attrs["segmentation"] = f"none ({exc})"


def _flag(df, mask, name, reason):
    mask = mask & df["frame_ok"].astype(bool).to_numpy()
    if not mask.any():
        return
    ok = df[f"{name}_ok"].to_numpy(bool).copy()
    flags = df[f"{name}_flag"].fillna("").astype(str).to_numpy(object)
    for i in np.flatnonzero(mask):
        flags[i] = f"{flags[i]};{reason}" if flags[i] else reason
        ok[i] = False
    df[f"{name}_ok"] = ok
    df[f"{name}_flag"] = flags


def _series_checks(df, min_rel_contrast: dict | None = None):
    """Flags that need the whole series: an interface whose contrast falls well
    below the series' median (cloudy ice, fogging, a light failure), a bed
    top much rougher than usual (cracks, bubbles, debris on it)."""
    rel = min_rel_contrast or {"grain": 0.6, "water": 0.4}
    good = df["frame_ok"].astype(bool).to_numpy()
    if good.sum() < 3:
        return
    for name, f in rel.items():
        c = df[f"{name}_contrast"].to_numpy(float)
        med = np.nanmedian(c[good]) if np.isfinite(c[good]).any() else np.nan
        if np.isfinite(med) and med > 0:
            with np.errstate(invalid="ignore"):
                _flag(df, c < f * med, name, "contrast_drop")
    r = df["grain_roughness_px"].to_numpy(float)
    if np.isfinite(r[good]).any():
        med = np.nanmedian(r[good])
        with np.errstate(invalid="ignore"):
            _flag(df, r > 2.5 * med + 1.0, "grain", "roughness_jump")


def _whole_width(df) -> dict:
    """``grain_row_px`` as DESIGN.md's bed top over the whole inner width, consistently over the series.

    The detector's per-frame ``grain_row_px`` (the mean over the kept columns) moves to
    ``grain_row_kept_px``. When at least ``MIN_WHOLE_WIDTH_FRAC`` of the accepted frames (``grain_ok``)
    have ``grain_top_px``, ``grain_row_px`` is ``grain_top_px`` where it exists (``grain_row_source`` =
    ``whole_width``) and elsewhere the kept-column mean plus the series' median of ``grain_top_px`` −
    kept over the accepted frames that have both (``whole_width_offset``; its ``grain_err_px`` gets the
    offsets' sd added in quadrature), so the column has no jump between the two sources. At least two
    frames must give the offset (one has no spread, so a filled frame would have no error bar).
    Otherwise ``grain_row_px`` stays the kept-column mean, unchanged (``kept_columns``). Returns the
    summary (``df.attrs["grain_row"]``: the source, the frame counts, the offset and its sd, px).
    """
    kept = df["grain_row_px"].to_numpy(float).copy()
    top = df["grain_top_px"].to_numpy(float)
    acc = df["grain_ok"].fillna(False).to_numpy(bool) & np.isfinite(kept)
    both = acc & np.isfinite(top)
    n_acc, n_top = int(acc.sum()), int(both.sum())
    df["grain_row_kept_px"] = kept
    src = np.where(np.isfinite(kept), "kept_columns", "").astype(object)
    info = dict(source="kept_columns", frames_accepted=n_acc, frames_whole_width=n_top,
                min_whole_width_frac=MIN_WHOLE_WIDTH_FRAC, offset_px=None, offset_sd_px=None, offset_mad_sd_px=None,
                frames_offset=0)
    if n_top < 2 or n_top < MIN_WHOLE_WIDTH_FRAC * n_acc:  # one offset has no spread: no error bar to carry
        df["grain_row_source"] = src
        return info
    off = top[both] - kept[both]
    med = float(np.median(off))
    mad_sd = float(1.4826 * np.median(np.abs(off - med)))
    # the spread a filled frame's offset may have: the offsets' sd (not the MAD's: their tail, a column whose
    # kept read jumps between frames, is what a filled frame can carry too); unknown from one frame
    sd = float(np.std(off, ddof=1))
    row = kept + med
    err = df["grain_err_px"].to_numpy(float).copy()
    fill = np.isfinite(kept) & ~np.isfinite(top)
    err[fill] = np.hypot(err[fill], sd)
    src[fill] = "whole_width_offset"
    direct = np.isfinite(top)
    row[direct] = top[direct]
    src[direct] = "whole_width"
    df["grain_row_px"] = row
    df["grain_err_px"] = err
    df["grain_row_source"] = src
    info.update(source="whole_width", offset_px=med, offset_sd_px=sd, offset_mad_sd_px=mad_sd,
                frames_offset=int(fill.sum()))
    return info


def _progress(n, on):
    import sys

    from tqdm.auto import tqdm

    return tqdm(total=n, desc="frames", file=sys.stderr, disable=not on)
