"""Bias of the two eta_inf estimators on synthetic ensembles with a known truth.

eta_r(n) = eta_inf - delta exp(-n / tau) + u_r(n), u a stationary AR(1) of sd
sigma and lag-1 correlation phi (phi = exp(-1/tau): the scatter is carried by
the one-cycle map, "dynamic"; phi != exp(-1/tau): part of it is not).
For each case, `draws` ensembles of R realisations: the mean and sd of
(estimate - eta_inf) for the Mehta fit of the ensemble mean and for the fixed
point of the linear map fitted to every pair.

    python benchmarks/ensemble/map_bias.py --out benchmarks/ensemble/map_bias.csv
"""
import argparse
import math

import numpy as np
import pandas as pd

from ftlab.ensemble import stats as S
from ftlab.errors import FtlabError

ETA_INF, DELTA, TAU = 0.595, 0.02, 5.0


def draw(rng, r, k, sigma, phi):
    n = np.arange(k)
    e = rng.normal(size=(r, k))
    u = np.empty((r, k))
    u[:, 0] = sigma * e[:, 0]
    for i in range(1, k):
        u[:, i] = phi * u[:, i - 1] + sigma * math.sqrt(1 - phi**2) * e[:, i]
    return ETA_INF - DELTA * np.exp(-n / TAU) + u


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--realisations", type=int, default=10)
    ap.add_argument("--cycles", type=int, default=20)
    a = ap.parse_args()
    rng = np.random.default_rng(2026)
    lam = math.exp(-1 / TAU)
    rows = []
    for sigma in (0.001, 0.002, 0.004):
        for phi in (0.0, 0.5, round(lam, 3), 0.95):
            mehta, fmap = [], []
            for _ in range(a.draws):
                x = draw(rng, a.realisations, a.cycles + 1, sigma, phi)
                fmap.append(S.map_fixed_point(x)["value"] - ETA_INF)
                try:
                    mehta.append(S.mehta_fit(x.mean(0))["eta_inf"] - ETA_INF)
                except FtlabError:
                    pass
            rows.append({"sigma": sigma, "phi": phi, "realisations": a.realisations, "cycles": a.cycles,
                         "draws": a.draws, "map_bias": np.mean(fmap), "map_sd": np.std(fmap, ddof=1),
                         "mehta_bias": np.mean(mehta), "mehta_sd": np.std(mehta, ddof=1),
                         "mehta_failed": a.draws - len(mehta)})
            print(rows[-1])
    pd.DataFrame(rows).to_csv(a.out, index=False, float_format="%.6g")


if __name__ == "__main__":
    main()
