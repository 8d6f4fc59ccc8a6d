"""Is the freeze-thaw compaction homogeneous? (issue 16, "What it must show" 3)

Now `ftlab homogeneity` (ftlab/structure/homogeneity.py: the measures, their
definitions and tests); this script keeps the command the results here were
made with:

    python benchmarks/peer_envelope/homogeneity.py RUN [RUN ...] --out DIR

is `ftlab homogeneity RUN [RUN ...] --out DIR` (the tube radius from each
RUN's scene.toml).
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from ftlab.cli import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main(["homogeneity", *sys.argv[1:]]))
