"""One freeze–thaw cycle of the peer's scene from one pile, under variants of
the two model differences that ftlab can switch: the void phase's drag and
the top under which voids are placed.

    NUMBA_NUM_THREADS=1 python benchmarks/peer_envelope/one_cycle_variants.py \\
        --pile RUNS/peer_env/piles/dense_j0.npz mass+ftlab uniform+ftlab mass+peer uniform+peer \\
        trans_uniform_rot_mass+ftlab trans_mass_rot_none+ftlab

A variant is DRAG+TOP[+CHUNK][+own][+lmpdamp][+wallkt0]:
- DRAG: ``mass`` (F = -m v/tau, M = -I w/tau: ftlab's default), ``uniform``
  (F = -(m_grain/tau) v, no torque: LAMMPS fix viscous, the peer's), and two
  halves of the difference: ``trans_uniform_rot_mass``, ``trans_mass_rot_none``;
- TOP: ``ftlab`` (voids under `ftlab.sim.measure.top_height`, the camera's
  silhouette top) or ``peer`` (under the peer's ``measure.pile_top``, the mean
  over lateral d-cells of the highest grain top; the rise is then also in the
  peer's definition);
- CHUNK (optional): ``ramp_chunk``, the steps between radius updates (the
  scene's 10; the peer's fix adapt: 1);
- ``own`` (optional): ``void_weight_own``, each void weighs its own m_w g
  (the peer's), instead of an equal share of the water's weight;
- ``lmpdamp`` (optional): the void contacts damped as LAMMPS's
  gran/hooke/history damps them: one damping rate gamma_n (set for two
  grains) times each pair's reduced mass, so a pair with a void at the mass
  floor has a smaller damping ratio, zeta x sqrt(m*/m*_grains): restitution
  0.674 void–grain, 0.738 void–void and void–wall for the floor mass
  (ftlab: the scene's 0.5 on every pair);
- ``wallkt0`` (optional): ``contact.wall_kt_ratio = 0``, no tangential spring
  at the walls, as the peer's LAMMPS (22 Jul 2025) ``fix wall/gran
  hooke/history`` behaves (measured: docs/reproduction.md, "The peer's walls").
Printed per variant: voids, the rise at the end of the ramp and of the hold
(mm, in the top's definition), eta_bulk after the cycle and its change.
The peer's own cycle 1 is in ``shared/bench/freeze_thaw_lammps/results/*/cycles.csv``.
"""
from __future__ import annotations

import argparse
import sys
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PEER = HERE.parents[1].parent / "shared" / "bench" / "freeze_thaw_lammps"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pile", required=True)
    ap.add_argument("variants", nargs="+")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(PEER))
    from measure import pile_top  # the peer's

    import ftlab.sim.measure as M
    from ftlab.provenance import cpu_model
    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.io import load_snapshot
    from ftlab.sim.scene import load_scene

    scene = load_scene(HERE / "peer_scene.toml")
    cfg0 = FT.FreezeThawConfig.from_table(tomllib.loads((HERE / "peer_scene.toml").read_text())["freeze_thaw"])
    pile, _ = load_snapshot(a.pile)
    d = scene.grains.diameter

    def peer_top(st, R):
        g = st.kind == 0
        x, y, z = st.pos[g].T
        return pile_top(x, y, z, st.radius[g], R, d)

    def trans_uniform_rot_mass(cfg, mass, mg):
        c = 1.0 / cfg.drag_time
        return np.column_stack([c * mg / mass, np.full(len(mass), c)])

    def trans_mass_rot_none(cfg, mass, mg):
        c = 1.0 / cfg.drag_time
        return np.column_stack([np.full(len(mass), c), np.zeros(len(mass))])

    real_top, real_drag, real_params = M.top_height, FT.void_phase_drag, FT.void_params

    def lammps_damping(scene_, cfg_, **kw):
        # LAMMPS's damping of the void contacts (lammps_ab.lammps_void_damping)
        sys.path.insert(0, str(HERE))
        from lammps_ab import lammps_void_damping

        return lammps_void_damping(real_params(scene_, cfg_, **kw), cfg_.void_mass_floor)
    eta0, _ = FT.measure(pile, scene, cfg0)
    print(f"# CPU: {cpu_model()}; pile {a.pile}: eta_bulk {eta0['eta_bulk']:.6f}, "
          f"ftlab top {1e3 * real_top(pile, scene.tube_radius):.4f} mm, "
          f"peer top {1e3 * peer_top(pile, scene.tube_radius):.4f} mm")
    print("variant | voids | rise ramp mm | rise hold mm | eta_bulk | change | CPU s")
    for v in a.variants:
        drag, top, *more = v.split("+")
        cfg = cfg0
        sc_v = scene
        for m in more:
            if m == "own":
                cfg = replace(cfg, void_weight_own=True)
            elif m == "lmpdamp":
                FT.void_params = lammps_damping
            elif m == "wallkt0":
                sc_v = replace(scene, contact=replace(scene.contact, wall_kt_ratio=0.0))
            else:
                cfg = replace(cfg, ramp_chunk=int(m))
        if drag in ("mass", "uniform"):
            cfg = replace(cfg, drag_law=drag)
        else:
            FT.void_phase_drag = {"trans_uniform_rot_mass": trans_uniform_rot_mass,
                                  "trans_mass_rot_none": trans_mass_rot_none}[drag]
        M.top_height = peer_top if top == "peer" else real_top
        t = time.process_time()
        try:
            st, info = FT.run_cycle(pile, sc_v, cfg, threads=1)
        finally:
            M.top_height, FT.void_phase_drag, FT.void_params = real_top, real_drag, real_params
        row, _ = FT.measure(st, sc_v, cfg0)
        print(f"{v} | {info['n_voids']} | {info['rise_ramp_mm']:.4f} | {info['rise_mm']:.4f} | "
              f"{row['eta_bulk']:.6f} | {row['eta_bulk'] - eta0['eta_bulk']:+.6f} | {time.process_time() - t:.0f}",
              flush=True)


if __name__ == "__main__":
    main()
