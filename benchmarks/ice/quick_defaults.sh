#!/bin/bash
# The quick scenes' shipped ice (2026-12-24): rise against its bound, 3 cycles from each quick pile, one
# thread.  The shipped scenes (void_growth "water", void_radius_fraction 0.99) against the plain water
# ice (no gap) and a 2 % gap; then the shipped scenes as they are (10 cycles).
# Output: one run folder per setting under $OUT; quick_defaults.csv beside this file collects their
# cycles.csv (python benchmarks/ice/collect_cycles.py, columns in its header).
set -eu
OUT=${OUT:-runs_quick_defaults}
export NUMBA_NUM_THREADS=1
mkdir -p $OUT
for s in loose dense; do
  [ -f $OUT/pile_$s/pile.npz ] || ftlab sim pile scenes/quick_$s.toml --out $OUT/pile_$s --quiet
done
run() { local s=$1 name=$2; shift 2
  ftlab sim run scenes/quick_$s.toml --out $OUT/$name --quiet --set freeze_thaw.cycles=3 \
    --set freeze_thaw.write_cells=false --set "freeze_thaw.pile=\"$OUT/pile_$s/pile.npz\"" "$@"; }
for s in loose dense; do
  run $s ${s}_water --set freeze_thaw.void_radius_fraction=1.0
  run $s ${s}_water099                                   # the shipped scene
  run $s ${s}_water098 --set freeze_thaw.void_radius_fraction=0.98
done
for s in loose dense; do
  ftlab sim run scenes/quick_$s.toml --out $OUT/${s}_shipped --quiet
done
python benchmarks/ice/collect_cycles.py $OUT/*_water* $OUT/*_shipped > benchmarks/ice/quick_defaults.csv
