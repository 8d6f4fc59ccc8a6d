"""The virtual camera: a simulation run's packings as back-lit tube frames.

``render_run(RUN, FRAMES)`` draws each cycle's simulated packing
(``RUN/snapshots/cycle_NNN.npz``) in the scene's tube (``RUN/scene.toml``),
seen from the side along +y as the lab's camera sees its tube, with the
renderer of :mod:`ftlab.imaging.synth` (ball-lens beads, tube walls,
meniscus, blur, noise). The frames then go through the same chain as the
lab's (``ftlab images process``, ``ftlab images cycles``), so that pixel-eta
can be set beside the true eta of the packing it came from.

Geometry. An image column is x, a row is height: row = (z_view - z) /
mm_per_px, pixel centres at integers, rows growing downwards. Every grain is
drawn, at its projected position and radius; the bed's top in a column is
therefore the highest grain along that line of sight, which is what
``ftlab.sim.measure.side_profile`` computes from the positions (azimuth 0).

Frames and the temperature log. Cycle n (one snapshot each) gets
``frames_per_cycle`` frames at the end-of-thaw plateau (24 C), each with its
own noise; cycles n >= 1 are preceded by one cold frame (-4 C, ice drawn
below the water) showing the packing of cycle n - 1, because a run keeps no
snapshot in the middle of a freeze. The cold frame only marks the cycle for
the segmentation of ``images cycles``; eta comes from the warm frames.

Files written in FRAMES: ``frame_NNNNN.png``, ``times.csv``,
``temperature.csv``, ``truth.csv`` (per frame: cycle, phase, the drawn
``grain_row_px``, and for the cycle's packing ``h_true_mm`` and
``eta_true`` = `eta_height` in this one view, ``eta_height_run`` from
``cycles.csv``), ``camera.json`` (scale, tube, grain mass, the ruler height
h0 of cycle 0, seed, and the two commands that measure the frames).
"""
from __future__ import annotations

import json
import math
import re
import shlex
import tomllib
from dataclasses import asdict
from pathlib import Path

from ftlab.errors import InputError

# numpy, cv2 and the renderer load in the functions: `ftlab --help` registers this command's parser

T_WARM_C, T_COLD_C = 24.0, -4.0
PERIOD_S = 10800.0  #: one freeze-thaw cycle of the frame clock (s), as the sample series
_SNAP = re.compile(r"^cycle_(\d+)\.npz$")


def _snapshots(run: Path) -> dict[int, Path]:
    folder = run / "snapshots"
    snaps = {int(m.group(1)): p for p in sorted(folder.glob("cycle_*.npz")) if (m := _SNAP.match(p.name))}
    if not snaps:
        raise InputError(f"{run}: no snapshots/cycle_NNN.npz; render-run needs the RUN folder of "
                         "`ftlab sim run` (it writes one snapshot per cycle)")
    return snaps


def _tube_radius_m(run: Path) -> float:
    path = run / "scene.toml"
    if not path.is_file():
        raise InputError(f"{path}: not found; render-run takes the tube from the run's resolved scene")
    try:
        scene = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    cont = scene.get("container") or {}
    if cont.get("kind", "cylinder") != "cylinder" or not isinstance(cont.get("diameter"), (int, float)):
        raise InputError(f"{path}: [container] is not a cylinder with a diameter (m); the virtual camera "
                         "films a tube")
    return 0.5 * float(cont["diameter"])


def _eta_run(run: Path) -> dict[int, float]:
    import numpy as np
    import pandas as pd

    path = run / "cycles.csv"
    if not path.is_file():
        return {}
    df = pd.read_csv(path)
    if not {"cycle", "eta_height"} <= set(df.columns):
        return {}
    return {int(c): float(e) for c, e in zip(df["cycle"], df["eta_height"]) if np.isfinite(e)}


def _make_scene(cfg, beads_px, water_row, seed):
    """A :class:`ftlab.imaging.synth.Scene` holding the given beads (px)."""
    import numpy as np

    from ftlab.imaging.synth import Scene

    W, H = cfg.image_size
    mpp = cfg.resolved_mm_per_px()
    bx, by, br = beads_px
    rng = np.random.default_rng(seed)
    mottle = rng.standard_normal((max(H // 32, 4), max(W // 32, 4))).astype(np.float32)
    return Scene(cfg, mpp, (W - 1) / 2.0, 0.5 * cfg.tube_inner_mm / mpp, 0.5 * cfg.tube_outer_mm / mpp,
                 bx, by, br, float(np.min(by - br)), float(water_row), mottle)


def render_run(run_dir, out_dir, *, mm_per_px: float | None = None, frames_per_cycle: int = 3,
               noise: float = 0.01, blur_px: float = 0.8, water_gap_mm: float | None = None,
               seed: int = 0, overwrite: bool = False, progress: bool = False) -> dict:
    """Render every cycle of a simulation run as back-lit tube frames.

    Parameters
    ----------
    run_dir : path
        RUN folder of ``ftlab sim run`` (``snapshots/cycle_NNN.npz``, ``scene.toml``).
    out_dir : path
        Frames folder to write (created); refused when it holds other files,
        unless ``overwrite``.
    mm_per_px : float, optional
        Image scale (mm/px); default: the grain diameter over 16 (beads 16 px
        across, as the lab's 0.5 mm beads at 0.031 mm/px).
    frames_per_cycle : int
        Warm frames per cycle (``images cycles`` averages its last 3).
    noise, blur_px : float
        Sensor noise (relative to the panel) and optical blur (px), as in
        :class:`ftlab.imaging.synth.SceneConfig`.
    water_gap_mm : float, optional
        Water apex above the highest bed top (mm); default 5 grain diameters.
    seed : int
        Noise seed; same seed, same frames.

    Returns
    -------
    dict
        ``frames`` (paths), ``truth`` (DataFrame), ``camera`` (dict, also in
        ``camera.json``), ``commands`` (the ``ftlab images`` calls that measure them).
    """
    import cv2
    import numpy as np
    import pandas as pd

    from ftlab.imaging.synth import SceneConfig, render_frame
    from ftlab.provenance import atomic_write_text, sha256, versions, write_json
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.measure import eta_height, top_height
    from ftlab.sim.state import GRAIN

    run, out = Path(run_dir), Path(out_dir)
    if not run.is_dir():
        raise InputError(f"{run}: RUN folder not found (the --out folder of `ftlab sim run`)")
    if not (isinstance(frames_per_cycle, (int, np.integer)) and frames_per_cycle >= 1):
        raise InputError(f"--frames-per-cycle {frames_per_cycle!r}: expected a whole number >= 1")
    R = _tube_radius_m(run)
    snaps = _snapshots(run)
    states = {c: load_snapshot(p)[0] for c, p in snaps.items()}
    grains = {c: st.kind == GRAIN for c, st in states.items()}
    d_mm = 2e3 * float(np.mean(next(iter(states.values())).radius[grains[min(states)]]))
    mpp = float(mm_per_px) if mm_per_px is not None else d_mm / 16.0
    if not mpp > 0:
        raise InputError(f"--mm-per-px {mm_per_px}: expected a positive scale (mm/px)")
    gap = 5.0 * d_mm if water_gap_mm is None else float(water_gap_mm)
    tops = {c: 1e3 * top_height(st, R, views=1) for c, st in states.items()}
    peaks = {c: 1e3 * float(np.max(st.pos[grains[c], 2] + st.radius[grains[c]])) for c, st in states.items()}
    inner_mm = 2e3 * R
    wall_mm = max(0.1 * inner_mm, 0.5)
    outer_mm = inner_mm + 2 * wall_mm
    z_view = max(peaks.values()) + gap + 4.0 + 4.0 * d_mm  # mm at row 0: water, meniscus and air above
    z_low = max(min(tops.values()) - 16.0 * d_mm, 0.0)  # the bed fills the lower rows (the detector reads it there)
    W = int(math.ceil(outer_mm / mpp)) + 48
    Hpx = int(math.ceil((z_view - z_low) / mpp)) + 1
    W += W % 2
    cfg = SceneConfig(image_size=(W, Hpx), mm_per_px=mpp, tube_inner_mm=inner_mm, tube_outer_mm=outer_mm,
                      bead_mm=d_mm, noise=noise, blur_px=blur_px, meniscus_rise_mm=min(1.5, 1.5 * d_mm))
    water_row = (z_view - (max(peaks.values()) + gap)) / mpp
    out.mkdir(parents=True, exist_ok=True)
    cam_path = out / "camera.json"
    others = [p for p in out.iterdir() if p.is_file() and p.name != "camera.json"]
    if others and not cam_path.is_file() and not overwrite:
        raise InputError(f"{out}: holds {len(others)} file(s) that are not a render-run; choose an empty folder")
    if cam_path.is_file() and not overwrite:
        old = json.loads(cam_path.read_text())
        if old.get("run") != str(run.resolve()) or old.get("seed") != seed or old.get("mm_per_px") != mpp:
            raise InputError(f"{out}: holds frames of another run or other settings ({cam_path}); "
                             "choose another folder or pass --force")
    for p in others:
        if p.name.startswith("frame_"):
            p.unlink()
    eta_run = _eta_run(run)
    rng = np.random.default_rng(seed)
    rows, paths = [], []
    scenes = {}

    def scene_of(c):
        if c not in scenes:
            st, g = states[c], grains[c]
            bx = (W - 1) / 2.0 + 1e3 * st.pos[g, 0] / mpp
            by = (z_view - 1e3 * st.pos[g, 2]) / mpp
            br = 1e3 * st.radius[g] / mpp
            scenes.clear()  # one scene at a time: its per-pixel cache is (H, W) floats
            scenes[c] = _make_scene(cfg, (bx, by, br), water_row, seed + c)
        return scenes[c]

    cycles = sorted(states)
    for c in cycles:  # the renderer needs every column inside the bore covered by a bead
        st, g = states[c], grains[c]
        cols = np.arange(math.floor((W - 1) / 2.0 - 0.5 * inner_mm / mpp) + 1, math.ceil((W - 1) / 2.0 + 0.5 * inner_mm / mpp))
        u = (cols - (W - 1) / 2.0) * mpp * 1e-3
        cov = np.zeros(cols.size, bool)
        for x, r in zip(st.pos[g, 0], st.radius[g]):
            cov |= np.abs(u - x) < r
        if not cov[1:-1].all():
            raise InputError(f"{snaps[c]}: the grains leave {int((~cov[1:-1]).sum())} image column(s) inside the "
                             "tube uncovered (a gap at the wall): not a pile the camera can read")
    for k, c in enumerate(cycles):
        plan = []
        if k > 0:
            plan.append(("cold", cycles[k - 1], 0.40))
        plan += [("warm", c, 0.80 + 0.15 * j / max(frames_per_cycle - 1, 1)) for j in range(frames_per_cycle)]
        for phase, shown, s in plan:
            img, tr = render_frame(scene_of(shown), 0.0, 0.5 * d_mm / mpp if phase == "cold" else 0.0,
                                   frozen=phase == "cold", rng=rng)
            name = f"frame_{len(rows):05d}.png"
            if not cv2.imwrite(str(out / name), img):  # pragma: no cover
                raise InputError(f"{out / name}: could not write the frame")
            paths.append(out / name)
            st = states[shown]
            rows.append({"frame": len(rows), "file": name, "time_s": c * PERIOD_S + s * PERIOD_S,
                         "cycle": c, "phase": phase, "packing_of_cycle": shown,
                         "grain_row_px": tr["grain_row_px"], "water_row_px": tr["water_row_px"],
                         "h_true_mm": tops[shown], "eta_true": eta_height(st, R, views=1),
                         "eta_height_run": eta_run.get(shown, float("nan"))})
        if progress:
            print(f"render-run: cycle {c} ({len(rows)} frames)", flush=True)
    truth = pd.DataFrame(rows)
    atomic_write_text(out / "times.csv", truth[["file", "time_s"]].to_csv(index=False))
    t = np.arange(0.0, (cycles[-1] + 1) * PERIOD_S + 60.0, 60.0)
    cold = np.zeros(t.shape, bool)
    for c in cycles[1:]:
        cold |= (t >= c * PERIOD_S + 0.25 * PERIOD_S) & (t < c * PERIOD_S + 0.55 * PERIOD_S)
    log = pd.DataFrame({"time_s": t, "T_pile_C": np.where(cold, T_COLD_C, T_WARM_C)})
    atomic_write_text(out / "temperature.csv", log.to_csv(index=False))
    atomic_write_text(out / "truth.csv", truth.to_csv(index=False, float_format="%.9g"))
    st0 = states[cycles[0]]
    g0 = grains[cycles[0]]
    mass_g = 1e3 * float(st0.mass[g0].sum())
    density = float(st0.mass[g0].sum() / (4.0 / 3.0 * math.pi * (st0.radius[g0] ** 3).sum()))
    cam = {"run": str(run.resolve()), "seed": seed, "mm_per_px": mpp, "tube_inner_mm": inner_mm,
           "tube_outer_mm": outer_mm, "bead_mm": d_mm, "grain_mass_g": mass_g, "grain_density_kg_m3": density,
           "h0_mm": tops[cycles[0]],
           "h0_note": "the bed height of cycle 0 as a ruler on the tube reads it (the packing's own, one view)",
           "view": "along +y (azimuth 0): image columns are x, rows are height",
           "snapshots": {str(c): sha256(p) for c, p in snaps.items()},
           "scene": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
           "versions": versions()}
    q = shlex.quote
    cmds = [f"ftlab images process {q(str(out))} --out {q(str(out / 'heights.csv'))} --mm-per-px {mpp:.10g} "
            f"--times {q(str(out / 'times.csv'))} --temperature {q(str(out / 'temperature.csv'))}",
            f"ftlab images cycles {q(str(out / 'heights.csv'))} --out {q(str(out / 'eta.csv'))} "
            f"--grain-mass-g {mass_g:.10g} --grain-density {density:.10g} --h0-mm {tops[cycles[0]]:.10g} "
            f"--tube-inner-mm {inner_mm:.10g}"]
    cam["commands"] = cmds
    write_json(cam_path, cam)
    return {"frames": paths, "truth": truth, "camera": cam, "commands": cmds}


def measure_run_frames(frames_dir, *, workers: int = 1):
    """Run the lab chain on ``render_run``'s frames: ``process_frames`` then
    ``cycles_from_heights`` with the settings of ``camera.json``; the same
    calls the two commands of ``camera.json`` make (``images process``'s default
    ``--bead-px auto``, so ``grain_row_px`` is the whole-width top where the
    series has it). Returns (heights, eta)."""
    from ftlab.imaging.cycles import cycles_from_heights
    from ftlab.imaging.process import process_frames

    frames_dir = Path(frames_dir)
    cam_path = frames_dir / "camera.json"
    if not cam_path.is_file():
        raise InputError(f"{cam_path}: not found; render the run first (ftlab images render-run RUN --out FRAMES)")
    cam = json.loads(cam_path.read_text())
    heights = process_frames(frames_dir, times=frames_dir / "times.csv", temperature=frames_dir / "temperature.csv",
                             mm_per_px=cam["mm_per_px"], workers=workers, bead_px="auto")
    eta = cycles_from_heights(heights, grain_mass_g=cam["grain_mass_g"], grain_density=cam["grain_density_kg_m3"],
                              h0_mm=cam["h0_mm"], tube_inner_mm=cam["tube_inner_mm"])
    return heights, eta


# ----------------------------------------------------------------------------- CLI
def register_cli(sub) -> None:
    """``ftlab images render-run RUN --out FRAMES`` (argparse only at import)."""
    r = sub.add_parser("render-run", help="virtual camera: a simulation RUN's packings as back-lit tube frames",
                       description="Render each cycle's packing of RUN (snapshots/cycle_NNN.npz, the tube of "
                       "scene.toml) as back-lit frames with times.csv, temperature.csv, truth.csv and "
                       "camera.json; then measure them like lab frames with the two commands it prints.")
    r.add_argument("run", metavar="RUN", help="RUN folder of `ftlab sim run`")
    r.add_argument("--out", required=True, metavar="FRAMES", help="frames folder to write")
    r.add_argument("--mm-per-px", type=float, help="image scale (default: grain diameter / 16)")
    r.add_argument("--frames-per-cycle", type=int, default=3, help="warm frames per cycle (default 3)")
    r.add_argument("--noise", type=float, default=0.01, help="sensor noise, relative (default 0.01)")
    r.add_argument("--blur", type=float, default=0.8, help="Gaussian blur sigma, px (default 0.8)")
    r.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    r.add_argument("--force", action="store_true", help="overwrite frames of another run or settings")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=_cli)


def _cli(args) -> int:
    res = render_run(args.run, args.out, mm_per_px=args.mm_per_px, frames_per_cycle=args.frames_per_cycle,
                     noise=args.noise, blur_px=args.blur, seed=args.seed, overwrite=args.force,
                     progress=not args.quiet)
    print(f"{args.out}: {len(res['frames'])} frames of {res['truth']['cycle'].nunique()} cycles, "
          f"{res['camera']['mm_per_px']:.4g} mm/px; measure them with:")
    for c in res["commands"]:
        print(f"  {c}")
    return 0
