#!/bin/bash
# Issue 16 item 2: the physical ice (void_growth "water", as shipped) on the paper scenes, ensembles of
# 10 realisations x 20 cycles per start, for mu_r in {0, 0.02, 0.05, 0.1}, dry and wet (buoyancy +
# Schiller-Naumann drag + Richardson-Zaki hindering in the settle). Every setting starts from the same
# piles: the 1.10 paper ensemble's pours (--piles-from), so settings compare pile by pile.
#
#   RUNS=/path/to/runs SOURCE=$RUNS/ens_paper [ONLY="mur0_dry mur0_wet"] [WORKERS=2] [CYCLES=20] \
#       [EXTRA="--set freeze_thaw.void_dt_factor=4 ..."] [PREFIX=ens16_g099_] \
#       nohup nice -n 15 bash benchmarks/ensembles/physics/run_study.sh &
#
# The shipped scenes since the fifth session of 2026-12-24 (voids 1 % inside their pore): outputs
# $RUNS/${PREFIX}SETTING. The mu_r 0 dry ensemble run before, with voids at the full radius
# (benchmarks/scenes_gap1/, RUNS/ens16_mur0_dry), is kept as the study's measure of the push
# (benchmarks/speed_accuracy/paired_dt4_water_ice.sh resumes it).
#
# SOURCE, when its folder is gone: its pours again, bit for bit, and only them (~0.4 CPU h for the 20 piles):
#   NUMBA_NUM_THREADS=1 python benchmarks/ensembles/paper/repour.py --out $RUNS/ens_paper
# At a stop, keep the finished realisations in the repository, and put them back before going on:
#   python benchmarks/ensembles/archive.py save $RUNS/${PREFIX}SETTING benchmarks/ensembles/physics/runs/SETTING
#   python benchmarks/ensembles/archive.py restore benchmarks/ensembles/physics/runs/SETTING $RUNS/${PREFIX}SETTING
# Rerun the same command to go on after any interruption (--resume). Collate what is there with
#   python benchmarks/ensembles/physics/collate.py --ensemble mur0_dry=$RUNS/ens16_mur0_dry:0 ... --out DEST
# Cost on the AMD EPYC of 2026-12-24: 48-55 CPU s per dry realisation-cycle at mu_r 0 (medians of the first runs),
# ~1.5x that wet (the quick scene's +53 %, docs/freeze_thaw.md "Water"): ~6 CPU h per dry setting, ~9 wet.
# Since the fifth session the shipped paper scenes run at t_c/12.5: 0.32 of that, ~2 CPU h per dry setting.
# Since the seventh session of 2026-12-24 the shipped paper scenes are wet (the mu_r 0 wet setting's [water]): the dry
# settings run benchmarks/scenes_dry/ (the scenes shipped until then), so every ensemble of the study resumes as it began.
set -e
# numpy's AVX-512 loops round differently from its AVX2 ones, and one round-off apart a trajectory is another
# realisation: the study's runs use numpy's AVX2 loops on every machine, so they are the same numbers on the AVX2
# machines they began on and on AVX-512 ones (docs/reproduction.md, "The same numbers on another machine"). Since
# ftlab.sim._libm the cycle's own powers no longer depend on it; it stays for any numpy loop on another path
export NPY_DISABLE_CPU_FEATURES=${NPY_DISABLE_CPU_FEATURES-"X86_V4 AVX512_ICL AVX512_SPR"}
cd "$(dirname "$0")/../../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
SOURCE=${SOURCE:-$RUNS/ens_paper}
WORKERS=${WORKERS:-2}
CYCLES=${CYCLES:-20}
PREFIX=${PREFIX:-ens16_g099_}
read -r -a EXTRA_ARGS <<< "${EXTRA:-}"
# the wet mu_r scan first since the seventh session of 2026-12-24 (the shipped scenes are wet), then the dry one;
# since the eighth, mu_r 0.1 before 0.05 (the ends of the scan first: the slope), then 0.05 and 0.02 for its shape
ORDER="mur0_dry mur0_wet mur0.1_wet mur0.05_wet mur0.02_wet mur0.1_dry mur0.05_dry mur0.02_dry"
WET=(--set water.buoyancy=true --set 'water.drag="schiller_naumann"' --set water.hindered=true)
for s in ${ONLY:-$ORDER}; do
  mur=${s#mur}; mur=${mur%_*}; [[ $mur == *.* ]] || mur=$mur.0
  # the dry settings from the dry scenes shipped until the seventh session (benchmarks/scenes_dry/), the wet ones from
  # the shipped scenes, wet since then (the same [water] switches as WET: the same ensembles either way)
  extra=(); SC=benchmarks/scenes_dry; [[ $s == *_wet ]] && { extra=("${WET[@]}"); SC=scenes; }
  NUMBA_NUM_THREADS=1 python -m ftlab ensemble "$SC/paper_loose.toml" "$SC/paper_dense.toml" \
    --realisations 10 --cycles "$CYCLES" --set contact.rolling_friction=$mur "${extra[@]}" "${EXTRA_ARGS[@]}" \
    --piles-from "$SOURCE" --out "$RUNS/$PREFIX$s" --workers "$WORKERS" --resume --quiet
done
