"""Scenes: a TOML file describing one simulation, loaded into frozen dataclasses.

Every key, its unit, default and effect are documented in ``docs/scenes.md``.
Every table, ``[freeze_thaw]`` included (`ftlab.sim.freeze_thaw.FreezeThawConfig`),
goes through one validator (`ftlab.sim.config.read_table`), which rejects
unknown keys and wrong types naming file, table and key. ``None`` means
"inherit" (the key named in the field's comment); in TOML it is spelled by
leaving the key out. `Scene.to_toml` writes every resolved default out;
runs record it as ``RUN/scene.toml``. The ``[container]`` table becomes the
one container type, `ftlab.containers.Container` (``Scene.container``), and is
written back from it.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from ftlab.containers import Container
from ftlab.errors import InputError
from ftlab.sim.config import check_value, read_table, table_dict


@dataclass(frozen=True)
class _ContainerTable:
    """The keys of ``[container]``, as the validator reads them; the scene
    holds the `Container` they describe (`container_from_table`). kind:
    "cylinder" (diameter, bottom, lid) or "box" (size, periodic; walls on
    non-periodic faces)."""

    kind: str = "cylinder"
    diameter: float = 0.010          # m, inner diameter of the tube
    bottom: bool = True              # flat bottom at z = 0
    lid_height: float = 0.0          # m; 0 = no lid
    size: tuple = (0.010, 0.010, 0.010)   # m, box [0, size)
    periodic: tuple = (True, True, False)


def container_from_table(t: _ContainerTable) -> Container:
    """The `Container` a checked ``[container]`` table describes."""
    bottom = 0.0 if t.bottom else None
    lid = t.lid_height if t.lid_height > 0 else None
    if t.kind == "cylinder":
        return Container.cylinder(t.diameter / 2.0, bottom=bottom, lid=lid)
    return Container.box((0.0, 0.0, 0.0), t.size, periodic=t.periodic, bottom=bottom, lid=lid)


def container_table(c: Container) -> dict:
    """``c`` as the ``[container]`` table of a scene TOML (the inverse of
    `container_from_table`; keys its kind does not use keep their defaults)."""
    if c.kind == "none" or c.bottom not in (None, 0.0) or c.center != (0.0, 0.0) or c.lo != (0.0, 0.0, 0.0):
        raise InputError(f"scene: {c!r} has no [container] table form (a tube about the z axis or a box "
                         "from the origin, with the floor at z = 0 or none)")
    kw = dict(kind=c.kind, bottom=c.bottom is not None, lid_height=0.0 if c.lid is None else c.lid)
    if c.kind == "cylinder":
        kw["diameter"] = 2.0 * c.radius
    else:
        kw.update(size=c.hi, periodic=c.periodic)
    return table_dict(_ContainerTable(**kw))


@dataclass(frozen=True)
class GrainsCfg:
    """``[grains]``."""

    count: int = 1850
    diameter: float = 0.001          # m, mean diameter
    size_spread: float = 0.0         # diameters uniform in d (1 +- size_spread)
    density: float = 2500.0          # kg/m^3


@dataclass(frozen=True)
class ContactCfg:
    """``[contact]``: the grain-grain and grain-wall law."""

    model: str = "linear"            # "linear" | "hertz"
    kn: float = 5000.0               # N/m (linear); Pa, K_h = 4/3 E* (hertz)
    restitution: float = 0.5
    kt_ratio: float = 2.0 / 7.0
    damping_t_ratio: float = 0.5
    friction: float = 0.5
    rolling_friction: float = 0.0
    wall_kn: float | None = None     # None: same as kn
    wall_restitution: float | None = None   # None: same as restitution
    wall_friction: float | None = None      # None: same as friction
    wall_rolling_friction: float | None = None  # None: same as rolling_friction
    wall_kt_ratio: float | None = None      # None: same as kt_ratio; 0 = no tangential spring at the walls (the LAMMPS peer's wall/gran, docs/reproduction.md)


@dataclass(frozen=True)
class GravityCfg:
    """``[gravity]``: acceleration along -z."""

    g: float = 9.81                  # m/s^2


@dataclass(frozen=True)
class TimeCfg:
    """``[time]``."""

    dt: object = "auto"              # s, or "auto" = dt_fraction x t_c
    dt_fraction: float = 0.02        # dt = t_c / 50 (the LAMMPS scene)
    skin: float = 0.15               # Verlet skin, in grain diameters


@dataclass(frozen=True)
class StabilityCfg:
    """``[stability]``."""

    max_overlap: float = 0.1         # fraction of the smaller diameter
    check_energy: bool = True
    check_every: int = 200           # steps
    energy_tol: float = 0.05


@dataclass(frozen=True)
class OutputCfg:
    """``[output]``."""

    snapshot_every: int = 200_000    # steps between checkpoints (0 = only at the end)
    dump: bool = True                # write a LAMMPS text dump of the final state


@dataclass(frozen=True)
class PrepCfg:
    """``[prep]``: pile preparation by raining grains from a loose column."""

    method: str = "rain"             # only "rain" for now
    friction: float | None = None          # mu during deposition (None: contact.friction)
    wall_friction: float | None = None     # mu_wall during deposition (None: prep.friction)
    rolling_friction: float | None = None  # mu_r during deposition (None: contact.rolling_friction)
    column_height: float = 0.0       # m, insertion column top; 0 = auto (loose column)
    column_fraction: float = 0.30    # auto column: grains fill this volume fraction of it
    ke_threshold: float = 1e-6       # static when KE per grain < ke_threshold m g d
    check_every: int = 10_000        # steps between static checks (LAMMPS chunk)
    max_time: float = 0.6            # s of simulated time before giving up
    settle_time_after: float = 0.02  # s with the final friction after deposition (if it differs)


@dataclass(frozen=True)
class Scene:
    """A resolved scene. ``source``: the file it came from (not written out)."""

    name: str = "scene"
    seed: int = 1
    container: Container = field(default_factory=lambda: container_from_table(_ContainerTable()))
    grains: GrainsCfg = field(default_factory=GrainsCfg)
    contact: ContactCfg = field(default_factory=ContactCfg)
    gravity: GravityCfg = field(default_factory=GravityCfg)
    time: TimeCfg = field(default_factory=TimeCfg)
    stability: StabilityCfg = field(default_factory=StabilityCfg)
    output: OutputCfg = field(default_factory=OutputCfg)
    prep: PrepCfg = field(default_factory=PrepCfg)
    freeze_thaw: object = None       # ftlab.sim.freeze_thaw.FreezeThawConfig, None: no [freeze_thaw]
    water: object = None             # ftlab.sim.water.WaterCfg, None: no [water] (dry grains)
    source: str = ""

    def to_toml(self) -> str:
        """TOML with every resolved value written out (tomli_w)."""
        import tomli_w

        d = {"name": self.name, "seed": self.seed}
        for name in TABLES:
            d[name] = container_table(self.container) if name == "container" else table_dict(getattr(self, name))
        if self.freeze_thaw is not None:
            d["freeze_thaw"] = table_dict(self.freeze_thaw)
        if self.water is not None:
            d["water"] = table_dict(self.water)
        return tomli_w.dumps(d)

    def prep_friction(self) -> tuple[float, float, float]:
        """(mu, mu_wall, mu_roll) while the pile is deposited, the "inherit"
        keys of ``[prep]`` resolved."""
        p, c = self.prep, self.contact
        mu = c.friction if p.friction is None else p.friction
        muw = mu if p.wall_friction is None else p.wall_friction
        mur = c.rolling_friction if p.rolling_friction is None else p.rolling_friction
        return mu, muw, mur

    # -------- derived quantities (SI) --------
    @property
    def grain_mass(self) -> float:
        g = self.grains
        return g.density * math.pi / 6.0 * g.diameter**3

    @property
    def tube_radius(self) -> float:
        """The tube's radius (m): ``container.radius`` (0 for a box)."""
        return self.container.cyl_r

    def collision_time(self) -> float:
        """t_c of a grain-grain collision of two mean grains (s)."""
        from ftlab.sim.engine import collision_time

        c = self.contact
        kn = c.kn
        if c.model == "hertz":
            # stiffness at an overlap of 1 % of d (see docs/scenes.md)
            reff = self.grains.diameter / 4.0
            kn = 1.5 * c.kn * math.sqrt(reff * 0.01 * self.grains.diameter)
        return float(collision_time(kn, self.grain_mass / 2.0, c.restitution))

    def wall_collision_time(self) -> float:
        """t_c of a mean grain hitting a wall (s), with ``contact.wall_kn``
        (``kn`` when left out, None) and ``wall_restitution``; inf without walls."""
        from ftlab.sim.engine import collision_time

        c, k = self.contact, self.container
        if k.kind == "box" and all(k.periodic[:2]) and k.bottom is None and k.lid is None:
            return math.inf
        kn = c.kn if c.wall_kn is None else c.wall_kn
        e = c.restitution if c.wall_restitution is None else c.wall_restitution
        if c.model == "hertz":
            r = self.grains.diameter / 2.0
            kn = 1.5 * kn * math.sqrt(r * 0.01 * self.grains.diameter)
        return float(collision_time(kn, self.grain_mass, e))

    def resolved_dt(self) -> float:
        """The time step (s): ``time.dt``, or for "auto" ``dt_fraction`` x
        the shorter of the grain-grain and grain-wall collision times (a
        stiff ``contact.wall_kn`` sets the limit then, and "auto" follows it)."""
        dt = self.time.dt
        if isinstance(dt, str):
            return self.time.dt_fraction * min(self.collision_time(), self.wall_collision_time())
        return float(dt)

    def engine_params(self, *, friction=None, wall_friction=None, rolling_friction=None,
                      n_kinds: int = 1):
        """`ftlab.sim.engine.Params` for grains (kind 0) in this scene's container."""
        from ftlab.sim.engine import Params

        c = self.contact
        mu = c.friction if friction is None else friction
        muw = (mu if c.wall_friction is None else c.wall_friction) if wall_friction is None \
            else wall_friction
        mur = c.rolling_friction if rolling_friction is None else rolling_friction
        murw = mur if c.wall_rolling_friction is None else c.wall_rolling_friction
        st = self.stability
        return Params.make(
            container=self.container, dt=self.resolved_dt(),
            skin=self.time.skin * self.grains.diameter, n_kinds=n_kinds, kn=c.kn,
            restitution=c.restitution, kt_ratio=c.kt_ratio, damping_t_ratio=c.damping_t_ratio,
            mu=mu, mu_roll=mur, overlap_limit=st.max_overlap,
            wall_kn=c.kn if c.wall_kn is None else c.wall_kn,
            wall_restitution=c.restitution if c.wall_restitution is None else c.wall_restitution,
            wall_mu=muw, wall_mu_roll=murw, gravity=(0.0, 0.0, -self.gravity.g), model=c.model,
            wall_kt_ratio=c.kt_ratio if c.wall_kt_ratio is None else c.wall_kt_ratio,
            check_energy=st.check_energy, check_every=st.check_every, energy_tol=st.energy_tol)


#: the most grains a scene may ask for (``grains.count``)
MAX_GRAINS = 1_000_000

TABLES = {"container": _ContainerTable, "grains": GrainsCfg, "contact": ContactCfg,
          "gravity": GravityCfg, "time": TimeCfg, "stability": StabilityCfg,
          "output": OutputCfg, "prep": PrepCfg}
TOP_KEYS = {"name": "str", "seed": "int"}


def scene_from_dict(data: dict, source: str = "<dict>") -> Scene:
    """Build and validate a Scene from a parsed TOML dict."""
    from ftlab.sim.freeze_thaw import FreezeThawConfig
    from ftlab.sim.water import WaterCfg

    kw = {}
    for key, value in data.items():
        if key in TOP_KEYS:
            kw[key] = check_value(f"{source}", key, TOP_KEYS[key], None, value)
        elif key == "freeze_thaw":
            kw[key] = FreezeThawConfig.from_table(value, source)
        elif key == "water":
            kw[key] = WaterCfg.from_table(value, source)
        elif key in TABLES:
            kw[key] = read_table(TABLES[key], value, f"{source}: table [{key}]")
        else:
            raise InputError(f"{source}: unknown table or key '{key}'; known: "
                             + ", ".join(sorted([*TOP_KEYS, *TABLES, "freeze_thaw", "water"])))
    table = kw.pop("container", _ContainerTable())
    sc = Scene(**kw, source=source)
    _validate(sc, table, source)
    return replace(sc, container=container_from_table(table))


def load_scene(path, overrides: dict | None = None) -> Scene:
    """Read and validate a scene TOML file. Raises InputError naming the
    file, table and key of the first problem. ``overrides``: dotted keys
    set before validation (`ftlab.sim.overrides.apply_overrides`; the
    ``--set`` of ``ftlab sim run``)."""
    from ftlab.sim.overrides import apply_overrides

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: scene file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text (UTF-8) file: byte 0x{exc.object[exc.start]:02x} at "
                         f"offset {exc.start}; a scene is a TOML text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    if overrides:
        data = apply_overrides(data, overrides, where=f"{path} --set")
    return scene_from_dict(data, str(path))


def _validate(sc: Scene, c: _ContainerTable, src: str):
    def bad(table, key, msg):
        raise InputError(f"{src}: table [{table}]: key '{key}' {msg}")

    if not 0 <= sc.seed < 2**63:
        raise InputError(f"{src}: key 'seed' is {sc.seed}; expected an integer in [0, 2**63)")
    if c.kind not in ("cylinder", "box"):
        bad("container", "kind", f"is {c.kind!r}, expected 'cylinder' or 'box'")
    if c.kind == "cylinder" and not c.diameter > 0:
        bad("container", "diameter", "must be > 0 (m)")
    if c.kind == "box" and not all(x > 0 for x in c.size):
        bad("container", "size", "must be > 0 on each axis (m)")
    if c.lid_height < 0:
        bad("container", "lid_height", "must be >= 0 (0 = no lid)")
    g = sc.grains
    if not 0 <= g.count <= MAX_GRAINS:
        bad("grains", "count", f"is {g.count}; expected 0 <= count <= {MAX_GRAINS} (the pour places "
            "grains one by one; larger packings are beyond one ftlab run)")
    if not g.diameter > 0:
        bad("grains", "diameter", "must be > 0 (m)")
    if not 0 <= g.size_spread < 1:
        bad("grains", "size_spread", "must be in [0, 1)")
    if not g.density > 0:
        bad("grains", "density", "must be > 0 (kg/m^3)")
    if c.kind == "cylinder" and g.diameter * (1 + g.size_spread) >= c.diameter:
        bad("grains", "diameter", f"must be smaller than the tube diameter {c.diameter}")
    k = sc.contact
    if k.model not in ("linear", "hertz"):
        bad("contact", "model", f"is {k.model!r}, expected 'linear' or 'hertz'")
    if not k.kn > 0:
        bad("contact", "kn", "must be > 0")
    for key in ("restitution",):
        if not 0 <= getattr(k, key) <= 1:
            bad("contact", key, "must be in [0, 1]")
    for key in ("kt_ratio", "damping_t_ratio", "friction", "rolling_friction"):
        if getattr(k, key) < 0:
            bad("contact", key, "must be >= 0")
    if k.wall_restitution is not None and k.wall_restitution > 1:
        bad("contact", "wall_restitution", "must be <= 1 (leave it out: same as restitution)")
    if k.wall_kn == 0:
        bad("contact", "wall_kn", "must be > 0 (leave it out: same as kn)")
    if k.wall_kt_ratio is not None and not math.isfinite(k.wall_kt_ratio):
        bad("contact", "wall_kt_ratio", "must be a finite number >= 0 (leave it out: same as kt_ratio)")
    t = sc.time
    if isinstance(t.dt, str):
        if t.dt != "auto":
            bad("time", "dt", f"is {t.dt!r}, expected a number (s) or \"auto\"")
    elif isinstance(t.dt, bool) or not isinstance(t.dt, (int, float)) or not t.dt > 0:
        bad("time", "dt", f"is {t.dt!r}, expected a positive number (s) or \"auto\"")
    if not 0 < t.dt_fraction <= 0.2:
        bad("time", "dt_fraction", "must be in (0, 0.2] (stability limit t_c/5)")
    if not t.skin > 0:
        bad("time", "skin", "must be > 0 (grain diameters)")
    s = sc.stability
    if not s.max_overlap > 0:
        bad("stability", "max_overlap", "must be > 0")
    if s.check_every < 1:
        bad("stability", "check_every", "must be >= 1")
    p = sc.prep
    if p.method != "rain":
        bad("prep", "method", f"is {p.method!r}, expected 'rain'")
    if not p.ke_threshold > 0:
        bad("prep", "ke_threshold", "must be > 0")
    if not p.max_time > 0:
        bad("prep", "max_time", "must be > 0 (s)")
    if p.check_every < 1:
        bad("prep", "check_every", "must be >= 1")
    if not 0 < p.column_fraction < 0.5:
        bad("prep", "column_fraction", "must be in (0, 0.5)")
    if sc.output.snapshot_every < 0:
        bad("output", "snapshot_every", "must be >= 0")
    if sc.water is not None:
        from ftlab.sim.water import check_grains

        check_grains(sc.water, g.density, src)


def check_pourable(scene: Scene) -> None:
    """Raise InputError unless ``scene`` can be poured into a pile
    (``ftlab.sim.pile.make_pile``): at least one grain, and a tube wide
    enough to read the pile's height in."""
    src = scene.source or scene.name
    if scene.grains.count < 1:
        raise InputError(f"{src}: [grains] count = {scene.grains.count}: "
                         "a pile needs at least one grain (set grains.count >= 1)")
    d_max = scene.grains.diameter * (1 + scene.grains.size_spread)
    if scene.container.kind == "cylinder" and scene.tube_radius < (0.5 * math.sqrt(2) + 1) * d_max:
        # measure.top_height reads the surface in d x d cells within R - d of
        # the axis; the nearest cell centre lies sqrt(2)/2 d from it
        raise InputError(f"{src}: [container] diameter = {2 * scene.tube_radius:g} m "
                         f"is too narrow for grains of {d_max:g} m: the pile height (eta_height) needs "
                         f"diameter >= {2 * (0.5 * math.sqrt(2) + 1) * d_max:.4g} m")
