"""Put the study's committed tables into docs/freeze_thaw.md between their markers.

    python benchmarks/ensembles/physics/fill_docs.py

Each marker pair ``<!-- NAME -->`` ... ``<!-- /NAME -->`` in docs/freeze_thaw.md is refilled with the file
named for it below (a table written by ``stop_tables.sh`` or ``probe_figure.py``); a marker whose file is
missing is left as it is, and a file whose marker is missing is named on stderr.
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
DOC = ROOT / "docs" / "freeze_thaw.md"
P = ROOT / "benchmarks" / "ensembles" / "physics"
FILES = {"SCANWET": P / "scan_wet" / "study.md", "SCANDRY": P / "scan_dry" / "study.md", "PROBETABLE": P / "probes_dense" / "probes.md"}


def main() -> int:
    text = DOC.read_text()
    for name, f in FILES.items():
        a, b = f"<!-- {name} -->", f"<!-- /{name} -->"
        if a not in text or b not in text:
            print(f"{DOC}: no {a} ... {b}; {f.name} not filled in", file=sys.stderr)
            continue
        if not f.is_file():
            continue
        head, rest = text.split(a, 1)
        _, tail = rest.split(b, 1)
        text = head + a + "\n" + f.read_text().strip() + "\n" + b + tail
    DOC.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
