#!/bin/bash
# Rise against its bound on the quick scenes, 3 cycles each, one thread:
# today's dilation 1.10 against physical ice (void_growth "water", "pore"),
# and the void rules (void_void_contact, voids_per_grain 4.3) at 1.10.
# Output: one run folder per setting under $OUT; heave_quick.csv beside this
# file collects their cycles.csv (the columns named in its header, one row per run and cycle).
set -eu
OUT=${OUT:-runs_ice}
export NUMBA_NUM_THREADS=1
mkdir -p $OUT
for s in loose dense; do
  [ -f $OUT/pile_$s/pile.npz ] || ftlab sim pile benchmarks/scenes_d110/quick_$s.toml --out $OUT/pile_$s --quiet
done
run() { local s=$1 name=$2; shift 2
  ftlab sim run benchmarks/scenes_d110/quick_$s.toml --out $OUT/$name --quiet --set freeze_thaw.cycles=3 \
    --set freeze_thaw.write_cells=false --set "freeze_thaw.pile=\"$OUT/pile_$s/pile.npz\"" "$@"; }
for s in loose dense; do
  run $s ${s}_d110
  run $s ${s}_water --set 'freeze_thaw.void_growth="water"'
  run $s ${s}_pore --set 'freeze_thaw.void_growth="pore"'
done
run loose loose_vv --set freeze_thaw.void_void_contact=true
run loose loose_vpg --set freeze_thaw.voids_per_grain=4.3
# where the heave comes from: one cycle, physical ice, frozen snapshots written
d() { local name=$1; shift
  ftlab sim run benchmarks/scenes_d110/quick_loose.toml --out $OUT/diag_$name --quiet --set freeze_thaw.cycles=1 \
    --set freeze_thaw.write_cells=false --set freeze_thaw.write_frozen=true \
    --set 'freeze_thaw.void_growth="water"' --set "freeze_thaw.pile=\"$OUT/pile_loose/pile.npz\"" "$@"; }
d water
d water_slow --set freeze_thaw.freeze_steps=16000 --set freeze_thaw.hold_steps=4000
d water_nofric --set freeze_thaw.void_friction=0.0
d water_grow --set 'freeze_thaw.link_rest="grow"'
d water_frac098 --set freeze_thaw.void_radius_fraction=0.98
d water_frac095 --set freeze_thaw.void_radius_fraction=0.95
d water_vpg43 --set freeze_thaw.voids_per_grain=4.3
d water_vv --set freeze_thaw.void_void_contact=true
python benchmarks/ice/heave_diag.py $OUT/diag_* > benchmarks/ice/heave_diag.txt
