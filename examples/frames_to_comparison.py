"""Frames -> eta(n) -> Mehta fit -> experiment-vs-simulation figure, with ftlab's Python API.

    python examples/frames_to_comparison.py OUT [--run RUN] [--cycles 10]

The frames are rendered here from the paper's loose-start fit (eta_inf 0.592,
delta_eta 0.019, tau 3.5), as a camera would record them; point the same
lines at a folder of real frames instead. The simulation side is a run folder
(``ftlab sim run SCENE --out RUN``, its ``cycles.csv``, eta from the bed
height) or, without ``--run``, the paper's simulation fit. Writes
OUT/frames/, OUT/heights.csv, OUT/eta.csv, OUT/comparison.png and prints
both fits.
"""
import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ftlab  # noqa: E402
from ftlab.fit import mehta  # noqa: E402
from ftlab.reference import MEHTA_FITS  # noqa: E402

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("out", type=Path)
ap.add_argument("--run", type=Path, default=None, help="a simulation run folder (default: the paper's fit)")
ap.add_argument("--cycles", type=int, default=10, help="freeze-thaw cycles rendered (default: 10)")
args = ap.parse_args()

# 1. frames of a back-lit tube (8-bit PNG, 320 x 256 px), with their times
n = np.arange(args.cycles + 1)
ftlab.render_series(args.out / "frames", mehta(n, 0.592, 0.019, 3.5), frames_per_cycle=6,
                    image_size=(320, 256), seed=7, overwrite=True)
cal = json.loads((args.out / "frames" / "calibration.json").read_text())

# 2. frames -> interface heights -> eta per cycle (grain mass weighed, initial height measured)
heights = ftlab.process_frames(args.out / "frames", times=args.out / "frames" / "times.csv",
                               mm_per_px=cal["mm_per_px"])
eta = ftlab.cycles_from_heights(heights, grain_mass_g=cal["grain_mass_g"], h0_mm=cal["h0_mm"])
heights.to_csv(args.out / "heights.csv", index=False)
eta.to_csv(args.out / "eta.csv", index=False)

# 3. the Mehta law fitted to both sides (fit.result is lmfit's ModelResult)
exp_fit = ftlab.fit_law(eta["cycle"], eta["eta"], eta["eta_err"], law="mehta", label="experiment")
if args.run is not None:
    xs, ys, ss = ftlab.read_series(args.run)  # RUN/cycles.csv, eta_height
    sim_fit = ftlab.fit_law(xs, ys, ss, law="mehta", label="simulation")
    sim_curve = (xs, ys, sim_fit.eval)
else:
    p = {k: v[0] for k, v in MEHTA_FITS[("simulation", "loose")].items()}
    sim_fit = None
    sim_curve = (None, None, lambda x: mehta(x, **p))
print(exp_fit.table())
if sim_fit is not None:
    print(sim_fit.table())

# 4. the comparison figure
fig, ax = plt.subplots(figsize=(5, 3.5))
fine = np.linspace(0, args.cycles, 200)
ax.errorbar(eta["cycle"], eta["eta"], eta["eta_err"], fmt="o", ms=4, label="experiment (frames)")
ax.plot(fine, exp_fit.eval(fine), "-", label=f"Mehta fit, tau = {exp_fit.params['tau'].value:.2f}")
if sim_curve[0] is not None:
    ax.plot(sim_curve[0], sim_curve[1], "s", ms=4, label="simulation (eta_height)")
ax.plot(fine, sim_curve[2](fine), "--", label="simulation fit" if sim_fit else "simulation (paper's fit)")
ax.set_xlabel("cycle n")
ax.set_ylabel(r"packing fraction $\eta$")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(args.out / "comparison.png", dpi=120)
json.dump({"experiment": exp_fit.to_dict(), "simulation": None if sim_fit is None else sim_fit.to_dict()},
          open(args.out / "fits.json", "w"), indent=1)
print(f"wrote {args.out / 'comparison.png'}")
