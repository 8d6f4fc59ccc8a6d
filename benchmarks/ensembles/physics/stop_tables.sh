#!/bin/bash
# Issue 16 at a stop: keep the finished realisations of the study's settings in the repository and write the tables.
#   RUNS=/path/to/runs [PYTHON=python] bash benchmarks/ensembles/physics/stop_tables.sh
# For each setting folder RUNS/ens16_g099_SETTING that exists: archive.py save -> benchmarks/ensembles/physics/runs/SETTING
# (resume next time with archive.py restore), partial_tables.py over the realisations at 20 cycles ->
# benchmarks/ensembles/physics/g099_SETTING_partial/. Then, pile by pile (study.md, study.png):
#   scan_wet/      the wet mu_r scan, the settings complete at 10 x 20 per start (the committed mu_r 0 wet tables
#                  standing for its runs); scan_wet_all/ every wet setting on the piles they all have, while one is short;
#   scan_dry/      the same for the dry settings (the committed mu_r 0 dry tables standing for its runs), scan_dry_all/;
#   wet_dry/murX/  the water at each mu_r that has both a wet and a dry table: dry against wet by pile.
# The dry mu_r 0 setting, run again since the ninth session (its folders were lost with the AVX2 machine): its rerun
# is archived in runs/mur0_dry, checked row by row against the committed tables (mur0_dry_rerun.md, roundoff.py),
# and replaces g099_mur0_dry_partial/ only where it has at least as many realisations per start.
set -e
cd "$(dirname "$0")/../../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
P=benchmarks/ensembles/physics
PY=${PYTHON:-python}
complete() {  # every planned realisation of every start has its 20 cycles
  $PY -c "import json,sys; s=json.load(open(sys.argv[1])); p=s['partial']; sys.exit(0 if all(v >= p['realisations_planned'] for v in p['realisations_reached'].values()) else 1)" "$1/summary.json"
}
reached() {  # the realisations per start in a table folder, as "loose dense"
  $PY -c "import json,sys; s=json.load(open(sys.argv[1])); r=s.get('partial', {}).get('realisations_reached') or {k: v['n_realisations'] for k, v in s['scenes'].items()}; print(r.get('paper_loose', 0), r.get('paper_dense', 0))" "$1/summary.json"
}
d=$RUNS/ens16_g099_mur0_dry
if [ -f "$d/ensemble.toml" ]; then
  $PY benchmarks/ensembles/archive.py save "$d" "$P/runs/mur0_dry"
  tmp=$(mktemp -d)
  if [ -d "$P/runs/mur0_dry" ] && $PY benchmarks/ensembles/partial_tables.py "$P/runs/mur0_dry" --out "$tmp" --cycles 20 \
      --bootstrap 400 --min-realisations 1 > /dev/null; then
    $PY $P/roundoff.py $P/g099_mur0_dry_partial/realisations.csv "$tmp/realisations.csv" --labels committed rerun \
      > $P/mur0_dry_rerun.md || true
    read -r cl cd <<< "$(reached $P/g099_mur0_dry_partial)"
    read -r nl nd <<< "$(reached "$tmp")"
    if (( nl >= cl && nd >= cd && nl >= 2 && nd >= 2 )); then
      $PY benchmarks/ensembles/partial_tables.py "$P/runs/mur0_dry" --out $P/g099_mur0_dry_partial --cycles 20 --bootstrap 400
    fi
  fi
  rm -rf "$tmp"
fi
wet=(--ensemble "mur0_wet=$P/g099_mur0_wet_partial:0"); wet_all=()
dry=(--ensemble "mur0_dry=$P/g099_mur0_dry_partial:0"); dry_all=()
# a setting with no run folder here has nothing new: its committed tables stand, and the tables built on them are
# written again only where one of their settings is new (refitted on another machine, the bootstrap intervals differ
# in the 10th digit, and a stop should not commit that)
fresh_wet=0; fresh_dry=0; fresh=" "
[ -f "$RUNS/ens16_g099_mur0_dry/ensemble.toml" ] && { fresh_dry=1; fresh+="mur0_dry "; }
for s in mur0.02_wet mur0.05_wet mur0.1_wet mur0.02_dry mur0.05_dry mur0.1_dry; do
  d=$RUNS/ens16_g099_$s
  new=0
  [ -f "$d/ensemble.toml" ] && { $PY benchmarks/ensembles/archive.py save "$d" "$P/runs/$s"; new=1; }
  [ -f "$P/runs/$s/ensemble.toml" ] || continue
  if (( new )) || [ ! -f "$P/g099_${s}_partial/summary.json" ]; then
    # the realisations archived so far (restored or run here) are what the tables use
    $PY benchmarks/ensembles/partial_tables.py "$P/runs/$s" --out "$P/g099_${s}_partial" --cycles 20 --bootstrap 400 \
      || continue
    fresh+="$s "; if [[ $s == *_wet ]]; then fresh_wet=1; else fresh_dry=1; fi
  fi
  e=(--ensemble "$s=$P/g099_${s}_partial:${s:3:-4}")
  if [[ $s == *_wet ]]; then wet_all+=("${e[@]}"); complete "$P/g099_${s}_partial" && wet+=("${e[@]}")
  else dry_all+=("${e[@]}"); complete "$P/g099_${s}_partial" && dry+=("${e[@]}"); fi
done
# the paper's simulated levels (shared/DESIGN.md) drawn beside the scan's
REF=(--reference paper_loose=0.594 --reference paper_dense=0.600)
# scan_X: the complete settings, on all their piles; scan_X_all: every setting, on the piles all of them have
if (( fresh_wet )); then
  [ ${#wet[@]} -gt 2 ] && $PY $P/collate.py "${wet[@]}" --out $P/scan_wet --cycles 20 "${REF[@]}"
  [ ${#wet_all[@]} -gt $(( ${#wet[@]} - 2 )) ] && $PY $P/collate.py "${wet[@]:0:2}" "${wet_all[@]}" --out $P/scan_wet_all --cycles 20 "${REF[@]}"
fi
if (( fresh_dry )); then
  [ ${#dry[@]} -gt 2 ] && $PY $P/collate.py "${dry[@]}" --out $P/scan_dry --cycles 20 "${REF[@]}"
  [ ${#dry_all[@]} -gt $(( ${#dry[@]} - 2 )) ] && $PY $P/collate.py "${dry[@]:0:2}" "${dry_all[@]}" --out $P/scan_dry_all --cycles 20 "${REF[@]}"
fi
# the water, mu_r by mu_r: the dry and the wet setting of the same piles (no knob value: no slope)
for m in mur0 mur0.02 mur0.05 mur0.1; do
  fd=$P/g099_${m}_dry_partial; fw=$P/g099_${m}_wet_partial
  [ -f "$fd/summary.json" ] && [ -f "$fw/summary.json" ] || continue
  [[ $fresh == *" ${m}_dry "* || $fresh == *" ${m}_wet "* || ! -f $P/wet_dry/$m/study.md ]] || continue
  $PY $P/collate.py --ensemble "${m}_dry=$fd" --ensemble "${m}_wet=$fw" --out $P/wet_dry/$m --cycles 20 "${REF[@]}" > /dev/null
done
true
