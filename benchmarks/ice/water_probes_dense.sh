#!/bin/bash
# The dense r000 pile with the physical ice and rolling resistance 0 (the knob that moved the loose pile most,
# water_probes.sh): does the dense start hold, loosen or compact? Six cycles, one realisation.
#   RUNS=/path/to/runs bash benchmarks/ice/water_probes_dense.sh
set -e
: "${RUNS:?set RUNS to the folder holding ens_paper}"
P=$RUNS/ens_paper/runs
NUMBA_NUM_THREADS=1 nice -n 5 python -m ftlab sim run benchmarks/scenes_d110/paper_dense.toml \
  --out "$RUNS/ice_paper/dense_water_murr0" --quiet --resume \
  --set "freeze_thaw.pile=\"$P/paper_dense/r000/out/pile/pile.npz\"" --set freeze_thaw.cycles=6 \
  --set 'freeze_thaw.void_growth="water"' --set contact.rolling_friction=0.0
