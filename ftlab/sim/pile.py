"""Pile preparation: grains rained in from a loose column until static.

Protocol (the LAMMPS reference's ``pour.in``): N grains are placed at random
without overlap (gap >= 2 % of d) in the column r < R - 0.55 d,
0.55 d < z < column_height, at rest; they fall under gravity with the
*preparation* friction (``[prep] friction``), in chunks of
``prep.check_every`` steps, until the kinetic energy per grain is below
``prep.ke_threshold`` m g d (static). If the preparation friction differs
from the scene's, the friction is then set to the scene's value and the pile
settles again to the same criterion. The preparation friction steers the
packing: high friction -> loose, zero friction -> dense (see docs/sim.md for
the measured eta per setting).
"""
from __future__ import annotations

import math
import sys
import time as _time
from pathlib import Path

import numpy as np

from ftlab.errors import InputError
from ftlab.provenance import atomic_write_text, host, versions, write_json
from ftlab.sim.scene import Scene, check_pourable, load_scene
from ftlab.sim.state import State


def insertion_column_height(scene: Scene) -> float:
    """Top of the insertion column (m): prep.column_height, or (auto) the
    height at which the grains fill ``prep.column_fraction`` of the column
    r < R - 0.55 d above 0.55 d."""
    p, g = scene.prep, scene.grains
    if p.column_height > 0:
        return p.column_height
    d = g.diameter
    rc = scene.tube_radius - 0.55 * d if scene.container.kind == "cylinder" else None
    area = math.pi * rc**2 if rc is not None else float(np.prod(scene.container.lengths[:2]))
    vol = g.count * math.pi / 6 * d**3 * (1 + 3 * g.size_spread**2 / 3)
    return 0.55 * d + vol / (p.column_fraction * area)


def random_column(scene: Scene, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random non-overlapping positions (N,3) and radii (N,) in the insertion
    column (gap >= 2 % of the pair's mean diameter), by rejection with a cell grid."""
    g, c = scene.grains, scene.container
    n = g.count
    d = g.diameter
    diam = d * (1 + g.size_spread * (2 * rng.random(n) - 1)) if g.size_spread > 0 else np.full(n, d)
    rad = diam / 2
    ztop = insertion_column_height(scene)
    dmax = float(diam.max()) * 1.02
    grid: dict = {}
    pos = np.zeros((n, 3))
    tries = 0
    for i in range(n):
        ri = rad[i]
        while True:
            tries += 1
            if tries > 2000 * max(n, 1):
                raise InputError(
                    f"{scene.source}: table [prep]: could not place {n} grains without overlap in the "
                    f"insertion column (top {ztop:.4g} m); raise prep.column_height or lower grains.count")
            if c.kind == "cylinder":
                rr = (scene.tube_radius - 1.1 * ri) * math.sqrt(rng.random())
                a = 2 * math.pi * rng.random()
                q = np.array([rr * math.cos(a), rr * math.sin(a), 1.1 * ri + (ztop - 1.1 * ri) * rng.random()])
            else:
                L = c.lengths
                q = rng.random(3) * L
                q[2] = 1.1 * ri + (ztop - 1.1 * ri) * rng.random()
                for ax in range(2):
                    if not c.periodic[ax]:
                        q[ax] = 1.1 * ri + (L[ax] - 2.2 * ri) * rng.random()
            key = tuple(np.floor(q / dmax).astype(int))
            ok = True
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        for j in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                            if np.sum((pos[j] - q) ** 2) < (1.02 * (ri + rad[j])) ** 2:
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[i] = q
                grid.setdefault(key, []).append(i)
                break
    return pos, rad


def ke_per_grain(engine, scene: Scene) -> float:
    """Kinetic energy per grain in units of m g d."""
    s = engine.state
    g = scene.gravity.g if scene.gravity.g > 0 else 1.0
    return engine.kinetic_energy() / (max(s.n, 1) * scene.grain_mass * g * scene.grains.diameter)


def ke_hotspot(state: State) -> dict:
    """Where the kinetic energy of a pile sits: the grain holding the most
    (its id, height over its diameter, share of the total and the
    rotational part of that share). A pile that will not go static is often
    one rattler: with no rolling friction nothing damps a grain that rolls,
    or spins about its contact normal, on the floor."""
    e_t = 0.5 * state.mass * (state.vel ** 2).sum(1)
    e_r = 0.5 * state.inertia * (state.omega ** 2).sum(1)
    e = e_t + e_r
    tot = float(e.sum())
    if state.n == 0 or not tot > 0.0:
        return {"share": 0.0}
    i = int(np.argmax(e))
    return {"id": int(state.id[i]), "z_over_d": float(state.pos[i, 2] / (2 * state.radius[i])),
            "share": float(e[i] / tot), "rotational_share": float(e_r[i] / e[i])}


def settle(engine, scene: Scene, *, max_time: float, chunk: int, threshold: float,
           on_chunk=None, quiet: bool = True, desc: str = "settle",
           t_end: float | None = None) -> tuple[bool, float]:
    """Run in chunks of ``chunk`` steps until KE per grain < threshold m g d
    or ``max_time`` s of simulated time pass (or, if given, until the
    simulated time ``t_end`` s: a resumed settle keeps its original
    deadline). ``on_chunk()`` is called after every chunk that did not end
    the settle, so a checkpoint written there is never the last state.
    Returns (static, ke)."""
    if t_end is None:
        t_end = engine.state.time + max_time
    ke = ke_per_grain(engine, scene)
    bar = None
    if not quiet:
        from tqdm.auto import tqdm

        left = max(t_end - engine.state.time, 0.0)
        bar = tqdm(total=math.ceil(left / engine.params.dt), desc=desc, unit="step",
                   unit_scale=True, file=sys.stderr, mininterval=1.0)
    try:
        t0 = _time.perf_counter()
        while engine.state.time < t_end - 0.5 * engine.params.dt:
            engine.run(chunk)
            ke = ke_per_grain(engine, scene)
            if bar is not None:
                bar.update(chunk)
                el = _time.perf_counter() - t0
                bar.set_postfix_str(f"t={engine.state.time:.4f}s KE/mgd={ke:.2e} "
                                    f"{engine.stats['steps'] / max(el, 1e-9):.0f} steps/s", refresh=False)
            if ke < threshold:
                return True, ke
            if on_chunk is not None:
                on_chunk()
    finally:
        if bar is not None:
            bar.close()
    return False, ke


def initial_state(scene: Scene) -> State:
    """Grains at rest in the insertion column (seeded by scene.seed)."""
    rng = np.random.default_rng(scene.seed)
    pos, rad = random_column(scene, rng)
    st = State.spheres(pos, rad, scene.grains.density, seed=scene.seed)
    import json

    st.rng_state = json.dumps(rng.bit_generator.state)
    return st


def _claim_out(out: Path, toml: str, resume: bool) -> State | None:
    """Check that ``out`` may take this pile and write ``scene.toml``.
    Returns the finished pile when ``out`` already holds it (``resume``)."""
    from ftlab.sim.io import load_snapshot

    if (out / "manifest.json").exists() and not resume:
        raise InputError(f"{out}: already holds a run (manifest.json); choose another --out or use --resume")
    if (out / "scene.toml").exists():
        if (out / "scene.toml").read_text() != toml:
            raise InputError(f"{out}: holds a run of a different scene (scene.toml differs); "
                             "choose another --out")
        if (out / "manifest.json").exists() and resume:
            return load_snapshot(out / "pile.npz")[0]
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "scene.toml", toml)
    return None


def _pour(scene: Scene, ckpt: Path | None, resume: bool, quiet: bool) -> dict:
    """Deposit, then (when the preparation friction differs from the
    scene's) resettle at the scene's friction.

    Bit-exact resume: every ``output.snapshot_every`` steps, and at the
    switch from deposit to resettle, the state is checkpointed (when
    ``ckpt`` is given) and the engine restarts from it (`Engine.restart`),
    whether or not a file is written. A run resumed from a checkpoint
    therefore repeats the uninterrupted run exactly; deadlines are absolute
    simulated times (deposit: ``prep.max_time``; resettle: the deposit's end
    plus its budget), so a resume does not extend them."""
    from ftlab.sim.engine import Engine
    from ftlab.sim.io import load_snapshot, save_snapshot

    p = scene.prep
    mu, muw, mur = scene.prep_friction()
    prep_params = scene.engine_params(friction=mu, wall_friction=muw, rolling_friction=mur)
    final_params = scene.engine_params()
    if scene.water is not None and scene.water.pour:
        # poured into water (docs/freeze_thaw.md, "Water"): single-grain drag, not hindered
        from ftlab.sim.water import wet_params

        prep_params = wet_params(prep_params, scene, scene.water)
        final_params = wet_params(final_params, scene, scene.water)
    same = (mu == scene.contact.friction and muw == final_params.wall_mu[0]
            and mur == scene.contact.rolling_friction)
    phase, wall_before, dep = "deposit", 0.0, {}
    if resume and ckpt is not None and ckpt.exists():
        st, extra = load_snapshot(ckpt)
        phase = extra.get("phase", "deposit")
        wall_before = float(extra.get("wall_s", 0.0))
        dep = {k: extra[k] for k in ("deposit_static", "deposit_ke", "deposit_time_s") if k in extra}
    else:
        st = initial_state(scene)
    # rows back in cell order every 1000 steps (the rain scrambles them; ids kept)
    eng = Engine(st, prep_params if phase == "deposit" else final_params, sort_every=1000)
    t0 = _time.perf_counter()
    last_ck = [st.step]

    def checkpoint():
        if ckpt is not None:
            save_snapshot(ckpt, eng.state, extra={"phase": phase, **dep,
                                                  "wall_s": wall_before + _time.perf_counter() - t0})
        last_ck[0] = eng.state.step
        eng.restart()

    def on_chunk():
        every = scene.output.snapshot_every
        if every > 0 and eng.state.step - last_ck[0] >= every:
            checkpoint()

    if phase == "deposit":
        static, ke = settle(eng, scene, max_time=p.max_time, t_end=p.max_time, chunk=p.check_every,
                            threshold=p.ke_threshold, on_chunk=on_chunk, quiet=quiet,
                            desc=f"pour mu={mu:g}")
        phase = "resettle"
        dep = {"deposit_static": bool(static), "deposit_ke": float(ke), "deposit_time_s": eng.state.time}
        if not same:
            eng.set_params(final_params)
        checkpoint()
    deposit_static = bool(dep.get("deposit_static", True))
    static, ke = deposit_static, float(dep.get("deposit_ke", math.nan))
    t_dep = float(dep.get("deposit_time_s", eng.state.time))
    if not same:
        static, ke = settle(eng, scene, max_time=0.0, t_end=t_dep + max(p.max_time, p.settle_time_after),
                            chunk=p.check_every, threshold=p.ke_threshold, on_chunk=on_chunk,
                            quiet=quiet, desc=f"settle mu={scene.contact.friction:g}")
    if not math.isfinite(ke):  # a checkpoint from before the deposit outcome was kept
        ke = ke_per_grain(eng, scene)
    return {"engine": eng, "static": bool(static), "deposit_static": deposit_static, "ke": ke,
            "t_dep": t_dep, "wall_s": wall_before + _time.perf_counter() - t0,
            "friction": (mu, muw, mur)}


def _warn_unsettled(scene: Scene, ke: float, hot: dict) -> None:
    p = scene.prep
    what = ""
    if hot["share"] > 0.5:
        what = (f"; one grain (id {hot['id']}, at z = {hot['z_over_d']:.2f} d) holds "
                f"{100 * hot['share']:.0f} % of it, {100 * hot['rotational_share']:.0f} % of "
                "that as spin: a rattler, which contact.rolling_friction > 0 would damp")
    print(f"ftlab: warning: pile not static after {p.max_time:g} s of simulated time "
          f"(KE per grain {ke:.3g} m g d > prep.ke_threshold {p.ke_threshold:g}{what}); "
          "raise prep.max_time", file=sys.stderr)


def make_pile(scene, out_dir=None, resume: bool = False, quiet: bool = False) -> State:
    """Prepare a static pile for ``scene`` (a Scene or a path to one).

    Writes, when ``out_dir`` is given: ``scene.toml`` (resolved),
    ``snapshots/pile_checkpoint.npz`` (every ``output.snapshot_every``
    steps, atomic), ``pile.npz`` (final snapshot), ``pile.dump`` (LAMMPS text
    dump), ``manifest.json`` (versions, seed, resolved scene, ``steps``,
    ``wall_s``, host, ``static``, ``ke_per_grain``, packing fractions).
    ``resume``: continue from the checkpoint of a killed run in ``out_dir``;
    the pile is then bit-identical to an uninterrupted run's (same build and
    thread count; see `_pour`). Returns the final State.
    """
    from ftlab.sim.io import save_snapshot, write_xyz
    from ftlab.sim.measure import pile_summary

    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    check_pourable(scene)
    out = Path(out_dir) if out_dir is not None else None
    toml = scene.to_toml()
    if out is not None:
        done = _claim_out(out, toml, resume)
        if done is not None:
            return done
    ckpt = out / "snapshots" / "pile_checkpoint.npz" if out else None
    r = _pour(scene, ckpt, resume, quiet)
    eng = r["engine"]
    st = eng.state
    hot = ke_hotspot(st)
    if not r["static"] and not quiet:
        _warn_unsettled(scene, r["ke"], hot)
    summary = pile_summary(st, scene.tube_radius) if scene.container.kind == "cylinder" else {}
    if out is not None:
        mu, muw, mur = r["friction"]
        save_snapshot(out / "pile.npz", st, extra={"phase": "done"})
        if scene.output.dump:
            write_xyz(out / "pile.dump", st)
        write_json(out / "manifest.json", {
            "kind": "pile", "versions": versions(), "seed": scene.seed,
            "scene": scene.source, "scene_resolved": toml, "dt_s": eng.params.dt,
            "t_collision_s": eng.t_collision, "steps": int(st.step), "wall_s": r["wall_s"],
            "sim_time_s": st.time, "deposit_time_s": r["t_dep"],
            "us_per_particle_step": 1e6 * eng.stats["wall_s"] / max(1, eng.stats["steps"] * st.n),
            "threads": eng.threads, "list_builds": eng.stats["list_builds"],
            "static": r["static"], "deposit_static": r["deposit_static"], "ke_per_grain_mgd": r["ke"],
            "ke_top_grain": hot,
            "prep_friction": mu, "prep_wall_friction": muw,
            "prep_rolling_friction": mur, "pile": summary, "host": host()})
        if ckpt.exists():
            ckpt.unlink()
    st.extra_pile = {"static": r["static"], "deposit_static": r["deposit_static"],
                     "ke_per_grain_mgd": r["ke"], "wall_s": r["wall_s"], "steps": int(st.step),
                     **summary}
    return st
