"""The ensemble folder: what was asked (``ensemble.toml``), one run folder
per realisation, seeds.

Layout (``docs/ensembles.md``)::

    DIR/ensemble.toml                   scenes (resolved), realisations, cycles, seed rule
    DIR/runs/<scene>/r000/scene.toml    the realisation's scene (its seed, the cycles)
    DIR/runs/<scene>/r000/status.json   new | running | done | failed (ftlab.sweep)
    DIR/runs/<scene>/r000/out/          the freeze-thaw run (pile/, cycles.csv, snapshots/)

Seeds: realisation i of a scene whose ``seed`` is s gets the first 32-bit
word of ``numpy.random.SeedSequence(s, spawn_key=(i,))`` — the i-th child of
``SeedSequence(s).spawn(...)``, the same whatever the number of
realisations, so that extending an ensemble from 10 to 20 keeps the first 10.
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftlab.errors import InputError
from ftlab.provenance import atomic_write_text

SEED_RULE = ("seed of realisation i = numpy.random.SeedSequence(scene seed, spawn_key=(i,))"
             ".generate_state(1)[0] (uint32)")
MIN_REALISATIONS = 2


def realisation_seed(scene_seed: int, index: int) -> int:
    """Seed of realisation `index` (0-based) of a scene seeded `scene_seed` (see module doc)."""
    return int(np.random.SeedSequence(int(scene_seed), spawn_key=(int(index),)).generate_state(1)[0])


@dataclass(frozen=True)
class EnsembleScene:
    """One scene of an ensemble: its name, file, parsed TOML and the cycles asked for."""

    name: str
    path: Path
    raw: dict = field(repr=False)
    cycles: int

    def realisation(self, index: int, pile: str | None = None, resettle: bool = False) -> dict:
        """The scene dict of realisation `index`: its own seed and the ensemble's
        cycles (and, with `pile`, the start pile it cycles instead of pouring one,
        resettled first at this scene's contact when `resettle`)."""
        import copy

        d = copy.deepcopy(self.raw)
        d["seed"] = realisation_seed(self.raw.get("seed", 1), index)
        d["freeze_thaw"]["cycles"] = self.cycles
        if pile:
            d["freeze_thaw"]["pile"] = str(pile)
            if resettle:
                d["freeze_thaw"]["pile_resettle"] = True
        return d


def load_scene_for_ensemble(path, cycles: int | None = None, overrides: dict | None = None) -> EnsembleScene:
    """Read a scene TOML and check it can be run as an ensemble.

    ``overrides`` ({dotted key: value}, ``ftlab.sim.overrides.parse_sets`` of
    ``--set``) are set on the scene first, as ``ftlab sim run --set`` does;
    the realisations' written scenes carry them.

    Refused with InputError (one line, the fix named): a missing or invalid file,
    any key the simulation's loaders refuse, no ``[freeze_thaw]`` table, a
    ``freeze_thaw.pile`` (every realisation must pour its own pile), a negative seed.
    """
    from ftlab.sim.freeze_thaw import FreezeThawConfig
    from ftlab.sim.scene import scene_from_dict

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: scene file not found")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a valid TOML scene ({str(exc).splitlines()[0]})") from None
    if overrides:
        from ftlab.sim.overrides import apply_overrides

        raw = apply_overrides(raw, overrides, where=f"{path}: --set")
    if not isinstance(raw.get("freeze_thaw"), dict):
        raise InputError(f"{path}: no [freeze_thaw] table; an ensemble runs the freeze-thaw protocol "
                         "on every realisation: add one (docs/freeze_thaw.md)")
    if raw["freeze_thaw"].get("pile"):
        raise InputError(f"{path}: [freeze_thaw] pile = {raw['freeze_thaw']['pile']!r}; every realisation "
                         "of an ensemble pours its own pile: remove the key (or run that pile with ftlab sim run)")
    seed = raw.get("seed", 1)
    if isinstance(seed, int) and not isinstance(seed, bool) and seed < 0:
        raise InputError(f"{path}: seed = {seed}; the realisations' seeds derive from it: use an integer >= 0")
    if cycles is not None:
        if cycles < 1:
            raise InputError(f"--cycles {cycles}: must be >= 1")
        raw["freeze_thaw"]["cycles"] = cycles
    sc = scene_from_dict(raw, str(path))
    cfg = FreezeThawConfig.from_table(sc.freeze_thaw, str(path))
    if sc.container.kind != "cylinder":
        raise InputError(f"{path}: table [container]: the freeze-thaw protocol needs kind = 'cylinder'")
    if cfg.cycles < 1:
        raise InputError(f"{path}: [freeze_thaw] cycles = {cfg.cycles}; an ensemble needs >= 1 (or --cycles C)")
    return EnsembleScene(name=sc.name, path=path.resolve(), raw=raw, cycles=cfg.cycles)


def _scene_key(raw: dict) -> dict:
    """What identifies a scene of an ensemble: everything but the cycles."""
    import copy

    d = copy.deepcopy(raw)
    d["freeze_thaw"].pop("cycles", None)
    return d


def plan_toml(scenes, realisations: int, piles_from: Path | None = None) -> str:
    """``ensemble.toml``: what was asked (scenes resolved as given, realisations, cycles, seed rule,
    and the ensemble whose piles the realisations start from, if any)."""
    import tomli_w

    from ftlab import __version__

    d = {"ftlab": __version__, "realisations": realisations, "seed_rule": SEED_RULE}
    if piles_from is not None:
        d["piles_from"] = str(piles_from)
    d["scenes"] = [{"name": s.name, "file": str(s.path), "cycles": s.cycles, "scene": s.raw} for s in scenes]
    return tomli_w.dumps(d)


def source_piles(piles_from, scenes, realisations: int) -> dict:
    """The start pile of every realisation, from the ensemble in `piles_from`.

    Realisation i of scene S starts from the pile that realisation i of the
    scene named S in `piles_from` started from: the one it poured
    (``runs/S/rNNN/out/pile/pile.npz``), or the one it was given in turn.
    The two scenes must have the same grains and container (the pile must
    fit); everything else (contact, freeze_thaw, water) may differ, which is
    the point: settings compared from the same starts.  A pile poured
    (and resettled) at another ``[contact]`` than this scene's is not static
    at this one (a loose pile held by rolling resistance collapses without
    it), so such a realisation resettles it first at this scene's contact,
    as its own pour would have (``freeze_thaw.pile_resettle``).  Returns
    {(scene name, i): (absolute path, resettle)}; InputError naming what is missing.
    """
    from ftlab.sim.scene import scene_from_dict

    src = Path(piles_from).resolve()
    plan = read_plan(src)
    old = {s["name"]: s for s in plan.get("scenes", [])}
    out = {}
    for s in scenes:
        if s.name not in old:
            raise InputError(f"--piles-from {src}: has no scene named '{s.name}' (it has "
                             f"{', '.join(sorted(old)) or 'none'}); the piles are matched by scene name")
        a = scene_from_dict(old[s.name]["scene"], f"{src}/ensemble.toml")
        b = scene_from_dict(s.raw, str(s.path))
        for table in ("grains", "container"):
            if getattr(a, table) != getattr(b, table):
                raise InputError(f"--piles-from {src}: scene '{s.name}' has another [{table}] there "
                                 f"({getattr(a, table)}) than in {s.path} ({getattr(b, table)}); "
                                 "its piles do not fit this scene")
        for i in range(realisations):
            rd = run_dir(src, s.name, i)
            try:
                given = tomllib.loads((rd / "scene.toml").read_text(encoding="utf-8")).get(
                    "freeze_thaw", {}).get("pile", "")
            except (FileNotFoundError, tomllib.TOMLDecodeError, UnicodeDecodeError):
                given = ""
            pile = Path(given) if given else rd / "out" / "pile" / "pile.npz"
            done = bool(given) or (rd / "out" / "pile" / "manifest.json").is_file()
            if not done or not pile.is_file():
                raise InputError(f"--piles-from {src}: realisation {i} of '{s.name}' has no finished pile "
                                 f"({pile}); run that ensemble that far first, or ask for fewer --realisations")
            out[(s.name, i)] = (str(pile.resolve()), _poured_at_another_contact(pile, b))
    return out


def _poured_at_another_contact(pile: Path, scene) -> bool:
    """Whether the pour that made `pile` (its folder's resolved ``scene.toml``) ended at
    another contact law than `scene`'s; a pile of unknown origin counts as another."""
    from ftlab.sim.scene import scene_from_dict

    made = Path(pile).parent / "scene.toml"
    try:
        return scene_from_dict(tomllib.loads(made.read_text(encoding="utf-8")), str(made)).contact != scene.contact
    except (FileNotFoundError, tomllib.TOMLDecodeError, UnicodeDecodeError, InputError):
        return True


def read_plan(out) -> dict:
    """The parsed ``ensemble.toml`` of an ensemble folder."""
    p = Path(out) / "ensemble.toml"
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{out}: not an ensemble folder (no ensemble.toml)") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: not valid TOML ({str(exc).splitlines()[0]}); "
                         "the folder's plan is damaged: start a new --out") from None


def check_folder(out, scenes, resume: bool, piles_from: Path | None = None) -> None:
    """Refuse an output folder that holds something else, or a different ensemble."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file; name a folder")
    if not out.exists() or not any(out.iterdir()):
        return
    if not (out / "ensemble.toml").exists():
        raise InputError(f"--out {out}: holds other files and no ensemble.toml; choose a new or empty folder")
    if not resume:
        raise InputError(f"--out {out}: already holds an ensemble; add --resume to continue or extend it, "
                         "or choose another --out")
    plan = read_plan(out)
    had = plan.get("piles_from", "")
    if had != (str(piles_from) if piles_from is not None else ""):
        raise InputError(f"--out {out}: its realisations start from "
                         + (f"the piles of {had}" if had else "their own pours")
                         + "; a resume must " + (f"repeat --piles-from {had}" if had else "leave out --piles-from"))
    old = {s["name"]: s for s in plan.get("scenes", [])}
    for s in scenes:
        if s.name in old and _scene_key(old[s.name]["scene"]) != _scene_key(s.raw):
            raise InputError(f"--out {out}: holds a different ensemble (scene '{s.name}' differs from the one "
                             f"it was run with, {old[s.name]['file']}, or its --set values); choose another --out")


def run_dir(out, scene_name: str, index: int) -> Path:
    return Path(out) / "runs" / scene_name / f"r{index:03d}"


def prepare(out, scenes, realisations: int, resume: bool,
            piles_from=None) -> list[tuple[EnsembleScene, int, int, Path]]:
    """Check everything, then write the plan and every realisation's scene.

    With `piles_from` (an ensemble folder) every realisation starts from the
    pile of the same realisation there (`source_piles`) instead of pouring.

    Returns (scene, index, seed, run folder) of every realisation. Nothing is
    written when anything is refused.
    """
    import tomli_w

    from ftlab.sweep.sweep import validate_scene

    if isinstance(realisations, bool) or not isinstance(realisations, int) or realisations < MIN_REALISATIONS:
        raise InputError(f"--realisations {realisations}: an ensemble needs at least {MIN_REALISATIONS} "
                         "(the intervals come from the scatter between realisations)")
    names = [s.name for s in scenes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"scenes {dup}: two scenes share the name; give each a distinct 'name ='")
    for n in names:
        if not n or os.sep in n or n.startswith(".") or (os.altsep and os.altsep in n):
            raise InputError(f"scene name {n!r}: used as a folder name; use letters, digits, '_' or '-'")
    src = Path(piles_from).resolve() if piles_from is not None else None
    if src is not None and src == Path(out).resolve():
        raise InputError(f"--piles-from {src}: is the --out folder itself; name the ensemble whose piles to reuse")
    check_folder(out, scenes, resume, src)
    piles = source_piles(src, scenes, realisations) if src is not None else {}
    planned = []
    for s in scenes:
        for i in range(realisations):
            d = s.realisation(i, *piles.get((s.name, i), (None, False)))
            validate_scene(d, "protocol", f"{s.path} (realisation {i})")
            planned.append((s, i, d["seed"], run_dir(out, s.name, i), tomli_w.dumps(d)))
    atomic_write_text(Path(out) / "ensemble.toml", plan_toml(scenes, realisations, src))
    out_list = []
    for s, i, seed, rd, text in planned:
        sp = rd / "scene.toml"
        if not is_complete(rd, s.cycles) and (not sp.exists() or sp.read_text() != text):
            atomic_write_text(sp, text)  # new, or the same scene asking for more cycles
        out_list.append((s, i, seed, rd))
    return out_list


def cycles_done(rd) -> int:
    """The last cycle in the realisation's ``cycles.csv`` (-1: none yet)."""
    p = Path(rd) / "out" / "cycles.csv"
    try:
        lines = [ln for ln in p.read_text().splitlines()[1:] if ln.strip()]
    except FileNotFoundError:
        return -1
    try:
        return int(float(lines[-1].split(",")[0])) if lines else -1
    except ValueError:
        return -1


def is_complete(rd, cycles: int) -> bool:
    """Done, with at least `cycles` cycles."""
    from ftlab.sweep.sweep import read_status

    return read_status(rd).get("state") == "done" and cycles_done(rd) >= cycles
