"""Figures of the imaging stage: the paper's Fig. 2 (bottom) and overlays."""
from __future__ import annotations

import numpy as np


def plot_time_series(heights_df, cycle=None, ax=None):
    """Temperature, water height and grain height against time (Fig. 2, bottom).

    Parameters
    ----------
    heights_df : DataFrame
        The heights table (``time_s``, ``h_grain_mm``, ``h_water_mm``, quality
        columns, optional ``T_pile_C``/``T_air_C`` and ``cycle``).
    cycle : int, optional
        Draw only this cycle (needs the ``cycle`` column).
    ax : matplotlib Axes, optional
        Where to draw the heights; the temperature goes on a twin axis.

    Returns
    -------
    matplotlib Axes (the heights axis). Flagged frames are drawn as crosses.
    """
    import matplotlib.pyplot as plt

    df = heights_df
    if cycle is not None:
        if "cycle" not in df:
            raise ValueError("plot_time_series: cycle given but the table has no 'cycle' column")
        df = df[df["cycle"] == cycle]
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    t = df["time_s"].to_numpy(float)
    scale, unit = (3600.0, "h") if np.nanmax(t) - np.nanmin(t) > 7200 else (60.0, "min")
    t = t / scale
    for col, name, colour in (("h_water_mm", "water", "tab:blue"), ("h_grain_mm", "grain", "tab:brown")):
        if col not in df:
            continue
        ok = df[col.replace("h_", "").replace("_mm", "") + "_ok"].astype(bool).to_numpy()
        h = df[col].to_numpy(float)
        ax.plot(t[ok], h[ok], ".-", color=colour, ms=3, lw=0.8, label=f"{name} height")
        if (~ok).any():
            ax.plot(t[~ok], h[~ok], "x", color=colour, ms=5, label=f"{name}: flagged")
    ax.set_xlabel(f"time ({unit})")
    ax.set_ylabel("height change (mm)")
    ax.legend(loc="upper left", fontsize=8)
    if "T_pile_C" in df and np.isfinite(df["T_pile_C"]).any():
        ax2 = ax.twinx()
        ax2.plot(t, df["T_pile_C"], "-", color="tab:red", lw=1, label="T pile")
        if "T_air_C" in df:
            ax2.plot(t, df["T_air_C"], ":", color="tab:red", lw=0.8, label="T air")
        ax2.axhline(0.0, color="grey", lw=0.5)
        ax2.set_ylabel("temperature (°C)")
        ax2.legend(loc="upper right", fontsize=8)
    return ax


def plot_overlay(frame_path_or_array, heights_row, ax=None, tube=None):
    """A frame with the detected interfaces drawn on it.

    Parameters
    ----------
    frame_path_or_array : path or ndarray
    heights_row : mapping (a row of the heights table)
        ``grain_row_px``, ``water_row_px``, contact rows, ``axis_col_px``.
    ax : matplotlib Axes, optional
    tube : dict, optional
        Tube geometry (``heights_df.attrs['tube']``) to draw the walls.

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt

    from ftlab.imaging.io import decode, read_frame

    if isinstance(frame_path_or_array, np.ndarray):
        img, why = decode(frame_path_or_array) if frame_path_or_array.dtype != np.float32 else (frame_path_or_array, "")
    else:
        img, why = read_frame(frame_path_or_array)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 6))
    if img is None:
        ax.text(0.5, 0.5, f"unreadable frame: {why}", ha="center", transform=ax.transAxes)
        return ax
    H, W = img.shape
    ax.imshow(img, cmap="gray", vmin=0, vmax=float(np.percentile(img, 99.5)) or 1.0)
    r = dict(heights_row)
    if tube:
        y = np.array([0, H - 1], float)
        for k in ("outer_left", "outer_right", "inner_left", "inner_right"):
            ax.plot(tube[k] + tube["slope"] * (y - tube["yc"]), y, "-", color="yellow", lw=0.6)
    g = r.get("grain_row_px", np.nan)
    if np.isfinite(g):
        ok = bool(r.get("grain_ok", True))
        ax.axhline(g, color="lime" if ok else "red", lw=1,
                   label=f"bed top {g:.2f} px" + ("" if ok else f" ({r.get('grain_flag')})"))
    w = r.get("water_row_px", np.nan)
    if np.isfinite(w):
        ok = bool(r.get("water_ok", True))
        ax.plot([r.get("axis_col_px", W / 2)], [w], "+", color="cyan" if ok else "red", ms=14, mew=1.5,
                label=f"meniscus apex {w:.2f} px" + ("" if ok else f" ({r.get('water_flag')})"))
        for side in ("left", "right"):
            c = r.get(f"water_contact_{side}_px", np.nan)
            if np.isfinite(c) and tube:
                x = tube[f"inner_{side}"] + tube["slope"] * (c - tube["yc"])
                ax.plot([x], [c], "o", mfc="none", color="cyan", ms=6)
    ax.set_xlim(0, W - 1)
    ax.set_ylim(H - 1, 0)
    ax.legend(loc="lower right", fontsize=8)
    return ax
