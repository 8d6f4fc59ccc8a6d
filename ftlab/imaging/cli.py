"""``ftlab images process | cycles | synth`` (light: only argparse at import)."""
from __future__ import annotations

import argparse


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where there is none (None, off)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def _bead_px(text: str):
    """--bead-px: 'auto', 'none' (None) or a diameter in px."""
    if text.lower() in ("auto", "none"):
        return None if text.lower() == "none" else "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a bead diameter in px, 'auto' or 'none'") from None


def _bead_size(args) -> dict:
    """process_frames' bead size: --bead-px (its default 'auto' only without --bead-mm) and --bead-mm;
    process_frames refuses the two together."""
    kw = {"bead_mm": args.bead_mm}
    if args.bead_mm is None or args.bead_px_given:
        kw["bead_px"] = args.bead_px
    return kw


class _BeadPx(argparse.Action):
    """--bead-px that remembers it was given (its default 'auto' is not a choice the user made)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.bead_px_given = True


def register(subparsers) -> None:
    p = subparsers.add_parser("images", help="frames of the back-lit tube -> heights -> eta(n)")
    sub = p.add_subparsers(dest="images_command", metavar="ACTION")

    fmt = _Help
    q = sub.add_parser("process", help="measure the bed top and meniscus in every frame -> heights.csv",
                       formatter_class=fmt)
    q.add_argument("frames", help="folder of PNG/TIFF frames (sorted by name; a multi-page TIFF gives one frame "
                                  "per page), a TIFF stack, or a video file")
    q.add_argument("--out", required=True, help="heights.csv to write")
    cal = q.add_mutually_exclusive_group()
    cal.add_argument("--mm-per-px", type=float, help="image scale, mm per pixel")
    cal.add_argument("--tube-outer-mm", type=float, help="outer diameter of the tube (mm): gives the scale")
    tm = q.add_mutually_exclusive_group()
    tm.add_argument("--times", help="CSV with columns file,time_s")
    tm.add_argument("--fps", type=float, help="frame rate (frames per second)")
    q.add_argument("--temperature", help="CSV log time_s,T_pile_C[,T_air_C]")
    q.add_argument("--inner-cols", type=float, nargs=2, metavar=("LEFT", "RIGHT"),
                   help="inner wall columns (px): set the tube by hand instead of detecting it")
    q.add_argument("--axis-col", type=float, help="tube axis column (px), with --inner-cols")
    q.add_argument("--vertical-scale", type=float, default=1.0,
                   help="vertical/horizontal scale ratio on the axis (see docs/imaging.md)")
    q.add_argument("--h-grain0-mm", type=float, help="absolute bed height of the first frame (mm)")
    q.add_argument("--h-water0-mm", type=float, help="absolute water height of the first frame (mm)")
    q.add_argument("--col-step", type=int, default=1, help="use every n-th column (faster, noisier)")
    q.add_argument("--subpixel", choices=("gauss", "parabola", "centroid"), default="gauss",
                   help="sub-pixel edge estimator (docs/imaging.md compares them)")
    q.add_argument("--smooth-px", type=float, default=1.0, help="Gaussian smoothing (px) before the derivative")
    q.set_defaults(bead_px_given=False)
    q.add_argument("--bead-px", type=_bead_px, default="auto", action=_BeadPx,
                   help="bead diameter (px), 'auto' (estimated in every frame from the bed's texture: bead_px_est) "
                        "or 'none': report grain_top_px, the bed top over the whole inner width, the wall columns "
                        "read and the edge bias taken off; empty with grain_top_flag where the top is smoother than "
                        "a 3-D bed's or the estimate is unsure (docs/imaging.md, 'Rough bed tops'); when at least half "
                        "the accepted frames have it, grain_row_px (and h_grain_mm) follow it: grain_row_source")
    q.add_argument("--bead-mm", type=float, metavar="D",
                   help="the beads' diameter (mm): the bead size in px is D / the scale, instead of --bead-px "
                        "(the size you know, where the frame's texture cannot tell it: bead_px_flag)")
    q.add_argument("--roi-rows", type=int, nargs=2, metavar=("TOP", "BOTTOM"),
                   help="search only these rows (default: the whole frame)")
    q.add_argument("--no-track", action="store_true",
                   help="use the first frames' tube for every frame (no per-frame drift/roll tracking)")
    q.add_argument("--workers", type=int, default=1, help="processes decoding and measuring frames")
    q.add_argument("--plot", action="store_true", help="also draw the time series and overlays (PNG)")
    q.add_argument("--overlay-frames", default="0,-1", help="frames to overlay with --plot")
    q.add_argument("--force", action="store_true", help="overwrite an existing output")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_process)

    c = sub.add_parser("cycles", help="heights.csv -> eta per freeze-thaw cycle (eta.csv)", formatter_class=fmt,
                       description="eta per cycle from the end-of-thaw plateaus. The absolute bed height comes "
                                   "from --h0-mm, or from --grain-mass-g with --eta0 (H0 = M / (rho A eta0)); "
                                   "give at least one of --eta0 and --grain-mass-g.")
    c.add_argument("heights", help="heights.csv from `ftlab images process`")
    c.add_argument("--out", required=True, help="eta.csv to write")
    c.add_argument("--eta0", type=float, help="packing fraction of the initial state")
    c.add_argument("--grain-mass-g", type=float, help="mass of the beads (g)")
    c.add_argument("--grain-density", type=float, default=2500.0, help="bead density, kg/m^3 (glass)")
    c.add_argument("--h0-mm", type=float, help="absolute initial bed height (mm)")
    c.add_argument("--tube-inner-mm", type=float, default=18.4, help="inner diameter of the tube (mm)")
    c.add_argument("--n-last", type=int, default=3, help="plateau frames averaged per cycle")
    c.add_argument("--thermal-expansion", action="store_true", help="correct eta for thermal expansion")
    c.add_argument("--calib-rel-err", type=float, default=0.005,
                   help="relative error of the mm/px scale, carried into eta_err")
    c.add_argument("--water-tol-mm", type=float, default=0.05,
                   help="water-height change between plateaus flagged as water_loss/water_gain (mm)")
    c.add_argument("--plot", action="store_true", help="also draw eta(n) (PNG)")
    c.add_argument("--force", action="store_true", help="overwrite an existing output")
    c.set_defaults(func=_cycles)

    s = sub.add_parser("synth", help="render a synthetic freeze-thaw series with exact truth", formatter_class=fmt)
    s.add_argument("out", help="output folder")
    e = s.add_mutually_exclusive_group(required=True)
    e.add_argument("--eta", help="comma-separated eta per cycle, cycle 0 first (at least two values)")
    e.add_argument("--law", choices=("loose", "dense"), help="the paper's Mehta fit for that start")
    s.add_argument("--cycles", type=int, default=20, help="cycles with --law")
    s.add_argument("--frames-per-cycle", type=int, default=10, help="frames per freeze-thaw cycle (>= 6)")
    s.add_argument("--size", default="640x512", help="frame size WxH, px (the field of view stays 32 mm wide)")
    s.add_argument("--noise", type=float, default=0.01, help="sensor noise std, relative to the panel level")
    s.add_argument("--blur", type=float, default=0.8, help="Gaussian blur (defocus) sigma, px")
    s.add_argument("--tilt", type=float, default=0.0, help="camera roll, degrees")
    s.add_argument("--drift", type=float, default=0.0, help="camera random walk: std of each frame's step, px")
    s.add_argument("--bit-depth", type=int, choices=(8, 16), default=8, help="bits per pixel")
    s.add_argument("--colour", action="store_true", help="write 3-channel frames (a warm panel)")
    s.add_argument("--jpeg", help="JPEG quality Q, or a range LO-HI drawn per frame, of a lossy round trip "
                                  "(default: none)")
    s.add_argument("--hot-pixels", type=float, default=2e-5, help="fraction of saturated pixels")
    s.add_argument("--wall-bubbles", type=int, default=0, help="air bubbles on the wall, from the first thaw on")
    s.add_argument("--condensation", type=float, default=0.0,
                   help="fraction of the bore above the meniscus covered by droplets, from the first thaw on")
    s.add_argument("--frost", type=float, default=0.0,
                   help="fraction of the tube's silhouette covered by frost on frozen frames")
    s.add_argument("--ice-cloudiness", type=float, default=0.0, help="0 clear .. 1 milky ice on frozen frames")
    s.add_argument("--ice-cracks", type=int, default=0, help="cracks drawn in the ice on frozen frames")
    s.add_argument("--fmt", choices=("png", "tif"), default="png", help="frame file format")
    s.add_argument("--seed", type=int, default=0, help="random seed (same seed, same frames and truth)")
    s.add_argument("--force", action="store_true", help="overwrite a different series in OUT")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_synth)
    from ftlab.imaging.render_run import register_cli as _register_render_run

    _register_render_run(sub)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _check_out(path, force):
    from pathlib import Path

    from ftlab.errors import InputError

    p = Path(path)
    if p.exists() and not force:
        raise InputError(f"{p}: exists; choose another --out or pass --force")
    if p.is_dir():
        raise InputError(f"{p}: is a directory, expected a CSV file name")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def _process(args) -> int:
    import json
    import sys
    import warnings

    from ftlab.imaging.process import process_frames
    from ftlab.provenance import atomic_write_text, versions, write_json

    out = _check_out(args.out, args.force)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = process_frames(args.frames, times=args.times, fps=args.fps, temperature=args.temperature,
                            mm_per_px=args.mm_per_px, tube_outer_mm=args.tube_outer_mm,
                            inner_cols=args.inner_cols, axis_col=args.axis_col,
                            vertical_scale=args.vertical_scale, h_grain0_mm=args.h_grain0_mm,
                            h_water0_mm=args.h_water0_mm, col_step=args.col_step, subpixel=args.subpixel,
                            smooth_px=args.smooth_px, roi_rows=tuple(args.roi_rows) if args.roi_rows else None,
                            **_bead_size(args),
                            workers=args.workers, progress=not args.quiet, track=not args.no_track)
    for w in caught:
        print(f"ftlab: warning: {w.message}", file=sys.stderr)
    atomic_write_text(out, df.to_csv(index=False, float_format="%.6g"))
    meta = dict(df.attrs, frames=str(args.frames), versions=versions())
    write_json(out.with_suffix(".json"), json.loads(json.dumps(meta, default=str)))
    nb_g = int((~df["grain_ok"].astype(bool)).sum())
    nb_w = int((~df["water_ok"].astype(bool)).sum())
    print(f"{out}: {len(df)} frames, {nb_g} with a flagged bed interface, {nb_w} with a flagged meniscus; "
          f"scale {df.attrs['mm_per_px']:.5g} mm/px ({df.attrs['calibration']}), tilt {df.attrs['tilt_deg']:.2f} deg")
    if args.plot:
        _plots(df, out, args)
    return 0


def _plots(df, out, args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ftlab.imaging.io import open_frames
    from ftlab.imaging.plots import plot_overlay, plot_time_series

    fig, ax = plt.subplots(figsize=(7, 6))
    plot_time_series(df, ax=ax)
    fig.savefig(out.with_name(out.stem + "_timeseries.png"), dpi=120, bbox_inches="tight")
    plt.close(fig)
    src = open_frames(args.frames)
    for tok in str(args.overlay_frames).split(","):
        if not tok.strip():
            continue
        i = int(tok) % len(df)
        if src.paths[i] is None:
            continue
        frame = src.paths[i]
        if src.pages is not None and src.pages[i] is not None:  # a page of a TIFF stack
            from ftlab.imaging.io import _open_tiff, _tiff_page

            with _open_tiff(frame) as tf:
                frame, _ = _tiff_page(tf, src.pages[i])
            if frame is None:
                continue
        fig, ax = plt.subplots(figsize=(7, 6))
        plot_overlay(frame, df.iloc[i], ax=ax, tube=df.attrs.get("tube"))
        fig.savefig(out.with_name(f"{out.stem}_overlay_{i:05d}.png"), dpi=120, bbox_inches="tight")
        plt.close(fig)


def _read_heights(path):
    import json
    from pathlib import Path

    from ftlab.tables import read_table

    p = Path(path)
    df = read_table(p, ("time_s", "h_grain_mm", "grain_ok"), "a heights table")
    for col in ("grain_ok", "water_ok"):
        if col in df:
            df[col] = df[col].astype(str).str.lower().isin(["true", "1", "1.0"])
    meta = p.with_suffix(".json")
    if meta.is_file():
        try:
            m = json.loads(meta.read_text())
            for k in ("mm_per_px", "h_grain0_mm"):
                df.attrs[k] = m.get(k)
        except ValueError:
            pass
    return df


def _cycles(args) -> int:
    import sys
    import warnings

    from ftlab.imaging.cycles import cycles_from_heights
    from ftlab.provenance import atomic_write_text

    from ftlab.errors import InputError

    if args.eta0 is None and args.grain_mass_g is None:
        raise InputError("images cycles: give --eta0 X (with --h0-mm H, or with --grain-mass-g M) "
                         "or --grain-mass-g M (with --h0-mm H or --eta0 X)")
    out = _check_out(args.out, args.force)
    df = _read_heights(args.heights)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        eta = cycles_from_heights(df, eta0=args.eta0, grain_mass_g=args.grain_mass_g,
                                  grain_density=args.grain_density, h0_mm=args.h0_mm,
                                  tube_inner_mm=args.tube_inner_mm, n_last=args.n_last,
                                  thermal_expansion=args.thermal_expansion, calib_rel_err=args.calib_rel_err,
                                  water_tol_mm=args.water_tol_mm)
    for w in caught:
        print(f"ftlab: warning: {w.message}", file=sys.stderr)
    atomic_write_text(out, eta.to_csv(index=False, float_format="%.6g"))
    flagged = int((eta["water_flag"] != "").sum())
    print(f"{out}: {len(eta)} cycles (0..{int(eta['cycle'].max())}), eta {eta['eta'].iloc[0]:.4f} -> "
          f"{eta['eta'].iloc[-1]:.4f}; {flagged} cycle(s) with a water-volume flag")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 4))
        ax.errorbar(eta["cycle"], eta["eta"], yerr=eta["eta_err"], fmt="o", ms=4)
        ax.set_xlabel("cycle n")
        ax.set_ylabel(r"$\eta$")
        fig.savefig(out.with_suffix(".png"), dpi=120, bbox_inches="tight")
        plt.close(fig)
    return 0


def _synth(args) -> int:
    import numpy as np

    from ftlab.errors import InputError
    from ftlab.imaging.synth import render_series

    if args.eta:
        try:
            eta = [float(x) for x in args.eta.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"--eta {args.eta!r}: expected comma-separated numbers") from None
    else:
        inf, d, tau = {"loose": (0.592, 0.019, 3.5), "dense": (0.596, -0.021, 3.4)}[args.law]
        if args.cycles < 1:
            raise InputError(f"--cycles {args.cycles}: expected at least 1 cycle")
        n = np.arange(args.cycles + 1)
        eta = list(inf - d * np.exp(-n / tau))
    if len(eta) < 2:
        raise InputError(f"--eta {args.eta!r}: expected at least two values (cycle 0, then one per cycle)")
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {args.size!r}: expected WxH, e.g. 1280x1024") from None
    jpeg = None
    if args.jpeg:
        try:
            qs = [int(v) for v in args.jpeg.split("-")]
        except ValueError:
            raise InputError(f"--jpeg {args.jpeg!r}: expected a quality Q or a range LO-HI, e.g. 72-88") from None
        jpeg = qs[0] if len(qs) == 1 else tuple(qs)
    r = render_series(args.out, eta, frames_per_cycle=args.frames_per_cycle, image_size=(w, h), noise=args.noise,
                      blur_px=args.blur, tilt_deg=args.tilt, bit_depth=args.bit_depth, colour=args.colour,
                      jpeg_quality=jpeg, ice_cloudiness=args.ice_cloudiness, ice_cracks=args.ice_cracks,
                      fmt=args.fmt, seed=args.seed, overwrite=args.force, progress=not args.quiet,
                      drift_px=args.drift, hot_pixels=args.hot_pixels, wall_bubbles=args.wall_bubbles,
                      condensation=args.condensation, frost=args.frost)
    print(f"{args.out}: {len(r['frames'])} frames, {len(eta) - 1} cycles, "
          f"{r['calibration']['mm_per_px']:.4g} mm/px; truth in truth.csv")
    return 0


if __name__ == "__main__":  # pragma: no cover
    ap = argparse.ArgumentParser()
    register(ap.add_subparsers())
