"""Reading the report's inputs: experiment tables and simulation RUN folders.

Every file read is recorded (role, path, sha256, size) so that the report's
provenance section can say what each number was computed from. Reading
never executes anything from a file (CSV, JSON and TOML only).
"""
from __future__ import annotations

import json
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ftlab.errors import InputError
from ftlab.provenance import sha256
from ftlab.reference import classify_start
from ftlab.tables import read_table

ETA_COLUMNS = ("cycle", "eta")
HEIGHTS_COLUMNS = ("time_s", "h_grain_mm", "h_water_mm")
CYCLES_COLUMNS = ("cycle", "eta_bulk")
MEHTA_PARAMS = ("eta_inf", "delta_eta", "tau")


@dataclass(frozen=True)
class InputFile:
    """A file the report read: what it was used for and its checksum."""

    role: str
    path: Path
    sha256: str
    bytes: int

    @classmethod
    def of(cls, role: str, path: Path) -> "InputFile":
        path = Path(path)
        return cls(role, path, sha256(path), path.stat().st_size)


def _finite(df: pd.DataFrame, cols, path: Path) -> None:
    for c in cols:
        v = pd.to_numeric(df[c], errors="coerce").to_numpy(float)
        bad = ~np.isfinite(v)
        if bad.any():
            raise InputError(f"{path}: column {c!r} has {int(bad.sum())} non-numeric or non-finite value(s), "
                             f"first at row {int(np.argmax(bad))}; expected finite numbers")


def table_kind(path: Path) -> str:
    """'eta' for an eta.csv (cycle, eta), 'heights' for a heights.csv."""
    try:
        cols = {str(c).strip() for c in pd.read_csv(path, nrows=0).columns}
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise InputError(f"{path}: not a readable CSV table ({first}); expected a heights.csv "
                         "or an eta.csv") from None
    if set(ETA_COLUMNS) <= cols:
        return "eta"
    if set(HEIGHTS_COLUMNS) <= cols:
        return "heights"
    raise InputError(
        f"{path}: neither an eta table (columns {', '.join(ETA_COLUMNS)}) nor a heights table "
        f"(columns {', '.join(HEIGHTS_COLUMNS)}); columns found: {', '.join(sorted(cols))}"
    )


def start_label(start: str, eta0: float, sym: str = "η0") -> str:
    return f"{start} start ({sym} = {eta0:.3f})"


def sim_start(cycles: pd.DataFrame, eta_col: str) -> tuple[str, str]:
    """A simulated series' start (loose, dense, near BRLP) and its default label.

    The start is a property of the pile, not of the packing fraction compared:
    it is classified on eta_bulk at cycle 0 (the paper's simulation value and
    the scale of ``ftlab.reference.classify_start``) where the table has it,
    else on ``eta_col``."""
    col = "eta_bulk" if "eta_bulk" in cycles.columns and np.isfinite(
        pd.to_numeric(cycles["eta_bulk"], errors="coerce").iloc[0]) else eta_col
    eta0 = float(cycles[col].iloc[0])
    start = classify_start(eta0)
    return start, start_label(start, eta0, "η0,bulk" if col == "eta_bulk" else "η0")


# --------------------------------------------------------------------------- experiment
@dataclass(frozen=True)
class ExperimentInput:
    """One experiment series.

    Parameters
    ----------
    path : Path
        ``heights.csv`` (from ``ftlab images process``) or ``eta.csv``
        (from ``ftlab images cycles``). A heights table is turned into
        eta(n) with ``ftlab.imaging.cycles_from_heights`` and needs ``eta0``
        or ``grain_mass_g``.
    label : str, optional
        Legend label; default: the initial packing, e.g. "loose start (η0 = 0.573)".
    temperature : Path, optional
        Temperature log for the one-cycle figure (Fig. 2, bottom), when the
        heights table does not already carry ``T_pile_C``.
    heights : Path, optional
        A heights.csv to go with an ``eta.csv`` ``path`` (for Fig. 2).
    frames : Path, optional
        The frames folder, for the figure of one frame with its interfaces.
    eta0, grain_mass_g, h0_mm : float, optional
        Passed to ``cycles_from_heights`` when ``path`` is a heights table.
    rendered : dict, optional
        Mehta parameters the series was rendered from (synthetic data), shown
        beside the fit: ``{"eta_inf": v, "delta_eta": v, "tau": v}``.
    """

    path: Path
    label: str | None = None
    temperature: Path | None = None
    heights: Path | None = None
    frames: Path | None = None
    eta0: float | None = None
    grain_mass_g: float | None = None
    h0_mm: float | None = None
    rendered: dict | None = None


@dataclass
class ExperimentSeries:
    label: str
    start: str
    eta: pd.DataFrame  # cycle, eta[, eta_err]
    heights: pd.DataFrame | None
    frames: Path | None
    rendered: dict | None
    files: list[InputFile] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    eta_source: str = ""
    tube: dict | None = None  # tube geometry from heights.json, for the overlay


def _attach_temperature(heights: pd.DataFrame, log_path: Path, files: list) -> pd.DataFrame:
    """The temperature log interpolated at the frames' times (ftlab.imaging.io),
    for a heights table written without one."""
    from ftlab.imaging import io

    log = io.read_temperature(log_path)
    files.append(InputFile.of("temperature log", log_path))
    out = heights.copy()
    for col, v in io.temperature_at(log, out["time_s"].to_numpy(float)).items():
        out[col] = v
    return out


def load_experiment(inp: ExperimentInput) -> ExperimentSeries:
    path = Path(inp.path)
    if not path.is_file():
        raise InputError(f"{path}: experiment table not found (expected a heights.csv or an eta.csv)")
    files: list[InputFile] = []
    notes: list[str] = []
    heights = None
    kind = table_kind(path)
    if kind == "eta":
        eta = read_table(path, ETA_COLUMNS, "an eta table")
        files.append(InputFile.of("eta(n) table", path))
        source = f"{path.name}: columns cycle, eta" + (", eta_err" if "eta_err" in eta.columns else "")
        if inp.heights is not None:
            heights = read_table(Path(inp.heights), HEIGHTS_COLUMNS, "a heights table")
            files.append(InputFile.of("heights table", Path(inp.heights)))
    else:
        heights = read_table(path, HEIGHTS_COLUMNS, "a heights table")
        files.append(InputFile.of("heights table", path))
        if inp.eta0 is None and inp.grain_mass_g is None:
            raise InputError(f"{path}: a heights table needs --eta0 X or --grain-mass-g M to give eta(n)")
        from ftlab import imaging

        if inp.temperature is not None and "T_pile_C" not in heights.columns:
            heights = _attach_temperature(heights, Path(inp.temperature), files)
        eta = imaging.cycles_from_heights(heights, eta0=inp.eta0, grain_mass_g=inp.grain_mass_g, h0_mm=inp.h0_mm)
        eta = pd.DataFrame(eta)
        how = f"eta0 = {inp.eta0}" if inp.eta0 is not None else f"grain mass {inp.grain_mass_g} g"
        source = f"{path.name} via ftlab.imaging.cycles_from_heights ({how})"
    if heights is not None and inp.temperature is not None and "T_pile_C" not in heights.columns:
        heights = _attach_temperature(heights, Path(inp.temperature), files)
    elif inp.temperature is not None and not any(f.role == "temperature log" for f in files):
        files.append(InputFile.of("temperature log", Path(inp.temperature)))
    cols = ["cycle", "eta"] + (["eta_err"] if "eta_err" in eta.columns else [])
    _finite(eta, cols, path)
    eta = eta[cols].astype(float)
    frac = np.flatnonzero(eta["cycle"].to_numpy() != np.round(eta["cycle"].to_numpy()))
    if frac.size:  # astype(int) would truncate 0.5 -> 0 and merge cycles silently
        raise InputError(f"{path}: column 'cycle' row {int(frac[0])}: {eta['cycle'].iloc[frac[0]]:g} is not a whole "
                         "cycle number; expected 0, 1, 2, ...")
    eta = eta.sort_values("cycle").reset_index(drop=True)
    eta["cycle"] = eta["cycle"].astype(int)
    eta0 = float(eta["eta"].iloc[0])
    start = classify_start(eta0)
    label = inp.label or start_label(start, eta0)
    frames = Path(inp.frames) if inp.frames is not None else None
    tube = None
    hpath = path if kind == "heights" else (Path(inp.heights) if inp.heights is not None else None)
    if hpath is not None and hpath.with_suffix(".json").is_file():  # written beside it by `images process`
        try:
            tube = json.loads(hpath.with_suffix(".json").read_text()).get("tube")
        except json.JSONDecodeError as exc:
            raise InputError(f"{hpath.with_suffix('.json')}: not valid JSON ({exc})") from None
        files.append(InputFile.of("heights metadata (tube, calibration)", hpath.with_suffix(".json")))
    return ExperimentSeries(label, start, eta, heights, frames, inp.rendered, files, notes, source, tube)


# --------------------------------------------------------------------------- simulation
#: the per-cycle columns an ensemble folder summarises (ensemble.csv: <col>_mean, _sd, _sem, _lo, _hi)
ENSEMBLE_COLS = ("eta_bulk", "eta_height", "sigma_v")
SIM_ETA_COLS = ("eta_height", "eta_bulk")


@dataclass(frozen=True)
class SimulationInput:
    """One simulation RUN folder (``ftlab sim run SCENE --out RUN``) or one
    ensemble folder (``ftlab ensemble``; it holds ``ensemble.csv`` and
    ``realisations.csv``, and gives one series per scene).

    Parameters
    ----------
    run_dir : Path
        A RUN folder holds ``cycles.csv`` (required), ``manifest.json``,
        ``scene.toml`` and ``voronoi/cells_NNN.csv`` (each optional; what is
        missing leaves its part of the report out, with a note).
    label : str, optional
        Legend label; default: the initial packing (cycle 0). For an
        ensemble folder the scene name is added to it.
    eta_col : str
        The packing fraction set beside the experiment: ``eta_height`` (the
        default: the bed height, the experiment's observable) or ``eta_bulk``
        (V_grain/mu_v over the bulk, the paper's simulation value). The
        other is shown too, as a second view.
    camera : Path, optional
        The frames folder of ``ftlab images render-run RUN`` after
        ``images process`` and ``images cycles`` (``truth.csv``, ``eta.csv``):
        pixel-eta against the true eta of the packing.
    """

    run_dir: Path
    label: str | None = None
    eta_col: str = "eta_height"
    camera: Path | None = None


@dataclass
class SimulationRun:
    label: str
    start: str
    run_dir: Path
    cycles: pd.DataFrame  # cycle, eta_height, eta_bulk, sigma_v, ... (ensemble: the means)
    eta_col: str
    manifest: dict | None
    scene: dict | None
    scene_text: str | None
    cells: dict[int, Path]  # cycle -> cells_NNN.csv
    files: list[InputFile] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    bulk_margin: float | None = None  # d, of eta_bulk and sigma_v
    ensemble: pd.DataFrame | None = None  # ensemble.csv rows of this scene
    summary: dict | None = None  # summary.json["scenes"][scene]
    scene_name: str | None = None
    camera: dict | None = None  # {"eta": DataFrame, "truth": DataFrame, "path": Path}

    @property
    def is_ensemble(self) -> bool:
        return self.ensemble is not None

    def sigma(self, col: str):
        """Standard error of the ensemble mean of ``col`` per cycle (None for a single run)."""
        if self.ensemble is None or f"{col}_sem" not in self.ensemble.columns:
            return None
        v = self.ensemble[f"{col}_sem"].to_numpy(float)
        return v if np.all(np.isfinite(v) & (v > 0)) else None


_CELLS_RE = re.compile(r"^cells_(\d+)\.csv$")


def is_ensemble_folder(path: Path) -> bool:
    """An ensemble folder holds ``ensemble.csv`` and ``realisations.csv``."""
    path = Path(path)
    return (path / "ensemble.csv").is_file() and (path / "realisations.csv").is_file()


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None


def _toml(path: Path) -> tuple[dict, str]:
    text = path.read_text()
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None


def scene_bulk_margin(scene: dict | None) -> float:
    """The bulk margin (d) a run used: its ``freeze_thaw.bulk_margin``, else the default."""
    from ftlab.sim.freeze_thaw import FreezeThawConfig

    v = ((scene or {}).get("freeze_thaw") or {}).get("bulk_margin")
    return float(v) if isinstance(v, (int, float)) else float(FreezeThawConfig().bulk_margin)


def _camera(inp: SimulationInput, files: list) -> dict | None:
    if inp.camera is None:
        return None
    cam = Path(inp.camera)
    for name in ("truth.csv", "eta.csv"):
        if not (cam / name).is_file():
            raise InputError(f"{cam / name}: not found; --sim-camera takes a frames folder of `ftlab images "
                             "render-run` measured with the two commands of its camera.json (eta.csv beside truth.csv)")
    truth = read_table(cam / "truth.csv", ("cycle", "phase", "eta_true"), "a render-run truth table")
    eta = read_table(cam / "eta.csv", ETA_COLUMNS, "an eta table")
    files += [InputFile.of("virtual camera truth", cam / "truth.csv"), InputFile.of("virtual camera eta(n)", cam / "eta.csv")]
    return {"eta": eta, "truth": truth, "path": cam}


def load_simulation(inp: SimulationInput) -> list[SimulationRun]:
    """The series of a RUN folder (one) or of an ensemble folder (one per scene)."""
    if inp.eta_col not in SIM_ETA_COLS:
        raise InputError(f"--sim-eta {inp.eta_col}: expected one of {', '.join(SIM_ETA_COLS)}")
    run = Path(inp.run_dir)
    if not run.is_dir():
        raise InputError(f"{run}: simulation folder not found (expected the --out folder of `ftlab sim run` "
                         "or of `ftlab ensemble`)")
    if is_ensemble_folder(run):
        return _load_ensemble(inp, run)
    cpath = run / "cycles.csv"
    cycles = read_table(cpath, ("cycle", inp.eta_col), f"a simulation's cycles table (--sim-eta {inp.eta_col})")
    _finite(cycles, ("cycle", inp.eta_col), cpath)
    cycles = cycles.sort_values("cycle").reset_index(drop=True)
    files = [InputFile.of("simulation cycles", cpath)]
    notes: list[str] = []
    manifest = scene = scene_text = None
    if (run / "manifest.json").is_file():
        manifest = _json(run / "manifest.json")
        files.append(InputFile.of("simulation manifest", run / "manifest.json"))
    else:
        notes.append(f"{run}: no manifest.json (version, seed, steps unknown)")
    if (run / "scene.toml").is_file():
        scene, scene_text = _toml(run / "scene.toml")
        files.append(InputFile.of("resolved scene", run / "scene.toml"))
    else:
        notes.append(f"{run}: no scene.toml (scene parameters unknown; bulk margin taken as the default)")
    cells = {}
    if (run / "voronoi").is_dir():
        for p in sorted((run / "voronoi").iterdir()):
            m = _CELLS_RE.match(p.name)
            if m:
                cells[int(m.group(1))] = p
    start, auto = sim_start(cycles, inp.eta_col)
    label = inp.label or auto
    camera = _camera(inp, files)
    return [SimulationRun(label, start, run, cycles, inp.eta_col, manifest, scene, scene_text, cells, files, notes,
                          bulk_margin=scene_bulk_margin(scene), scene_name=(scene or {}).get("name"),
                          camera=camera)]


def _ensemble_scene_toml(run: Path, scene: str) -> tuple[dict | None, str | None, Path | None]:
    """A resolved scene.toml of one realisation of ``scene`` inside the ensemble folder, if any."""
    for p in sorted(run.rglob("scene.toml")):
        d, text = _toml(p)
        if d.get("name") == scene or scene in p.parts:
            return d, text, p
    return None, None, None


def _load_ensemble(inp: SimulationInput, run: Path) -> list[SimulationRun]:
    ens = read_table(run / "ensemble.csv", ("scene", "cycle", "n"), "an ensemble table (ensemble.csv)")
    real = read_table(run / "realisations.csv", ("scene", "realisation", "seed", "cycle"),
                      "an ensemble's realisations table (realisations.csv)")
    need_cols = [f"{inp.eta_col}_{k}" for k in ("mean", "sd", "sem", "lo", "hi")]
    miss = [c for c in need_cols if c not in ens.columns]
    if miss:
        raise InputError(f"{run / 'ensemble.csv'}: column {miss[0]!r} is missing (needed for --sim-eta "
                         f"{inp.eta_col}); columns found: {', '.join(map(str, ens.columns))}")
    files = [InputFile.of("ensemble per-cycle statistics", run / "ensemble.csv"),
             InputFile.of("ensemble realisations", run / "realisations.csv")]
    summary = {}
    if (run / "summary.json").is_file():
        summary = _json(run / "summary.json")
        files.append(InputFile.of("ensemble summary", run / "summary.json"))
    if (run / "ensemble.toml").is_file():
        files.append(InputFile.of("ensemble request", run / "ensemble.toml"))
    out = []
    for name in dict.fromkeys(ens["scene"].astype(str)):
        e = ens[ens["scene"].astype(str) == name].sort_values("cycle").reset_index(drop=True)
        _finite(e, ["cycle", *need_cols], run / "ensemble.csv")
        r = real[real["scene"].astype(str) == name]
        cyc = pd.DataFrame({"cycle": e["cycle"].astype(int), "n": e["n"]})
        for col in ENSEMBLE_COLS:
            if f"{col}_mean" in e.columns:
                cyc[col] = e[f"{col}_mean"].to_numpy(float)
        if "static" in r.columns:
            st = pd.to_numeric(r["static"], errors="coerce")
            by = (st == 0).groupby(r["cycle"].astype(int)).sum()
            cyc["unsettled"] = [int(by.get(c, 0)) for c in cyc["cycle"]]
        scene, text, spath = _ensemble_scene_toml(run, name)
        notes = []
        if spath is not None:
            files_s = [InputFile.of(f"resolved scene ({name})", spath)]
        else:
            files_s = []
            notes.append(f"{run}: no scene.toml of scene {name!r} inside the ensemble folder (bulk margin "
                         "taken as the default)")
        start, auto = sim_start(cyc, inp.eta_col)
        n_real = int(r["realisation"].nunique()) if len(r) else int(e["n"].max())
        label = (inp.label or auto) + f" [{name}, {n_real} realisations]"
        out.append(SimulationRun(label, start, run, cyc, inp.eta_col, None, scene, text, {}, files + files_s, notes,
                                 bulk_margin=scene_bulk_margin(scene), ensemble=e,
                                 summary=(summary.get("scenes") or {}).get(name), scene_name=name))
    if not out:
        raise InputError(f"{run / 'ensemble.csv'}: no rows; expected one row per (scene, cycle)")
    return out


def read_cells(path: Path) -> pd.DataFrame:
    df = read_table(path, ("volume", "bulk"), "a Voronoi cells table")
    _finite(df, ("volume", "bulk"), path)
    return df
