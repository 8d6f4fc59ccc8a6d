#!/bin/bash
# Issue 16: at the physical ice (as shipped: void_growth "water", voids 1 % inside their pore, t_c/12.5) no
# dense start loosens, in the paper scene or the experiment's tube, where the experiment's dense start loses
# 0.021 and the paper's simulation 0.005. Which physics could loosen it, and does it stay under the heave bound?
# A probe, not the study: the dense start only, the first 3 piles of the 1.10 ensemble (--piles-from, the
# study's piles), 6 cycles, one key changed at a time from the dry paper_dense.toml shipped until the seventh session of 2026-12-24
# (benchmarks/scenes_dry/; the shipped one is wet since):
#
#   pore     void_growth = "pore": the voids carry the expansion of all the pore water (the bound's volume)
#   slow     a 4x slower freeze ramp and hold (7.4 ms -> 29.6 ms; the pile's fall time is ~67 ms)
#   vv43     the paper's void rules: unlinked void pairs touch, 4.3 voids per grain (~8000 for 1850)
#   mur0.1   rolling resistance 0.1 (the study's largest)
#   d1.06    void_growth = "dilation" at 1.06 (radii; +19 % void volume), with the shipped gap
#   d1.10    void_growth = "dilation" at 1.10 (+33 %, the paper scenes' ice until 2026-12-24), with the gap
#   wall     freeze_front = "wall": the shipped ice grown behind a front from the tube wall inward (the heat
#            leaves through the wall; only a few per cent of the water freezes at the supercooled nucleation)
#   top      freeze_front = "top": a front from the pile top down
#   buoy     the water, buoyancy only (no drag): which part of the water loosens the dense start (the wet
#            mu_r 0 ensemble's r000 loses 0.0034 in 20 cycles where the dry one holds); CYCLES=12 for these
#   drag     the water's drag only (Schiller-Naumann with the hindered factor), no buoyancy: a decomposition,
#            not a physical state (the hindered factor is the one that makes buoyant grains settle at RZ's speed)
#
#   RUNS=/path/to/runs [ONLY="pore slow"] [WORKERS=1] nohup nice -n 5 bash benchmarks/ensembles/physics/probe_dense.sh &
#
# Outputs $RUNS/probe16_SETTING (ftlab ensemble folders); rerun the same command to go on (--resume).
# The shipped setting on the same piles is the study's own $RUNS/ens16_g099_mur0_dry (its r000-r002).
# Tables: python benchmarks/ensembles/physics/collate.py --ensemble shipped=$RUNS/ens16_g099_mur0_dry \
#             --ensemble pore=$RUNS/probe16_pore ... --out DEST --cycles 6
set -e
# numpy's AVX-512 loops round differently from its AVX2 ones, and one round-off apart a trajectory is another
# realisation: the study's runs use numpy's AVX2 loops on every machine, so they are the same numbers on the AVX2
# machines they began on and on AVX-512 ones (docs/reproduction.md, "The same numbers on another machine"). Since
# ftlab.sim._libm the cycle's own powers no longer depend on it; it stays for any numpy loop on another path
export NPY_DISABLE_CPU_FEATURES=${NPY_DISABLE_CPU_FEATURES-"X86_V4 AVX512_ICL AVX512_SPR"}
cd "$(dirname "$0")/../../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
SOURCE=${SOURCE:-$RUNS/ens_paper}
WORKERS=${WORKERS:-1}
CYCLES=${CYCLES:-6}
N=${N:-3}
for s in ${ONLY:-pore slow vv43 mur0.1 d1.06 d1.10 wall top}; do
  case $s in
    pore) set_=(--set 'freeze_thaw.void_growth="pore"') ;;
    slow) set_=(--set freeze_thaw.freeze_steps=40000 --set freeze_thaw.hold_steps=8000) ;;
    vv43) set_=(--set freeze_thaw.void_void_contact=true --set freeze_thaw.voids_per_grain=4.3) ;;
    mur0.1) set_=(--set contact.rolling_friction=0.1) ;;
    d1.06) set_=(--set 'freeze_thaw.void_growth="dilation"' --set freeze_thaw.dilation=1.06) ;;
    d1.10) set_=(--set 'freeze_thaw.void_growth="dilation"' --set freeze_thaw.dilation=1.10) ;;
    wall) set_=(--set 'freeze_thaw.freeze_front="wall"') ;;
    top) set_=(--set 'freeze_thaw.freeze_front="top"') ;;
    buoy) set_=(--set water.buoyancy=true) ;;
    drag) set_=(--set 'water.drag="schiller_naumann"' --set water.hindered=true) ;;
    *) echo "unknown probe $s" >&2; exit 2 ;;
  esac
  NUMBA_NUM_THREADS=1 python -m ftlab ensemble benchmarks/scenes_dry/paper_dense.toml \
    --realisations "$N" --cycles "$CYCLES" "${set_[@]}" \
    --piles-from "$SOURCE" --out "$RUNS/probe16_$s" --workers "$WORKERS" --resume --quiet
done
