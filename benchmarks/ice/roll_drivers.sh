#!/bin/bash
# What drives the convection roll of the shipped paper scenes (docs/reproduction.md, "Homogeneity at the
# shipped defaults")? Two cycles of the shipped paper scenes from the paper ensemble's r000 piles with one
# thing changed; then `ftlab homogeneity` on them beside the ensemble's own r000 (cycles 0-2).
#   RUNS=/path/to/runs bash benchmarks/ice/roll_drivers.sh      (RUNS/ens_paper from docs/reproduction.md)
set -e
: "${RUNS:?set RUNS to the folder holding ens_paper}"
P=$RUNS/ens_paper/runs
run() {  # start name --set ...
  local st=$1 name=$2; shift 2
  NUMBA_NUM_THREADS=1 nice -n 5 python -m ftlab sim run benchmarks/scenes_d110/paper_$st.toml \
    --out "$RUNS/roll_drivers/${st}_$name" --quiet --resume \
    --set "freeze_thaw.pile=\"$P/paper_$st/r000/out/pile/pile.npz\"" --set freeze_thaw.cycles=2 "$@"
}
for st in dense loose; do
  run $st wallmu0 --set contact.wall_friction=0.0
done
# the ensemble's r000, cycles 0-2 only, as the reference
for st in dense loose; do
  mkdir -p "$RUNS/roll_drivers/${st}_shipped/snapshots"
  cp "$P/paper_$st/r000/out/scene.toml" "$RUNS/roll_drivers/${st}_shipped/"
  for c in 000 001 002; do
    ln -sfn "$P/paper_$st/r000/out/snapshots/cycle_$c.npz" "$RUNS/roll_drivers/${st}_shipped/snapshots/"
  done
done
python -m ftlab homogeneity "$RUNS"/roll_drivers/dense_{shipped,wallmu0} "$RUNS"/roll_drivers/loose_{shipped,wallmu0} \
  --out benchmarks/ice/roll_drivers
