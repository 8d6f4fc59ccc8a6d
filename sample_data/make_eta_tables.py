"""Generate the shipped eta(n) sample tables from the paper's experimental fits.

    python sample_data/make_eta_tables.py [OUT_DIR]   (default: beside this file)

Each table is eta(n) = eta_inf - delta_eta * exp(-n / tau) at cycles 0..20,
plus Gaussian noise of standard deviation SIGMA (the column eta_err), drawn
from numpy's PCG64 generator with the seed below, and rounded to 6 decimals.
Parameters: Ludewig et al., "Toward Bernal random loose packing through
freeze-thaw cycling", experimental fits (loose and dense starts); the
near-0.60 start, which the paper reports "is not influenced by freeze-thaw
cycling", is given a change far below the noise (see eta_tables.md).
Only numpy is needed; the output is byte-for-byte reproducible.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

SEED = 20130517
SIGMA = 0.001
CYCLES = np.arange(0, 21)
#: name -> (eta_inf, delta_eta, tau) used to generate each table
TABLES = {
    "eta_loose": (0.592, 0.019, 3.5),   # paper: 0.592 ± 0.001, 0.019 ± 0.001, 3.5 ± 0.3
    "eta_dense": (0.596, -0.021, 3.4),  # paper: 0.596 ± 0.002, -0.021 ± 0.001, 3.4 ± 0.7
    "eta_brlp": (0.600, 0.0003, 3.5),   # near Bernal RLP: change 0.3 sigma, "barely moves"
}


def make_tables(seed: int = SEED) -> dict[str, str]:
    """CSV text of each table, name -> text (columns cycle,eta,eta_err)."""
    rng = np.random.default_rng(seed)
    out = {}
    for name, (eta_inf, delta_eta, tau) in TABLES.items():
        eta = eta_inf - delta_eta * np.exp(-CYCLES / tau) + rng.normal(0.0, SIGMA, CYCLES.size)
        rows = ["cycle,eta,eta_err"]
        rows += [f"{n},{e:.6f},{SIGMA:.6f}" for n, e in zip(CYCLES, eta)]
        out[name] = "\n".join(rows) + "\n"
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out_dir = Path(argv[0]) if argv else Path(__file__).resolve().parent
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, text in make_tables().items():
        (out_dir / f"{name}.csv").write_text(text)
        print(f"wrote {out_dir / (name + '.csv')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
