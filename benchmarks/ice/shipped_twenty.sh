#!/bin/bash
# The paper scenes as shipped since 2026-12-24 (ice that expands like water, no rolling resistance while
# cycling), $CYCLES cycles (default 20) from the paper ensemble's r000 piles, loose and dense (one realisation each: a
# trajectory, not an interval).  The folders are water_probes.sh's / water_probes_dense.sh's "murr0" runs
# (the same resolved scene: the old file with --set contact.rolling_friction=0.0 and void_growth "water"),
# continued from their 6 cycles with --resume.  Rows: shipped_twenty.csv beside this file.
# Since the seventh session of 2026-12-24 this runs the dry scenes of that time (benchmarks/scenes_dry/, the same
# runs); the shipped ones settle in water.
#   RUNS=/path/to/runs [CYCLES=10] bash benchmarks/ice/shipped_twenty.sh
set -e
: "${RUNS:?set RUNS to the folder holding ens_paper}"
P=$RUNS/ens_paper/runs
for st in loose dense; do
  NUMBA_NUM_THREADS=1 nice -n 5 python -m ftlab sim run benchmarks/scenes_dry/paper_$st.toml \
    --out "$RUNS/ice_paper/${st}_water_murr0" --quiet --resume \
    --set "freeze_thaw.pile=\"$P/paper_$st/r000/out/pile/pile.npz\"" --set freeze_thaw.cycles=${CYCLES:-20}
done
python benchmarks/ice/collect_cycles.py "$RUNS/ice_paper/loose_water_murr0" "$RUNS/ice_paper/dense_water_murr0" \
  > benchmarks/ice/shipped_twenty.csv
