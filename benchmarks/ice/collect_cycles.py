"""Collect run folders' cycles.csv into one table (stdout): one row per run and cycle.

    python benchmarks/ice/collect_cycles.py RUN [RUN ...] > table.csv

Columns: the run's folder name, then the heave and packing columns of
``cycles.csv`` that the ice studies read (docs/freeze_thaw.md, "Ice").
"""
import csv
import sys
from pathlib import Path

COLS = ["cycle", "eta_bulk", "eta_height", "H_top_mm", "rise_mm", "rise_ramp_mm", "rise_bound_mm",
        "void_pore_fraction", "dilation_used", "overlap_freeze_d", "overlap_hold_d", "voids_per_grain",
        "settle_steps", "cpu_s", "H_thaw_mm"]


def main(argv):
    if not argv:
        sys.exit("usage: collect_cycles.py RUN [RUN ...]")
    w = csv.writer(sys.stdout, lineterminator="\n")
    w.writerow(["run"] + COLS)
    for run in argv:
        path = Path(run) / "cycles.csv"
        if not path.is_file():
            sys.exit(f"{path}: no cycles.csv (not a run folder?)")
        for row in csv.DictReader(open(path)):
            w.writerow([Path(run).name] + [row.get(c, "") for c in COLS])


if __name__ == "__main__":
    main(sys.argv[1:])
