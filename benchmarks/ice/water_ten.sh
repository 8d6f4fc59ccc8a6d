#!/bin/bash
# The ice that expands like water (void_growth = "water", F = 1.029: under the heave bound at paper scale) for
# ten cycles from the paper ensemble's r000 piles, loose and dense: do the two starts head for one level?
# Continues the two-cycle runs of heave_paper.sh (--resume); one realisation per start: a direction, not an
# interval (issue 16 part 2 is the ensemble).
#   RUNS=/path/to/runs bash benchmarks/ice/water_ten.sh      (RUNS/ens_paper from docs/reproduction.md)
set -e
: "${RUNS:?set RUNS to the folder holding ens_paper}"
P=$RUNS/ens_paper/runs
for st in loose dense; do
  NUMBA_NUM_THREADS=1 nice -n 5 python -m ftlab sim run benchmarks/scenes_d110/paper_$st.toml \
    --out "$RUNS/ice_paper/${st}_water" --quiet --resume \
    --set "freeze_thaw.pile=\"$P/paper_$st/r000/out/pile/pile.npz\"" --set freeze_thaw.cycles=10 \
    --set 'freeze_thaw.void_growth="water"'
done
python - "$RUNS/ice_paper" <<'PY'
import csv, sys
from pathlib import Path
cols = ["run", "cycle", "eta_bulk", "eta_core", "rise_mm", "rise_bound_mm", "overlap_freeze_d", "settle_steps", "cpu_s"]
with open("benchmarks/ice/water_ten.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for st in ("loose", "dense"):
        for row in csv.DictReader(open(Path(sys.argv[1]) / f"{st}_water" / "cycles.csv")):
            w.writerow({**row, "run": f"{st}_water"})
PY
