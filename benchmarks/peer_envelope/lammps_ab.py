"""ftlab against the LAMMPS freeze-thaw peer from the *same* state, step by step.

Where the one-cycle variants (`one_cycle_variants.py`) compare two codes
after a whole cycle, this script starts both from one state and compares
them as they go, so a model difference shows before chaos hides it:

    LMP_PYTHON=/path/to/lammps-venv/bin/python python benchmarks/peer_envelope/lammps_ab.py wall
    LMP_PYTHON=... python benchmarks/peer_envelope/lammps_ab.py void-phase --steps 12000 --work DIR

``wall``: one grain pressed 1.5 um into the tube wall, sliding along it (and
one pair of spheres for comparison), run by LAMMPS (`pair gran/hooke/history`,
`fix wall/gran hooke/history`, the peer's coefficients) and by ftlab with its
default wall and with ``contact.wall_kt_ratio = 0``; prints the tangential
force after one step and the velocity and spin after 100.

``void-phase``: the peer's dense start dump, its voids and links (its own
`find_voids` / `find_bonds`, which give ftlab's to 1e-13 d), its drag
(`fix viscous` m_grain/tau), each void's own weight, radii ramped every step
to 1.03 over 10 000 steps, then held: LAMMPS for ``--steps`` steps, and ftlab
from the same arrays under each ``--variant`` (``peer``: the peer's settings
in ftlab's keys with LAMMPS's contact damping of the voids; ``peer_wallkt0``:
the same with no tangential spring at the walls); prints the pile-top rise
(the peer's `pile_top`) and the spread of the velocities against LAMMPS's.

LAMMPS: ``python3.11 -m venv V && V/bin/pip install lammps mpich numpy scipy``
(LAMMPS 22 Jul 2025 here); ``LD_LIBRARY_PATH=V/lib`` may be needed.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = HERE.parents[2] / "shared" / "bench"
PEER = SHARED / "freeze_thaw_lammps"
DENSE = PEER / "dense_pour" / "settled_mu0_N1850.dump"

D, RHO, KN, E_N, MU = 1e-3, 2500.0, 5000.0, 0.5, 0.5
M = RHO * math.pi / 6 * D**3
ZETA = -math.log(E_N) / math.sqrt(math.pi**2 + math.log(E_N) ** 2)


def _lammps_consts():
    meff = M / 2
    gn = 2 * ZETA * math.sqrt(KN / meff)
    gnw = 2 * ZETA * math.sqrt(KN / M)
    tc = math.pi / (math.sqrt(KN / meff) * math.sqrt(1 - ZETA**2))
    return dict(kt=2 / 7 * KN, gn=gn, gt=0.5 * gn, gnw=gnw, gtw=0.5 * gnw, dt=tc / 50)


def lammps_void_damping(p, floor):
    """Params ``p`` (grains kind 0, voids kind 1) with the void contacts damped
    as LAMMPS's gran/hooke/history damps them: one gamma_n, set for two
    grains (m* = m/2), times each pair's reduced mass, so a pair's damping
    ratio is zeta sqrt(m*_pair / (m/2)). For voids at the mass floor f
    (m_void = f m_grain): void-grain m* = f/(1+f) m, void-void f/2 m,
    void-wall f m (a wall: m* = m). Returned as the restitutions that give
    those ratios in ftlab's law (0.674, 0.738, 0.738 at f = 0.2)."""
    e = float(p.restitution[0, 0])
    z0 = -math.log(e) / math.sqrt(math.pi**2 + math.log(e) ** 2)

    def rest(ratio):
        z = z0 * math.sqrt(ratio)
        return math.exp(-math.pi * z / math.sqrt(1 - z * z))

    e_vg, e_vv, e_vw = rest((floor / (1 + floor)) / 0.5), rest((floor / 2) / 0.5), rest(floor)
    return p.with_(restitution=np.array([[e, e_vg], [e_vg, e_vv]]),
                   wall_restitution=np.array([float(p.wall_restitution[0]), e_vw]))


# ------------------------------------------------------------- LAMMPS side
def lammps_single(case: dict) -> dict:
    """One or two spheres in LAMMPS (run in the LAMMPS venv): 'wall' = one
    grain near the cylinder wall R = 5 mm, 'pair' = a grain at the origin and
    a second sphere at case['x2']."""
    from lammps import lammps

    c = _lammps_consts()
    lmp = lammps(cmdargs=["-screen", "none", "-log", "none"])
    cmds = ["units si", "atom_style sphere", "boundary f f f", "newton off", "comm_modify vel yes",
            "region box block -0.006 0.006 -0.006 0.006 -0.01 0.01", "create_box 1 box"]
    if case["kind"] == "wall":
        cmds.append("create_atoms 1 single {} {} {}".format(*case["x"]))
    else:
        cmds += ["create_atoms 1 single 0 0 0", "create_atoms 1 single {} {} {}".format(*case["x2"])]
    cmds += ["set atom * diameter 0.001", f"set atom * density {RHO}",
             f"pair_style gran/hooke/history {KN} {c['kt']} {c['gn']} {c['gt']} {MU} 1", "pair_coeff * *",
             "neighbor 0.00015 bin", "fix integ all nve/sphere", f"timestep {c['dt']}"]
    if case["kind"] == "wall":
        cmds.append(f"fix wcyl all wall/gran hooke/history {KN} {c['kt']} {c['gnw']} {c['gtw']} {MU} 1 zcylinder 0.005")
    else:
        cmds += [f"set atom 2 diameter {2 * case['r2']}", f"set atom 2 density {case['rho2']}"]
    lmp.commands_list(cmds)
    n = lmp.get_natoms()
    v, om = lmp.numpy.extract_atom("v"), lmp.numpy.extract_atom("omega")
    v[n - 1][:] = case["v"]
    om[n - 1][:] = case.get("w", [0.0, 0.0, 0.0])
    lmp.command(f"run {case['N']}")
    out = {k: np.array(lmp.numpy.extract_atom(k)[:n]).tolist() for k in ("f", "x", "v", "omega", "torque")}
    out["dt"] = c["dt"]
    return out


def lammps_void_phase(steps: int, work: Path) -> Path:
    """The peer's void phase from its dense dump (no re-settle), ``steps``
    steps (ramp 10 000, then hold); writes and returns WORK/lammps_<steps>.npz."""
    sys.path.insert(0, str(PEER))
    import ft  # the peer's driver: its void rule, bonds and LAMMPS set-up

    a = types.SimpleNamespace(dump=str(DENSE), out=str(work / "lammps_work"), D=0.010, rho=RHO, mu=MU,
                              dtdiv=50, f=1.03, nup=10000, nhold=2000, ndown=8000, tau_drag=1e-3,
                              kbond=KN, bond_r0="fixed", mvoid=0.2, rmin=0.05, rmax=10.0, chunk=5000,
                              kecrit=1e-6, settle_cap=150000, init_cap=200000, zbox=0.040, nbt=40000,
                              maxdeg=64, thermo=1000)
    here = os.getcwd()
    os.chdir(PEER)
    try:
        f = ft.FreezeThaw(a)
        f.setup()
        x, r = f.grains()
        H0 = ft.pile_top(x[:, 0], x[:, 1], x[:, 2], r, f.R, f.d)
        C, rv, _ = ft.find_voids(x, f.rg, f.R, H0, a.rmin, a.rmax)
        bonds, blen = ft.find_bonds(C, rv)
        mw = ft.RHO_W * 4 / 3 * np.pi * rv**3
        dens = np.maximum(mw, a.mvoid * f.mg) / (4 / 3 * np.pi * rv**3)
        vpath = os.path.join(f.datadir, "voids.data")
        ft.write_voids_data(vpath, C, rv, dens, bonds, *f.box, a.nbt)
        cmds = [f"read_data {vpath} add append group newv", "variable mwv atom 1000.0*4.0/3.0*PI*radius^3",
                "set group newv d_mw v_mwv", "group voids type 2", "group newv delete"]
        cmds += [f"bond_coeff {j + 1} {a.kbond / 2:.10g} {blen[j]:.17g}" for j in range(len(bonds))]
        f.lmp.commands_list(cmds)
        f.cmd(f"fix drag all viscous {f.mg / a.tau_drag:.10g}")
        f.lmp.commands_list([f"variable fup equal 1.0+{a.f - 1:.10g}*elapsed/{a.nup}",
                             "fix adapt voids adapt 1 atom diameter v_fup scale yes reset no mass no",
                             f"run {min(steps, a.nup)}", "unfix adapt"])
        if steps > a.nup:
            f.cmd(f"run {steps - a.nup}")
        n = f.lmp.get_natoms()
        L = f.lmp.numpy
        arr = {k: np.array(L.extract_atom(k)[:n]) for k in ("id", "x", "v", "omega", "radius", "type")}
        g = arr["type"] == 1
        H = ft.pile_top(*arr["x"][g].T, arr["radius"][g], f.R, f.d)
    finally:
        os.chdir(here)
    out = work / f"lammps_{steps}.npz"
    np.savez(out, C=C, rv=rv, blen=blen, bonds=bonds, H0=H0, H=H, **arr)
    return out


def _in_lammps(args: list[str]) -> str:
    """Run this file's LAMMPS half in the LAMMPS venv ($LMP_PYTHON); its stdout."""
    py = os.environ.get("LMP_PYTHON")
    if not py:
        raise SystemExit("set LMP_PYTHON to a Python with the lammps module (see this file's docstring)")
    r = subprocess.run([py, __file__, *args], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"LAMMPS half failed:\n{r.stderr[-2000:]}")
    return r.stdout.strip().splitlines()[-1]


# -------------------------------------------------------------- ftlab side
def ftlab_single(case: dict, dt: float, wall_kt_ratio=None, restitution=E_N):
    """The same one or two spheres in ftlab (the cylinder far away for 'pair')."""
    from ftlab.sim.engine import Engine
    from ftlab.sim.scene import scene_from_dict
    from ftlab.sim.state import State

    contact = {"kn": KN, "restitution": restitution, "friction": MU}
    if wall_kt_ratio is not None:
        contact["wall_kt_ratio"] = wall_kt_ratio
    tube = 0.010 if case["kind"] == "wall" else 0.1
    sc = scene_from_dict({"name": "ab", "container": {"kind": "cylinder", "diameter": tube},
                          "grains": {"count": 1, "diameter": D, "density": RHO},
                          "contact": contact, "gravity": {"g": 0.0}})
    p = sc.engine_params().with_(dt=dt)
    lift = np.array([0.0, 0.0, 0.02])
    if case["kind"] == "wall":
        pos, rad, mass = np.array([case["x"]]) + lift, np.full(1, D / 2), np.full(1, M)
        vel, om = np.array([case["v"]], float), np.array([case.get("w", [0, 0, 0])], float)
    else:
        m2 = case["rho2"] * 4 / 3 * math.pi * case["r2"] ** 3
        pos = np.array([[0.0, 0.0, 0.0], case["x2"]]) + lift
        rad, mass = np.array([D / 2, case["r2"]]), np.array([M, m2])
        vel = np.array([[0.0, 0.0, 0.0], case["v"]], float)
        om = np.array([[0.0, 0.0, 0.0], case.get("w", [0, 0, 0])], float)
    st = State(pos=pos, vel=vel, omega=om, radius=rad, mass=mass, inertia=0.4 * mass * rad**2,
               kind=np.zeros(len(rad), int), id=np.arange(len(rad)))
    eng = Engine(st, p, threads=1)
    eng.run(case["N"])
    return eng


def cmd_wall(args):
    from ftlab.provenance import cpu_model

    # e of a 0.2 m_grain void on a grain under LAMMPS's damping (m* / (m/2) = 1/3)
    zc = math.exp(-math.pi * ZETA * math.sqrt(1 / 3) / math.sqrt(1 - ZETA**2 / 3))
    cases = [
        ("wall, grazing", dict(kind="wall", x=[0.0045015, 0.0, 0.0], v=[0.0, 0.01, 0.02]), {}),
        ("pair, grain and a void-sized sphere (0.225 d, 0.2 m_grain)",
         dict(kind="pair", x2=[0.0007, 0.0, 0.0], v=[0.0, 0.01, 0.003], w=[0.0, 0.0, 50.0], r2=0.000225,
              rho2=0.2 * M / (4 / 3 * math.pi * 0.000225**3)), {"restitution": zc}),
    ]
    print(f"# CPU: {cpu_model()}; LAMMPS: $LMP_PYTHON; ftlab: this tree")
    print("case | steps | code | tangential force after the step (N) | velocity (m/s) | spin (rad/s)")
    for name, case, kw in cases:
        for n in (1, 100):
            c = dict(case, N=n)
            ref = json.loads(_in_lammps(["_single", json.dumps(c)]))
            k = len(ref["f"]) - 1
            ft_ = np.array(ref["f"][k])
            print(f"{name} | {n} | LAMMPS | {_fmt(ft_[1:])} | {_fmt(ref['v'][k])} | {_fmt(ref['omega'][k])}")
            variants = [("ftlab", None)] + ([("ftlab, wall_kt_ratio = 0", 0.0)] if case["kind"] == "wall" else [])
            for label, wk in variants:
                e = ftlab_single(c, ref["dt"], wall_kt_ratio=wk, **kw)
                print(f"{name} | {n} | {label} | {_fmt(e.forces[k][1:])} | {_fmt(e.state.vel[k])} | "
                      f"{_fmt(e.state.omega[k])}", flush=True)


def _fmt(a):
    return "(" + ", ".join(f"{float(x):.6g}" for x in a) + ")"


def ftlab_void_phase(ref, steps: int, variant: str):
    """ftlab's void phase from the dump and LAMMPS's voids (``ref``), the peer's
    settings; returns the final State (ids as LAMMPS's: grains 1..N in dump order)."""
    import tomllib
    from dataclasses import replace

    sys.path.insert(0, str(SHARED / "lammps"))
    from analyze import read_dump  # the peer's dump reader, for the same row order

    from ftlab.sim import freeze_thaw as FT
    from ftlab.sim.engine import Engine
    from ftlab.sim.scene import load_scene
    from ftlab.sim.state import State

    scene = load_scene(HERE / "peer_scene.toml")
    if variant.endswith("wallkt0"):
        scene = replace(scene, contact=replace(scene.contact, wall_kt_ratio=0.0))
    cfg = FT.FreezeThawConfig.from_table(tomllib.loads((HERE / "peer_scene.toml").read_text())["freeze_thaw"])
    cfg = replace(cfg, drag_law="uniform", void_weight_own=True)
    g = read_dump(str(DENSE))
    ng = len(g["x"])
    rad = g["radius"].copy()
    m = RHO * 4 / 3 * np.pi * rad**3
    C, rv = ref["C"], ref["rv"]
    nv = len(C)
    mw = 1000.0 * 4 / 3 * np.pi * rv**3
    mi = np.maximum(mw, cfg.void_mass_floor * scene.grain_mass)
    st = State(pos=np.vstack([np.column_stack([g["x"], g["y"], g["z"]]), C]),
               vel=np.vstack([np.column_stack([g["vx"], g["vy"], g["vz"]]), np.zeros((nv, 3))]),
               omega=np.vstack([np.column_stack([g["omegax"], g["omegay"], g["omegaz"]]), np.zeros((nv, 3))]),
               radius=np.concatenate([rad, rv]), mass=np.concatenate([m, mi]),
               inertia=np.concatenate([0.4 * m * rad**2, 0.4 * mi * rv**2]),
               kind=np.concatenate([np.zeros(ng, int), np.ones(nv, int)]), id=np.arange(1, ng + nv + 1))
    pv = FT.void_params(scene, cfg, drag=FT.void_phase_drag(cfg, st.mass, scene.grain_mass), void_gravity=1.0)
    pv = pv.with_(gravity_scale=np.concatenate([np.ones(ng), mw / mi]))
    pv = lammps_void_damping(pv, cfg.void_mass_floor)
    eng = Engine(st, pv, threads=1)
    b = ref["bonds"]
    eng.set_bonds(ng + b[:, 0], ng + b[:, 1], np.full(len(b), KN), ref["blen"].copy(), exclude_contact=True)
    nup = cfg.freeze_steps
    for k in range(min(steps, nup)):  # the radii every step, as fix adapt
        eng.set_radii(np.concatenate([rad, rv * (1 + (cfg.dilation - 1) * (k + 1) / nup)]))
        eng.run(1)
    if steps > nup:
        eng.run(steps - nup)
    return eng.state


def cmd_void_phase(args):
    from ftlab.provenance import cpu_model

    sys.path.insert(0, str(PEER))
    from measure import pile_top

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    t = time.time()
    path = Path(_in_lammps(["_void_phase", str(args.steps), str(work.resolve())]))
    ref = np.load(path)
    print(f"# CPU: {cpu_model()}; {args.steps} steps; LAMMPS {time.time() - t:.0f} s wall")
    rise_l = 1e3 * (float(ref["H"]) - float(ref["H0"]))
    print("code | rise of the pile top (peer's pile_top), mm | rms |v - v_LAMMPS| / rms |v_LAMMPS| | CPU s")
    print(f"LAMMPS | {rise_l:.4f} | 0 |")
    o = np.argsort(ref["id"])
    VL = ref["v"][o]
    for v in args.variant:
        c0 = time.process_time()
        s = ftlab_void_phase(ref, args.steps, v)
        oo = np.argsort(s.id)
        g = s.kind[oo] == 0
        H = pile_top(*s.pos[oo][g].T, s.radius[oo][g], 0.005, D)
        dv = np.sqrt(((s.vel[oo] - VL) ** 2).sum(1).mean() / (VL**2).sum(1).mean())
        print(f"ftlab, {v} | {1e3 * (H - float(ref['H0'])):.4f} | {dv:.3f} | {time.process_time() - c0:.0f}",
              flush=True)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "_single":  # the LAMMPS half, in the LAMMPS venv
        print(json.dumps(lammps_single(json.loads(argv[1]))))
        return
    if argv and argv[0] == "_void_phase":
        print(lammps_void_phase(int(argv[1]), Path(argv[2])))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    sub.add_parser("wall", help="one grain at the wall, one pair: LAMMPS against ftlab")
    vp = sub.add_parser("void-phase", help="the void phase from the peer's dense dump, both codes")
    vp.add_argument("--steps", type=int, default=12000)
    vp.add_argument("--work", required=True)
    vp.add_argument("--variant", nargs="+", default=["peer", "peer_wallkt0"], choices=["peer", "peer_wallkt0"])
    a = ap.parse_args(argv)
    (cmd_wall if a.what == "wall" else cmd_void_phase)(a)


if __name__ == "__main__":
    main()
