#!/bin/bash
# Issue 16: one push for every tube (docs/freeze_thaw.md, "One push for every tube"). The paper scenes and the
# experiment's tube with voids at the full radius that fits their pore (g = 1) and 1 % inside it (g = 0.99, shipped
# since the fifth session of 2026-12-24): rise against the heave bound, the top grains' speed at full freeze, and
# the cell-mean top against the camera's (benchmarks/ice/heave_diag.py). One thread per run.
#   RUNS=/path/to/runs bash benchmarks/ice/heave_push.sh
# Needs: RUNS/ens16_mur0_dry (the study's mu_r 0 dry ensemble: its r000 piles, resettled at mu_r 0) and
# RUNS/experiment_tube (the tube's own pour: `ftlab sim run scenes/experiment_tube.toml --out RUNS/experiment_tube`).
# Output: RUNS/heave_push/*; rows in benchmarks/ice/heave_push.csv, the diagnosis in heave_push_diag.md.
set -eu
cd "$(dirname "$0")/../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
OUT=$RUNS/heave_push
E=$RUNS/ens16_mur0_dry/runs
export NUMBA_NUM_THREADS=1
# at t_c/50, as measured (the shipped scenes run at t_c/12.5 since; docs/speed_accuracy.md)
run() { local scene=$1 name=$2 pile=$3; shift 3
  ftlab sim run "$scene" --out "$OUT/$name" --quiet --resume --set freeze_thaw.threads=1 \
    --set freeze_thaw.void_dt_factor=1.0 --set freeze_thaw.settle_dt_factor=1.0 \
    --set "freeze_thaw.pile=\"$pile\"" "$@"; }
for st in loose dense; do
  p=$E/paper_$st/r000/out/snapshots/cycle_000.npz
  run benchmarks/scenes_gap1/paper_$st.toml paper_${st}_g1 "$p" --set freeze_thaw.cycles=1 --set freeze_thaw.write_frozen=true
  run benchmarks/scenes_dry/paper_$st.toml paper_${st}_g099 "$p" --set freeze_thaw.cycles=3
done
T=$RUNS/experiment_tube/pile/pile.npz
run benchmarks/scenes_dry/experiment_tube.toml tube_g099 "$T" --set freeze_thaw.cycles=1 --set freeze_thaw.write_frozen=true
# the tube at g = 1 is the tube's own run (its cycle 1; the scene as shipped until the fifth session, no gap)
python benchmarks/ice/collect_cycles.py $OUT/paper_* $OUT/tube_* $RUNS/experiment_tube > benchmarks/ice/heave_push.csv
python benchmarks/ice/heave_diag.py $OUT/paper_*_g1 $OUT/tube_g099 > benchmarks/ice/heave_push_diag.md
