"""How far a back-lit camera's bed top (the silhouette: the highest grain along
each line of sight, averaged over the columns) sits above the mean height of
the bed's top surface over the tube's cross-section, for a packing of equal
spheres in a cylinder.

    python benchmarks/imaging/silhouette_vs_surface.py [POSITIONS.csv] [--d 0.001] [--tube 0.008]

POSITIONS.csv: x_m,y_m,z_m per grain (default: the DEM pile of tests/data/camera).
Prints both heights and their difference in grain diameters.
"""
import argparse
from pathlib import Path

import numpy as np


def heights(P: np.ndarray, r: float, R: float, n: int = 801) -> tuple[float, float]:
    """(mean surface height over the disc, mean silhouette height over the columns)."""
    x = np.linspace(-R, R, n)
    xx, yy = np.meshgrid(x, x)
    inside = xx**2 + yy**2 < R**2
    px, py = xx[inside], yy[inside]
    surf = np.zeros(px.size)
    sil = np.zeros(x.size)
    for gx, gy, gz in P:
        d2 = (px - gx) ** 2 + (py - gy) ** 2
        m = d2 < r * r
        surf[m] = np.maximum(surf[m], gz + np.sqrt(r * r - d2[m]))
        c2 = (x - gx) ** 2
        k = c2 < r * r
        sil[k] = np.maximum(sil[k], gz + np.sqrt(r * r - c2[k]))
    return float(surf.mean()), float(sil[np.abs(x) < R].mean())


def main() -> None:
    here = Path(__file__).resolve().parents[2]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("positions", nargs="?", default=here / "tests/data/camera/pile_8mm_pos.csv")
    ap.add_argument("--d", type=float, default=0.001, help="grain diameter, m (default 0.001)")
    ap.add_argument("--tube", type=float, default=0.008, help="tube inner diameter, m (default 0.008)")
    a = ap.parse_args()
    P = np.loadtxt(a.positions, delimiter=",", skiprows=1)
    surf, sil = heights(P, a.d / 2, a.tube / 2)
    print(f"{len(P)} grains: mean surface {surf * 1e3:.3f} mm, silhouette {sil * 1e3:.3f} mm, "
          f"difference {(sil - surf) / a.d:.3f} d")


if __name__ == "__main__":
    main()
