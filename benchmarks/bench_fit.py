"""Speed of ftlab.fit: time per single fit, per law comparison and per
global fit (median over repeats), and the cost and gain of the polishing
pass on NIST BoxBOD.  Not part of the test suite.

    python benchmarks/bench_fit.py [--repeats 30] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from ftlab.fit import LAWS, compare_laws, fit_global, fit_law, fit_model, mehta
from ftlab.provenance import host, versions

REPO = Path(__file__).resolve().parents[1]
NIST = REPO.parent / "shared" / "data" / "nist_strd" / "BoxBOD.dat"


def _median_time(f, repeats):
    f()  # warm-up (imports, first-call caches)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts)


def _series(eta_inf, delta, tau, seed, n=21):
    x = np.arange(float(n))
    rng = np.random.default_rng(seed)
    return x, mehta(x, eta_inf, delta, tau) + rng.normal(0, 0.001, n), np.full(n, 0.001)


def _boxbod():
    rows = [ln.split() for ln in NIST.read_text().splitlines()[60:] if ln.strip()]
    data = np.array(rows, float)
    return data[:, 1], data[:, 0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    R = a.repeats
    loose = _series(0.592, 0.019, 3.5, 1)
    dense = _series(0.596, -0.021, 3.4, 2)
    brlp = _series(0.600, 0.0002, 3.5, 9)
    long = _series(0.592, 0.019, 350.0, 3, n=2000)
    rows = []

    def add(name, f):
        med, best = _median_time(f, R)
        rows.append({"case": name, "median_ms": med * 1e3, "min_ms": best * 1e3})

    for law in LAWS:
        add(f"fit_law {law}, 21 points", lambda law=law: fit_law(*loose, law=law))
    add("fit_law mehta, 2000 points", lambda: fit_law(*long))
    add("fit_law mehta, conf_interval", lambda: fit_law(*loose, conf_interval=True))
    add("fit_law mehta, near asymptote (constant)", lambda: fit_law(*brlp))
    add("compare_laws (3 laws), 21 points", lambda: compare_laws(*loose))
    add("fit_global 2 series (share eta_inf)", lambda: fit_global([loose, dense]))
    add("fit_global 3 series (share eta_inf)", lambda: fit_global([loose, dense, brlp]))
    add("LAWS['mehta'].guess only", lambda: LAWS["mehta"].guess(loose[1], n=loose[0]))

    polish = []
    if NIST.exists():
        # cost and gain of the polishing pass, NIST BoxBOD from its Start 2
        x, y = _boxbod()
        cert_b2 = 5.4723748542e-01  # NIST certified b2 (BoxBOD.dat header)
        m = LAWS["mehta"]
        for on in (False, True):
            def f(on=on):
                p = m.make_params(eta_inf=100.0, delta_eta=100.0, tau=1 / 0.75)
                p["delta_eta"].set(expr="eta_inf")
                return fit_model(m, x, y, params=p, polish=on)
            r = f()
            med, _ = _median_time(f, R)
            b2 = 1 / r.params["tau"].value
            polish.append({"polish": on, "median_ms": med * 1e3,
                           "digits_b2": float(-np.log10(abs(b2 - cert_b2) / cert_b2))})
    out = {"repeats": R, "timings": rows, "polish_boxbod": polish, "versions": versions(), "host": host()}
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"ftlab.fit benchmark, median of {R} repeats ({host()['platform']}, {host()['cpu_count']} cpus)")
    print(f"  {'case':<44}{'median ms':>10}{'min ms':>9}")
    for r in rows:
        print(f"  {r['case']:<44}{r['median_ms']:>10.2f}{r['min_ms']:>9.2f}")
    for p in polish:
        print(f"  BoxBOD start 2, polish={str(p['polish']):<5}: {p['median_ms']:.2f} ms, "
              f"b2 correct to {p['digits_b2']:.1f} digits")
    return 0


if __name__ == "__main__":
    sys.exit(main())
