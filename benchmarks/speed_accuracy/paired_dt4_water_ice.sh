#!/bin/bash
# Issue 17: the cycle at t_c/12.5 (void_dt_factor = settle_dt_factor = 4) against the default t_c/50 with the
# physical ice (void_growth "water", mu_r 0, dry), paired by pile: both ensembles start from the same piles, the
# 1.10 paper ensemble's pours resettled at mu_r 0 (--piles-from). The reference is the first 10 cycles of issue
# 16's mu_r 0 dry setting (the same folder, extended to 20 cycles by the study). Voids at the full radius that
# fits (benchmarks/scenes_gap1/, the paper scenes as shipped when these started).
#
#   RUNS=/path/to/runs [ARM="ref dt4"] nohup nice -n 5 bash benchmarks/speed_accuracy/paired_dt4_water_ice.sh &
#   python benchmarks/speed_accuracy/paired_ensembles.py --reference base=$RUNS/ens16_mur0_dry \
#       --arm dt4=$RUNS/ens16_mur0_dry_dt4 --cycles 10 --out benchmarks/speed_accuracy/results_paired_dt4_water_ice
#
# Rerun to go on (--resume). One process per arm, one thread each.
set -e
cd "$(dirname "$0")/../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
SOURCE=${SOURCE:-$RUNS/ens_paper}
export NUMBA_NUM_THREADS=1
S="benchmarks/scenes_gap1/paper_loose.toml benchmarks/scenes_gap1/paper_dense.toml"
for arm in ${ARM:-ref dt4}; do
  case $arm in
    ref) python -m ftlab ensemble $S --realisations 10 --cycles 10 --set contact.rolling_friction=0.0 \
           --piles-from "$SOURCE" --out "$RUNS/ens16_mur0_dry" --workers "${WORKERS:-1}" --resume --quiet & ;;
    dt4) python -m ftlab ensemble $S --realisations 10 --cycles 10 --set contact.rolling_friction=0.0 \
           --set freeze_thaw.void_dt_factor=4 --set freeze_thaw.settle_dt_factor=4 \
           --piles-from "$SOURCE" --out "$RUNS/ens16_mur0_dry_dt4" --workers 1 --resume --quiet & ;;
    *) echo "ARM: ref or dt4, not $arm" >&2; exit 2 ;;
  esac
done
wait
