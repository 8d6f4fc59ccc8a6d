"""Reading the report's inputs: experiment tables and simulation RUN folders.

Every file read is recorded (role, path, sha256, size) so that the report's
provenance section can say what each number was computed from. Reading
never executes anything from a file (CSV, JSON and TOML only).
"""
from __future__ import annotations

import importlib
import json
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ftlab.errors import FtlabError, InputError
from ftlab.provenance import sha256
from ftlab.reference import classify_start
from ftlab.tables import read_table

ETA_COLUMNS = ("cycle", "eta")
HEIGHTS_COLUMNS = ("time_s", "h_grain_mm", "h_water_mm")
CYCLES_COLUMNS = ("cycle", "eta_bulk")
MEHTA_PARAMS = ("eta_inf", "delta_eta", "tau")


class MissingStage(FtlabError):
    """A module of another ftlab stage that this build does not contain."""


def need(module: str, what: str, attrs: tuple[str, ...] = ()):
    """Import ``module`` (and check it has ``attrs``), or raise MissingStage
    naming the module and what needs it."""
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        missing = getattr(exc, "name", None) or module
        if not (module == missing or module.startswith(missing + ".")):
            raise  # a real bug inside that module, not a missing stage
        raise MissingStage(f"{what} needs {module}, which is not in this build of ftlab") from None
    lacking = [a for a in attrs if not hasattr(mod, a)]
    if lacking:
        raise MissingStage(f"{what} needs {module}.{lacking[0]}, which is not in this build of ftlab")
    return mod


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


def start_label(start: str, eta0: float) -> str:
    return f"{start} start (η0 = {eta0:.3f})"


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
    io = need("ftlab.imaging.io", f"{log_path.name}: temperature at the frame times",
              ("read_temperature", "temperature_at"))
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
        imaging = need("ftlab.imaging", f"{path.name}: eta(n) from heights", ("cycles_from_heights",))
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
@dataclass(frozen=True)
class SimulationInput:
    """One simulation RUN folder (``ftlab sim run SCENE --out RUN``).

    Parameters
    ----------
    run_dir : Path
        Holds ``cycles.csv`` (required), ``manifest.json``, ``scene.toml``
        and ``voronoi/cells_NNN.csv`` (each optional; what is missing leaves
        its part of the report out, with a note).
    label : str, optional
        Legend label; default: the initial packing from ``eta_bulk`` at cycle 0.
    eta_col : str
        The packing fraction to fit: ``eta_bulk`` (the paper's, V_grain/mu_v
        over the bulk) or ``eta_height``.
    """

    run_dir: Path
    label: str | None = None
    eta_col: str = "eta_bulk"


@dataclass
class SimulationRun:
    label: str
    start: str
    run_dir: Path
    cycles: pd.DataFrame
    eta_col: str
    manifest: dict | None
    scene: dict | None
    scene_text: str | None
    cells: dict[int, Path]  # cycle -> cells_NNN.csv
    files: list[InputFile] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


_CELLS_RE = re.compile(r"^cells_(\d+)\.csv$")


def load_simulation(inp: SimulationInput) -> SimulationRun:
    run = Path(inp.run_dir)
    if not run.is_dir():
        raise InputError(f"{run}: simulation RUN folder not found (expected the --out folder of `ftlab sim run`)")
    cpath = run / "cycles.csv"
    cycles = read_table(cpath, ("cycle", inp.eta_col), f"a simulation's cycles table (--sim-eta {inp.eta_col})")
    _finite(cycles, ("cycle", inp.eta_col), cpath)
    cycles = cycles.sort_values("cycle").reset_index(drop=True)
    files = [InputFile.of("simulation cycles", cpath)]
    notes: list[str] = []
    manifest = scene = scene_text = None
    if (run / "manifest.json").is_file():
        try:
            manifest = json.loads((run / "manifest.json").read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{run / 'manifest.json'}: not valid JSON ({exc})") from None
        files.append(InputFile.of("simulation manifest", run / "manifest.json"))
    else:
        notes.append(f"{run}: no manifest.json (version, seed, steps unknown)")
    if (run / "scene.toml").is_file():
        scene_text = (run / "scene.toml").read_text()
        try:
            scene = tomllib.loads(scene_text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{run / 'scene.toml'}: not valid TOML ({exc})") from None
        files.append(InputFile.of("resolved scene", run / "scene.toml"))
    else:
        notes.append(f"{run}: no scene.toml (scene parameters unknown)")
    cells = {}
    if (run / "voronoi").is_dir():
        for p in sorted((run / "voronoi").iterdir()):
            m = _CELLS_RE.match(p.name)
            if m:
                cells[int(m.group(1))] = p
    eta0 = float(cycles[inp.eta_col].iloc[0])
    start = classify_start(eta0)
    label = inp.label or start_label(start, eta0)
    return SimulationRun(label, start, run, cycles, inp.eta_col, manifest, scene, scene_text, cells, files, notes)


def read_cells(path: Path) -> pd.DataFrame:
    df = read_table(path, ("volume", "bulk"), "a Voronoi cells table")
    _finite(df, ("volume", "bulk"), path)
    return df
