#!/bin/bash
# Issue 16 at a stop: keep the finished realisations of the study's settings in the repository and write the tables.
#   RUNS=/path/to/runs bash benchmarks/ensembles/physics/stop_tables.sh
# For each setting folder RUNS/ens16_g099_SETTING that exists: archive.py save -> benchmarks/ensembles/physics/runs/SETTING
# (resume next time with archive.py restore), partial_tables.py over the realisations at 20 cycles ->
# benchmarks/ensembles/physics/g099_SETTING_partial/. Then the wet mu_r scan collated pile by pile, the committed
# mu_r 0 wet tables standing for its runs -> benchmarks/ensembles/physics/scan_wet/ (study.md, study.png).
set -e
cd "$(dirname "$0")/../../.."
RUNS=${RUNS:?set RUNS to the folder of long runs}
P=benchmarks/ensembles/physics
PY=${PYTHON:-python}
scan=(--ensemble "mur0_wet=$P/g099_mur0_wet_partial:0")
for s in mur0.02_wet mur0.05_wet mur0.1_wet mur0.02_dry mur0.05_dry mur0.1_dry; do
  d=$RUNS/ens16_g099_$s
  [ -f "$d/ensemble.toml" ] || continue
  $PY benchmarks/ensembles/archive.py save "$d" "$P/runs/$s"
  # the realisations archived so far (restored or run here) are what the tables use
  if $PY benchmarks/ensembles/partial_tables.py "$P/runs/$s" --out "$P/g099_${s}_partial" --cycles 20 --bootstrap 400; then
    [[ $s == *_wet ]] && scan+=(--ensemble "$s=$P/g099_${s}_partial:${s:3:-4}")
  fi
done
if [ ${#scan[@]} -gt 2 ]; then
  # the paper's simulated levels (shared/DESIGN.md) drawn beside the scan's
  $PY $P/collate.py "${scan[@]}" --out $P/scan_wet --cycles 20 --reference paper_loose=0.594 --reference paper_dense=0.600
fi
