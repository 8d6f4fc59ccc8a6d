#!/bin/bash
# Issue 16 at a stop: keep the finished realisations of the study's settings in the repository and write the tables.
#   RUNS=/path/to/runs bash benchmarks/ensembles/physics/stop_tables.sh
# For each setting folder RUNS/ens16_g099_SETTING that exists: archive.py save -> benchmarks/ensembles/physics/runs/SETTING
# (resume next time with archive.py restore), partial_tables.py over the realisations at 20 cycles ->
# benchmarks/ensembles/physics/g099_SETTING_partial/. Then the wet mu_r scan collated pile by pile, the committed
# mu_r 0 wet tables standing for its runs -> benchmarks/ensembles/physics/scan_wet/ (the settings complete at 10 x 20
# per start; study.md, study.png) and scan_wet_all/ (every setting, on the piles they all have).
set -e
cd "$(dirname "$0")/../../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
P=benchmarks/ensembles/physics
PY=${PYTHON:-python}
scan=(--ensemble "mur0_wet=$P/g099_mur0_wet_partial:0")
all=()
for s in mur0.02_wet mur0.05_wet mur0.1_wet mur0.02_dry mur0.05_dry mur0.1_dry; do
  d=$RUNS/ens16_g099_$s
  [ -f "$d/ensemble.toml" ] || continue
  $PY benchmarks/ensembles/archive.py save "$d" "$P/runs/$s"
  # the realisations archived so far (restored or run here) are what the tables use
  if $PY benchmarks/ensembles/partial_tables.py "$P/runs/$s" --out "$P/g099_${s}_partial" --cycles 20 --bootstrap 400; then
    if [[ $s == *_wet ]]; then
      all+=(--ensemble "$s=$P/g099_${s}_partial:${s:3:-4}")
      # complete: every planned realisation of every start has its 20 cycles
      $PY -c "import json,sys; s=json.load(open(sys.argv[1])); p=s['partial']; sys.exit(0 if all(v >= p['realisations_planned'] for v in p['realisations_reached'].values()) else 1)"         "$P/g099_${s}_partial/summary.json" && scan+=(--ensemble "$s=$P/g099_${s}_partial:${s:3:-4}")
    fi
  fi
done
# the paper's simulated levels (shared/DESIGN.md) drawn beside the scan's
REF=(--reference paper_loose=0.594 --reference paper_dense=0.600)
# scan_wet: the complete settings, on all their piles; scan_wet_all: every setting, on the piles all of them have
[ ${#scan[@]} -gt 2 ] && $PY $P/collate.py "${scan[@]}" --out $P/scan_wet --cycles 20 "${REF[@]}"
[ ${#all[@]} -gt $(( ${#scan[@]} - 2 )) ] && $PY $P/collate.py "${scan[@]:0:2}" "${all[@]}" --out $P/scan_wet_all --cycles 20 "${REF[@]}"
true
