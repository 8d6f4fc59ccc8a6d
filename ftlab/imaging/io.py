"""Reading frames, frame times and the temperature log.

Frames: a folder of PNG/TIFF files (8-, 12- or 16-bit, grey or colour,
sorted by name), an explicit list of paths, a list of arrays, or a video
file. A multi-page TIFF (a stack, as Fiji and many lab cameras save) gives
one frame per page, named ``stack.tif#0``, ``stack.tif#1``, ... A frame that
cannot be decoded is not an error of the series: :func:`read_frame` returns
``(None, reason)`` and the series goes on with a flagged row.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ftlab.errors import InputError
from ftlab.tables import read_table

IMAGE_EXT = (".png", ".tif", ".tiff")
VIDEO_EXT = (".avi", ".mp4", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".wmv")


@dataclass(frozen=True)
class FrameSource:
    """What :func:`open_frames` found: names (for the ``file`` column), paths
    (None for in-memory arrays or video frames) and the reader."""

    names: tuple[str, ...]
    paths: tuple[Path | None, ...]
    video: Path | None = None
    arrays: tuple | None = None
    fps: float | None = None
    pages: tuple[int | None, ...] | None = None  #: page of a multi-page TIFF per frame (None: the whole file)

    def __len__(self) -> int:
        return len(self.names)

    def majority_shape(self) -> tuple[int, int] | None:
        """(rows, columns) most frames have, read from the headers (PNG, TIFF)
        or the arrays without decoding; None when it cannot be told that way."""
        from collections import Counter

        if self.arrays is not None:
            shapes = [np.shape(a)[:2] for a in self.arrays]
        elif self.video is not None:
            return None
        else:
            shapes = [s for s in (_header_shape(p, pg) for p, pg in zip(self.paths, self._pages())) if s]
        return Counter(shapes).most_common(1)[0][0] if shapes else None

    def _pages(self):
        return self.pages if self.pages is not None else (None,) * len(self.names)

    def iter_raw(self) -> Iterator[tuple[object, str]]:
        """Yield (raw, reason): raw bytes of a file, an array, or None."""
        if self.arrays is not None:
            for a in self.arrays:
                yield a, ""
            return
        if self.video is not None:
            import cv2

            cap = cv2.VideoCapture(str(self.video))
            try:
                for _ in self.names:
                    ok, img = cap.read()
                    yield (img if ok else None), ("" if ok else "video frame could not be decoded")
            finally:
                cap.release()
            return
        stack = None  # the multi-page TIFF being read, kept open over its pages
        try:
            for p, page in zip(self.paths, self._pages()):
                if page is None:
                    try:
                        yield p.read_bytes(), ""
                    except OSError as exc:
                        yield None, f"cannot read file ({exc.strerror or exc})"
                    continue
                if stack is None or stack[0] != p:
                    if stack is not None:
                        stack[1].close()
                    stack = (p, _open_tiff(p))
                yield _tiff_page(stack[1], page)
        finally:
            if stack is not None:
                stack[1].close()


def _open_tiff(path):
    import tifffile

    return tifffile.TiffFile(path)


def _tiff_page(tf, i) -> tuple[object, str]:
    """One page of an open TIFF as an array (colour pages in OpenCV's BGR order)."""
    try:
        a = tf.pages[i].asarray()
    except (ValueError, OSError, IndexError, RuntimeError) as exc:
        return None, f"TIFF page {i} could not be decoded ({exc})"
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = np.ascontiguousarray(a[..., 2::-1])
    return a, ""


def tiff_pages(path) -> int:
    """Number of pages (frames) of a TIFF file; 1 when it cannot be told (the
    decoder then reports the problem for that frame)."""
    try:
        import tifffile

        with tifffile.TiffFile(path) as tf:
            return len(tf.pages)
    except (ValueError, OSError, IndexError, RuntimeError, KeyError):
        return 1


def _header_shape(path, page):
    """(rows, columns) from a PNG or TIFF header; None when it cannot be told."""
    try:
        if path.suffix.lower() == ".png":
            with open(path, "rb") as f:
                h = f.read(24)
            if len(h) == 24 and h[:8] == b"\x89PNG\r\n\x1a\n" and h[12:16] == b"IHDR":
                return int.from_bytes(h[20:24], "big"), int.from_bytes(h[16:20], "big")
            return None
        import tifffile

        with tifffile.TiffFile(path) as tf:
            return tuple(tf.pages[page or 0].shape[:2])
    except (ValueError, OSError, IndexError, RuntimeError, KeyError):
        return None


def _stack_source(paths) -> "FrameSource":
    names, ps, pages = _expand_stacks(paths)
    return FrameSource(names, ps, pages=pages if any(pg is not None for pg in pages) else None)


def _expand_stacks(paths) -> tuple[tuple[str, ...], tuple, tuple]:
    """Names, paths and pages with each multi-page TIFF opened into its pages."""
    names, ps, pages = [], [], []
    for p in paths:
        n = tiff_pages(p) if p.suffix.lower() in (".tif", ".tiff") else 1
        if n > 1:
            names += [f"{p.name}#{i}" for i in range(n)]
            ps += [p] * n
            pages += list(range(n))
        else:
            names.append(p.name)
            ps.append(p)
            pages.append(None)
    return tuple(names), tuple(ps), tuple(pages)


def _quiet_cv2():
    import cv2

    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    except AttributeError:  # pragma: no cover - older OpenCV
        pass
    return cv2


def open_frames(frames) -> FrameSource:
    """Resolve ``frames`` (folder, video file, list of paths or of arrays).

    Raises
    ------
    InputError
        Empty folder, no PNG/TIFF in it, missing path, unknown file type.
    """
    if isinstance(frames, np.ndarray) and frames.ndim in (3, 4) and frames.dtype != object:
        frames = list(frames)
    if isinstance(frames, (list, tuple)) and frames and isinstance(frames[0], np.ndarray):
        return FrameSource(tuple(f"array#{i}" for i in range(len(frames))), (None,) * len(frames),
                           arrays=tuple(frames))
    if isinstance(frames, (list, tuple)):
        if not frames:
            raise InputError("frames: the list of frames is empty")
        paths = tuple(Path(p) for p in frames)
        for p in paths:
            if not p.exists():
                raise InputError(f"{p}: frame file not found")
        return _stack_source(paths)
    p = Path(frames)
    if not p.exists():
        raise InputError(f"{p}: not found (expected a folder of PNG/TIFF frames or a video file)")
    if p.is_dir():
        files = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXT)
        if not files:
            others = sorted(q.name for q in p.iterdir())[:5]
            raise InputError(
                f"{p}: no PNG/TIFF frames in this folder (found {len(list(p.iterdir()))} entries"
                + (f", e.g. {', '.join(others)}" if others else "") + ")"
            )
        return _stack_source(files)
    if p.suffix.lower() in VIDEO_EXT:
        cv2 = _quiet_cv2()
        cap = cv2.VideoCapture(str(p))
        if not cap.isOpened():
            raise InputError(f"{p}: the video could not be opened (unsupported codec or corrupt file)")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS)) or None
        cap.release()
        if n <= 0:
            raise InputError(f"{p}: the video holds no frames")
        return FrameSource(tuple(f"{p.name}#{i}" for i in range(n)), (None,) * n, video=p, fps=fps)
    if p.suffix.lower() in IMAGE_EXT:
        return _stack_source([p])
    raise InputError(f"{p}: unknown file type {p.suffix!r}; expected a folder of PNG/TIFF frames or a video "
                     f"({', '.join(VIDEO_EXT)})")


def decode(raw) -> tuple[np.ndarray | None, str]:
    """Decode raw bytes (or take an array) into a float32 grey image in [0, 1].

    Colour frames are converted with OpenCV's luma weights; 8-bit frames are
    divided by 255, 16-bit by 65535 (every later threshold is relative to a
    measured contrast, so a 12-bit camera in a 16-bit container is fine).
    Returns ``(None, reason)`` for anything else.
    """
    cv2 = _quiet_cv2()
    if raw is None:
        return None, "no data"
    if isinstance(raw, (bytes, bytearray)):
        if len(raw) == 0:
            return None, "empty file"
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            return None, "corrupt or truncated image (could not be decoded)"
    else:
        img = np.asarray(raw)
    if img.dtype not in (np.uint8, np.uint16):
        return None, f"unsupported pixel type {img.dtype} (expected 8- or 16-bit integers)"
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[..., :3]
        if img.shape[2] != 3:
            return None, f"unsupported channel count {img.shape[2]}"
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim != 2:
        return None, f"unsupported image shape {img.shape}"
    if min(img.shape) < 32:
        return None, f"image too small ({img.shape[1]}x{img.shape[0]} px)"
    scale = 1.0 / (255.0 if img.dtype == np.uint8 else 65535.0)
    return img.astype(np.float32) * np.float32(scale), ""


def read_frame(path) -> tuple[np.ndarray | None, str]:
    """Read one frame file -> (float32 grey image in [0, 1], "") or (None, reason)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        return None, f"cannot read file ({exc.strerror or exc})"
    return decode(raw)


def _numeric(df, col, path):
    import pandas as pd

    v = pd.to_numeric(df[col], errors="coerce")
    bad = v.isna() & df[col].notna()
    if bad.any() or v.isna().all():
        i = int(np.flatnonzero(bad.to_numpy() | v.isna().to_numpy())[0])
        raise InputError(f"{path}: column '{col}' row {i + 2}: expected a number, got {df[col].iloc[i]!r}")
    return v.to_numpy(float)


def frame_times(source: FrameSource, times=None, fps: float | None = None) -> np.ndarray:
    """Time (s) of each frame: from a CSV ``file,time_s`` (matched by file
    name), from ``fps`` (frame / fps), from a video's own rate, or else from
    the files' modification times relative to the first frame.

    ``times`` may also be a sequence of numbers, one per frame.
    """
    n = len(source)
    if times is not None and not isinstance(times, (str, os.PathLike)):
        t = np.asarray(times, float)
        if t.shape != (n,):
            raise InputError(f"times: expected {n} values (one per frame), got shape {t.shape}")
        return t
    if times is not None:
        df = read_table(times, ("file", "time_s"), "a frame times table")
        t = _numeric(df, "time_s", times)
        lut = {}
        for f, v in zip(df["file"].astype(str), t):
            lut[Path(f.strip()).name] = v
        out = np.empty(n)
        for i, name in enumerate(source.names):
            if name not in lut:
                raise InputError(f"{times}: no row for frame file '{name}' in column 'file' "
                                 f"({len(lut)} rows, e.g. '{next(iter(lut))}')")
            out[i] = lut[name]
        return out
    if fps is not None:
        if not fps > 0:
            raise InputError(f"--fps {fps}: expected a positive frame rate")
        return np.arange(n) / float(fps)
    if source.video is not None and source.fps:
        return np.arange(n) / source.fps
    if all(p is not None for p in source.paths):
        m = np.array([os.stat(p).st_mtime for p in source.paths])
        warnings.warn("frame times taken from file modification times (give --times or --fps to be exact)",
                      stacklevel=2)
        return m - m[0]
    return np.arange(n, dtype=float)


def read_temperature(path):
    """Temperature log ``time_s, T_pile_C[, T_air_C]`` -> DataFrame sorted by time."""
    df = read_table(path, ("time_s", "T_pile_C"), "a temperature table")
    import pandas as pd

    out = pd.DataFrame({"time_s": _numeric(df, "time_s", path), "T_pile_C": _numeric(df, "T_pile_C", path)})
    if "T_air_C" in df.columns:
        out["T_air_C"] = _numeric(df, "T_air_C", path)
    return out.sort_values("time_s", kind="stable").reset_index(drop=True)


def temperature_at(log, t) -> dict:
    """Temperatures interpolated (linearly) at times ``t``; NaN outside the log
    (with a warning), so a frame is never given an extrapolated value."""
    t = np.asarray(t, float)
    out = {}
    lo, hi = float(log["time_s"].iloc[0]), float(log["time_s"].iloc[-1])
    outside = (t < lo) | (t > hi)
    if outside.any():
        warnings.warn(f"temperature log covers {lo:g}..{hi:g} s; {int(outside.sum())} frame(s) outside get NaN",
                      stacklevel=2)
    for c in ("T_pile_C", "T_air_C"):
        if c in log:
            v = np.interp(t, log["time_s"].to_numpy(), log[c].to_numpy())
            v[outside] = np.nan
            out[c] = v
    return out
