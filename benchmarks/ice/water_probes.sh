#!/bin/bash
# With the ice that expands like water, the loose r000 pile compacts only slowly (water_ten.sh). Which of the
# issue-16 knobs moves it? Six cycles each from the same pile, one knob at a time (one realisation: a direction):
#   murr0: rolling resistance 0 while cycling (the shipped 0.05 "was chosen because it matched")
#   wet:   the water in the settle (buoyancy, Schiller-Naumann drag, Richardson-Zaki hindrance)
#   mu02:  sliding friction 0.2 (grains and walls) instead of 0.5: wet glass on glass is more slippery
#   RUNS=/path/to/runs bash benchmarks/ice/water_probes.sh
set -e
: "${RUNS:?set RUNS to the folder holding ens_paper}"
P=$RUNS/ens_paper/runs
run() {  # start name --set ...
  local st=$1 name=$2; shift 2
  NUMBA_NUM_THREADS=1 nice -n 5 python -m ftlab sim run benchmarks/scenes_d110/paper_$st.toml \
    --out "$RUNS/ice_paper/${st}_$name" --quiet --resume \
    --set "freeze_thaw.pile=\"$P/paper_$st/r000/out/pile/pile.npz\"" --set freeze_thaw.cycles=6 \
    --set 'freeze_thaw.void_growth="water"' "$@"
}
run loose water_murr0 --set contact.rolling_friction=0.0
run loose water_wet --set water.buoyancy=true --set 'water.drag="schiller_naumann"' --set water.hindered=true
run loose water_mu02 --set contact.friction=0.2
python - "$RUNS/ice_paper" <<'PY'
import csv, sys
from pathlib import Path
cols = ["run", "cycle", "eta_bulk", "eta_core", "rise_mm", "rise_bound_mm", "settle_steps", "cpu_s"]
with open("benchmarks/ice/water_probes.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for name in ("loose_water", "loose_water_murr0", "loose_water_wet", "loose_water_mu02", "dense_water",
                 "dense_water_murr0"):  # dense_water_murr0: water_probes_dense.sh
        for row in csv.DictReader(open(Path(sys.argv[1]) / name / "cycles.csv")):
            if int(row["cycle"]) <= 6:
                w.writerow({**row, "run": name})
PY
