"""ftlab's DEM against LAMMPS on the reference pour scene, side by side.

Usage (from the repository root; LAMMPS from `pip install lammps mpich` in the venv):

    .venv/bin/python benchmarks/bench_dem.py --work /tmp/bench_dem [--steps 20000]
        [--repeats 3] [--skip-pour] [--scaling 500,1850,5000,20000] [--json out.json]
    .venv/bin/python benchmarks/bench_dem.py --ab OTHER_TREE --dump PILE.dump
        [--steps 4000] [--repeats 7] [--threads 1,2] [--json out.json]

What it does, in one go:
1. pour: LAMMPS ``pour.in`` (1 core) and ``ftlab sim pile scenes/bench_pour.toml``
   (1 thread) each pour and settle the 1850-grain pile; time per
   particle-step = wall / (N x steps) (LAMMPS: its own "Loop time");
   both settled piles analysed with the LAMMPS folder's ``analyze.py``
   (same definitions, same code).
2. settled pile: both codes run ``--steps`` steps on LAMMPS's settled pile
   (LAMMPS ``bench.in``; ftlab loads the same dump), 1 and 2 cores
   (LAMMPS: serial and 2 MPI ranks; ftlab: 1 and 2 numba threads),
   interleaved, ``--repeats`` times; medians.
3. scaling: ftlab on piles of 500 ... 20 000 grains made by cutting or
   stacking copies of the settled pile in the same tube (same local
   structure), 1 thread.

``--ab OTHER_TREE``: this tree's ftlab against another checkout's (e.g. a
``git worktree`` at main) on one pile, alternately, ``--repeats`` times per
thread count; each timing is the process CPU time of the ``--steps`` steps
(less sensitive to other load than wall time), per particle-step; medians
and the ratio this / other.

The machine may be shared: every comparison is made side by side in the same
run, interleaved, and the load average is recorded with each timing.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics as stt
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
LMP_DIR = REPO.parent / "shared" / "bench" / "lammps"
sys.path.insert(0, str(HERE))

from ftlab.sim.io import read_state  # noqa: E402


def cpu() -> str:
    """The CPU as /proc/cpuinfo and LLVM (numba's target) name it: timings
    and their ratios differ between CPUs (docs/performance.md)."""
    model = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import llvmlite.binding as llvm
        model += f" (LLVM: {llvm.get_host_cpu_name()})"
    except Exception:  # noqa: BLE001 - the name is informative only
        pass
    return model


def load1():
    return float(open("/proc/loadavg").read().split()[0])


def venv_bin(name):
    return str(Path(sys.executable).parent / name)


def lammps(work: Path, args, np_=1):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [venv_bin("lmp")] + args
    if np_ > 1:
        cmd = [venv_bin("mpiexec"), "-np", str(np_)] + cmd
    subprocess.run(cmd, cwd=work, env=env, check=True, stdout=subprocess.DEVNULL)


def loop_time(log: Path) -> float:
    return sum(float(line.split()[3]) for line in log.read_text().splitlines()
               if line.startswith("Loop time of"))


def analyze(work: Path, dump: Path) -> dict:
    out = work / (dump.stem + ".json")
    subprocess.run([sys.executable, str(work / "analyze.py"), str(dump), "0.010", "--json", str(out)],
                   check=True, stdout=subprocess.DEVNULL)
    d = json.loads(out.read_text())
    return {k: d[k] for k in ("H_top_over_d", "phi_pile", "phi_slab", "phi_core", "phi_core_err",
                              "z_mean_gg_contacts_per_grain", "overlap_gg_max_over_d",
                              "overlap_gg_mean_over_d")}


def ftlab_run_on(state_path: Path, nsteps: int, threads: int, tree: Path = REPO,
                 clock: str = "perf_counter") -> float:
    """Seconds per particle-step of ftlab on a dump, in a fresh process
    (numba thread count fixed at start, cache warm), with the ftlab of
    ``tree`` (a checkout's root) and ``clock`` = "perf_counter" (wall) or
    "process_time" (CPU time of the process, all its threads)."""
    code = f"""
import sys, time
sys.path.insert(0, {str(tree)!r})
sys.path.insert(1, {str(HERE)!r})
from ftlab.sim.io import read_state
from ftlab.sim.scene import load_scene
from ftlab.sim.engine import Engine
st = read_state({str(state_path)!r})
sc = load_scene({str(REPO / 'scenes' / 'bench_pour.toml')!r})
e = Engine(st, sc.engine_params(), threads={threads}, sort_every=1000)  # as LAMMPS's atom sort
e.run(200)
t0 = time.{clock}(); e.run({nsteps}); w = time.{clock}() - t0
print(w / ({nsteps} * st.n))
"""
    env = dict(os.environ, NUMBA_NUM_THREADS=str(max(threads, 1)))
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                         text=True)
    return float(out.stdout.strip().splitlines()[-1])


def make_scaled(dump: Path, n: int, out: Path) -> Path:
    """A pile of n grains in the same tube: the lowest n grains of the
    settled pile, or copies of it stacked (shifted up by its height)."""
    st = read_state(dump)
    z = st.pos[:, 2]
    H = float((z + st.radius).max())
    reps = int(np.ceil(n / st.n))
    pos = np.concatenate([st.pos + [0, 0, k * (H + 1e-5)] for k in range(reps)])
    rad = np.concatenate([st.radius] * reps)
    order = np.argsort(pos[:, 2], kind="stable")[:n]
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", str(n), "ITEM: BOX BOUNDS ff ff ff",
             "-0.0055 0.0055", "-0.0055 0.0055", f"-0.0005 {reps * H + 0.002}",
             "ITEM: ATOMS id x y z radius"]
    lines += [f"{i + 1} {p[0]:.10g} {p[1]:.10g} {p[2]:.10g} {r:.10g}" for i, (p, r) in
              enumerate(zip(pos[order], rad[order]))]
    out.write_text("\n".join(lines) + "\n")
    return out


def accuracy() -> dict:
    """The speed/accuracy trade at its simplest: measured restitution of a
    head-on grain-grain and grain-wall impact (v = 0.1 m/s, kn = 5000 N/m)
    against e of the linear model, for dt = t_c / div; and the largest
    relative energy error of an undamped (e = 1, mu = 0) periodic gas of 27 grains."""
    from ftlab.sim.engine import Container, Engine, Params, collision_time
    from ftlab.sim.state import State

    d, rho = 1e-3, 2500.0
    m = rho * np.pi / 6 * d**3
    out = {"restitution": [], "energy": []}
    for e in (0.1, 0.5, 0.9):
        for div in (10, 20, 50, 100, 200, 500):
            row = {"e": e, "dt_over_tc": 1 / div}
            for what, meff in (("pair", m / 2), ("wall", m)):
                tc = float(collision_time(5000.0, meff, e))
                if what == "pair":
                    st = State.spheres([[0, 0, 0], [d * 1.00001, 0, 0]], d / 2, rho, vel=[[0.1, 0, 0], [-0.1, 0, 0]])
                    cont = Container(kind="none")
                else:
                    st = State.spheres([[0, 0, 0.50001 * d]], d / 2, rho, vel=[[0, 0, -0.1]])
                    cont = Container(kind="cylinder", radius=5 * d, bottom=0.0)
                p = Params.make(container=cont, dt=tc / div, skin=0.15 * d, restitution=e, gravity=(0, 0, 0))
                eng = Engine(st, p)
                eng.run(4 * div)
                meas = (st.vel[1, 0] - st.vel[0, 0]) / 0.2 if what == "pair" else st.vel[0, 2] / 0.1
                row[what] = float(meas)
            out["restitution"].append(row)
    rng = np.random.default_rng(0)
    g = np.arange(3) * 1.3 * d + 0.65 * d
    pos = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    vel0 = 0.2 * rng.standard_normal(pos.shape)
    vel0 -= vel0.mean(0)
    box = Container.box((0, 0, 0), (3.9 * d,) * 3, periodic=(True, True, True))
    for div in (10, 20, 40, 80):
        st = State.spheres(pos, d / 2, rho, vel=vel0)
        tc = float(collision_time(5000.0, m / 2, 1.0))
        eng = Engine(st, Params.make(container=box, dt=tc / div, skin=0.15 * d, restitution=1.0, mu=0.0,
                                     gravity=(0, 0, 0)))
        E0 = eng.mechanical_energy()
        dev = []
        eng.run(16000 * div // 20, callback=lambda en: dev.append(abs(en.mechanical_energy() - E0)), every=10)
        out["energy"].append({"dt_over_tc": 1 / div, "max_rel_energy_error": max(dev) / E0})
    return out


def markdown(res: dict) -> str:
    """The docs/performance.md tables from a result dict."""
    L = []
    lp, fp = res["lammps_pour"], res["ftlab_pour"]
    L.append("| pour + settle (1 core) | steps | us per particle-step | H_top/d | phi_pile | phi_slab | phi_core | contacts/grain | max overlap/d |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for name, r in (("LAMMPS", lp), ("ftlab", fp)):
        L.append(f"| {name} | {r['steps']} | {r['us_per_pstep']:.3f} | {r['H_top_over_d']:.2f} | {r['phi_pile']:.4f} | "
                 f"{r['phi_slab']:.4f} | {r['phi_core']:.4f} ± {r['phi_core_err']:.4f} | "
                 f"{r['z_mean_gg_contacts_per_grain']:.2f} | {r['overlap_gg_max_over_d']:.1e} |")
    if "static" in fp:
        L.append("")
        L.append(f"ftlab's pile static (KE per grain < 1e-6 m g d) at the end: {fp['static']} "
                 f"(KE {fp.get('ke_per_grain_mgd') or float('nan'):.2g} m g d after {fp['steps']} steps)")
    st = res["settled"]
    m = st["us_per_pstep_median"]
    L.append("")
    L.append(f"| settled pile, N = 1850, {st['steps']} steps, median of {st['repeats']} (interleaved) | 1 core | 2 cores | 2-core speedup |")
    L.append("|---|---|---|---|")
    L.append(f"| LAMMPS (serial / 2 MPI ranks), us per particle-step | {m['lammps_1']:.3f} | {m['lammps_2']:.3f} | {st['speedup_2_over_1_lammps']:.2f}x |")
    L.append(f"| ftlab (1 / 2 numba threads), us per particle-step | {m['ftlab_1']:.3f} | {m['ftlab_2']:.3f} | {st['speedup_2_over_1_ftlab']:.2f}x |")
    L.append(f"| ratio ftlab / LAMMPS | {st['ratio_ftlab_over_lammps_1core']:.2f} | {st['ratio_ftlab_over_lammps_2core']:.2f} | |")
    L.append("")
    L.append("| N (same tube, 1 thread) | " + " | ".join(str(n) for n in res["scaling"]) + " |")
    L.append("|---|" + "---|" * len(res["scaling"]))
    L.append("| ftlab us per particle-step | " + " | ".join(f"{v['us_per_pstep_1thread']:.3f}" for v in res["scaling"].values()) + " |")
    L.append("")
    L.append(f"CPU: {res.get('cpu', 'not recorded')}, {res['nproc']} cores; "
             f"load average (1 min) at start {res['load1_start']}, at end {res['load1_end']}; "
             f"during the settled-pile runs {min(st['load1'])}-{max(st['load1'])}.")
    return "\n".join(L)


def ab(other: Path, dump: Path, steps: int, repeats: int, threads: list[int]) -> dict:
    """This tree against ``other`` on ``dump``: CPU time per particle-step
    (us), alternating the two trees ``repeats`` times per thread count."""
    if not (other / "ftlab" / "__init__.py").is_file():
        raise SystemExit(f"bench_dem --ab: {other} holds no ftlab package")
    res = {"cpu": cpu(), "nproc": os.cpu_count(), "steps": steps, "repeats": repeats,
           "this": str(REPO), "other": str(other.resolve()), "load1": [], "runs": {}}
    for T in threads:
        t = {"this": [], "other": []}
        for rep in range(repeats):
            for name, tree in (("this", REPO), ("other", other)) if rep % 2 == 0 else \
                    (("other", other), ("this", REPO)):
                res["load1"].append(load1())
                t[name].append(1e6 * ftlab_run_on(dump, steps, T, tree, "process_time"))
                print(T, name, rep, f"{t[name][-1]:.4f} us/pstep CPU", flush=True)
        med = {k: stt.median(v) for k, v in t.items()}
        res["runs"][T] = {"us_per_pstep_cpu": t, "median": med, "ratio_this_over_other":
                          med["this"] / med["other"]}
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="/tmp/bench_dem")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-pour", action="store_true", help="reuse the pours already in --work")
    ap.add_argument("--skip-lammps-pour", action="store_true",
                    help="reuse LAMMPS's pour already in --work (settled_N1850.dump/.restart, pour_N1850.log)")
    ap.add_argument("--scaling", default="500,1850,5000,20000")
    ap.add_argument("--scaling-steps", type=int, default=4000)
    ap.add_argument("--json", default=None)
    ap.add_argument("--accuracy", action="store_true", help="only the restitution / energy-error curves")
    ap.add_argument("--ab", default=None, metavar="OTHER_TREE",
                    help="only: this tree against another checkout on --dump (CPU time, interleaved)")
    ap.add_argument("--dump", default=None, help="--ab: the pile (a LAMMPS text dump)")
    ap.add_argument("--threads", default="1,2", help="--ab: thread counts")
    a = ap.parse_args(argv)
    if a.ab:
        res = ab(Path(a.ab), Path(a.dump), a.steps, a.repeats, [int(t) for t in a.threads.split(",")])
        print(json.dumps(res, indent=1))
        if a.json:
            Path(a.json).write_text(json.dumps(res, indent=1))
        return 0
    if a.accuracy:
        res = accuracy()
        print(json.dumps(res, indent=1))
        if a.json:
            Path(a.json).write_text(json.dumps(res, indent=1))
        return 0
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    for f in ("pour.in", "scene.in", "bench.in", "analyze.py"):
        shutil.copy(LMP_DIR / f, work / f)
    res = {"load1_start": load1(), "nproc": os.cpu_count(), "cpu": cpu()}

    # ---- 1. pour and settle ----
    lmp_dump = work / "settled_N1850.dump"
    if not ((a.skip_pour or a.skip_lammps_pour) and lmp_dump.exists()):
        t = time.perf_counter()
        lammps(work, ["-in", "pour.in", "-var", "out", "settled_N1850", "-log", "pour_N1850.log",
                      "-screen", "none"])
        res["lammps_pour_wall_s"] = time.perf_counter() - t
    log = (work / "pour_N1850.log").read_text()
    settled = [line for line in log.splitlines() if line.startswith("SETTLED:")][-1]
    lsteps = int(settled.split("step=")[1].split()[0])
    lt = loop_time(work / "pour_N1850.log")
    res["lammps_pour"] = {"steps": lsteps, "loop_s": lt, "us_per_pstep": 1e6 * lt / (lsteps * 1850),
                          **analyze(work, lmp_dump)}
    frun = work / "ftlab_pour"
    if not (a.skip_pour and (frun / "manifest.json").exists()):
        if frun.exists():
            shutil.rmtree(frun)
        env = dict(os.environ, NUMBA_NUM_THREADS="1")
        # exit status 1: the step budget ended before the pile was static
        # (recorded in the manifest and the result, still a timing)
        rc = subprocess.run([sys.executable, "-m", "ftlab", "sim", "pile",
                             str(REPO / "scenes" / "bench_pour.toml"), "--out", str(frun), "--quiet"],
                            env=env, stdout=subprocess.DEVNULL).returncode
        if rc not in (0, 1) or not (frun / "manifest.json").exists():
            raise SystemExit(f"bench_dem: ftlab sim pile failed (exit status {rc}), see {frun}")
    man = json.loads((frun / "manifest.json").read_text())
    res["ftlab_pour"] = {"steps": man["steps"], "wall_s": man["wall_s"],
                         "us_per_pstep": 1e6 * man["wall_s"] / (man["steps"] * 1850),
                         "static": man["static"], "ke_per_grain_mgd": man.get("ke_per_grain_mgd"),
                         **analyze(work, frun / "pile.dump")}
    print(json.dumps({"pour": {k: res[k] for k in ("lammps_pour", "ftlab_pour")}}, indent=1), flush=True)

    # ---- 2. settled pile, 1 and 2 cores, interleaved ----
    times = {k: [] for k in ("lammps_1", "lammps_2", "ftlab_1", "ftlab_2")}
    loads = []
    for rep in range(a.repeats):
        for k in times:
            loads.append(load1())
            if k.startswith("lammps"):
                npr = int(k[-1])
                logf = work / f"bench_{k}_{rep}.log"
                lammps(work, ["-in", "bench.in", "-var", "rst", "settled_N1850.restart", "-var", "D", "0.010",
                              "-var", "nsteps", str(a.steps), "-log", logf.name, "-screen", "none"], np_=npr)
                times[k].append(loop_time(logf) / (a.steps * 1850))
            else:
                times[k].append(ftlab_run_on(lmp_dump, a.steps, int(k[-1])))
            print(k, rep, f"{1e6 * times[k][-1]:.4f} us/pstep (load {loads[-1]})", flush=True)
    med = {k: stt.median(v) for k, v in times.items()}
    res["settled"] = {"steps": a.steps, "repeats": a.repeats, "load1": loads,
                      "us_per_pstep_median": {k: 1e6 * v for k, v in med.items()},
                      "us_per_pstep_all": {k: [1e6 * x for x in v] for k, v in times.items()},
                      "ratio_ftlab_over_lammps_1core": med["ftlab_1"] / med["lammps_1"],
                      "ratio_ftlab_over_lammps_2core": med["ftlab_2"] / med["lammps_2"],
                      "speedup_2_over_1_ftlab": med["ftlab_1"] / med["ftlab_2"],
                      "speedup_2_over_1_lammps": med["lammps_1"] / med["lammps_2"]}
    print(json.dumps(res["settled"], indent=1), flush=True)

    # ---- 3. scaling ----
    sc = {}
    for n in [int(x) for x in a.scaling.split(",") if x]:
        d = make_scaled(lmp_dump, n, work / f"scaled_{n}.dump")
        sc[n] = {"us_per_pstep_1thread": 1e6 * ftlab_run_on(d, a.scaling_steps, 1),
                 "load1": load1()}
        print("scaling", n, sc[n], flush=True)
    res["scaling"] = sc
    res["load1_end"] = load1()
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    print(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
