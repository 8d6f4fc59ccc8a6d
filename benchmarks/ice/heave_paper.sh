#!/bin/bash
# Physical ice at paper scale (issue 16): two cycles of the shipped paper scenes from the paper
# ensemble's r000 piles, under candidate ice settings; every row of cycles.csv goes to heave_paper.csv.
#   RUNS=/path/to/runs bash benchmarks/ice/heave_paper.sh          (RUNS/ens_paper from docs/reproduction.md)
# (ftlab from the repository; the runs resume, so rerun it to finish an interrupted one)
set -e
: "${RUNS:?set RUNS to the folder holding ens_paper}"
P=$RUNS/ens_paper/runs
run() {  # start name --set ...
  local st=$1 name=$2; shift 2
  NUMBA_NUM_THREADS=1 nice -n 5 python -m ftlab sim run benchmarks/scenes_d110/paper_$st.toml \
    --out "$RUNS/ice_paper/${st}_$name" --quiet --resume \
    --set "freeze_thaw.pile=\"$P/paper_$st/r000/out/pile/pile.npz\"" --set freeze_thaw.cycles=2 "$@"
}
for st in loose dense; do
  run $st water --set 'freeze_thaw.void_growth="water"'
  run $st water098 --set 'freeze_thaw.void_growth="water"' --set freeze_thaw.void_radius_fraction=0.98
  run $st water098wet --set 'freeze_thaw.void_growth="water"' --set freeze_thaw.void_radius_fraction=0.98 \
      --set water.buoyancy=true --set 'water.drag="schiller_naumann"' --set water.hindered=true
done
python - "$RUNS/ice_paper" "$P" <<'PY'
import csv, sys
from pathlib import Path
ens = Path(sys.argv[2])
cols = ["run", "cycle", "eta_bulk", "eta_height", "H_top_mm", "rise_mm", "rise_ramp_mm", "rise_bound_mm",
        "void_pore_fraction", "dilation_used", "overlap_freeze_d", "overlap_hold_d", "voids_per_grain",
        "settle_steps", "cpu_s"]
with open("benchmarks/ice/heave_paper.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for st in ("loose", "dense"):  # the shipped scenes (dilation 1.10): the ensemble's own r000, cycles 0-2
        for row in list(csv.DictReader(open(ens / f"paper_{st}" / "r000" / "out" / "cycles.csv")))[:3]:
            w.writerow({**row, "run": f"{st}_d110"})
    for d in sorted(Path(sys.argv[1]).iterdir()):
        if (d / "cycles.csv").exists():
            for row in csv.DictReader(open(d / "cycles.csv")):
                w.writerow({**row, "run": d.name})
PY
