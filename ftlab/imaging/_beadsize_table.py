"""Template of the bed texture's spectrum for the bead-size estimate, written by
benchmarks/imaging/beadsize_calibration.py (do not edit; rerun it: see its docstring)."""
U_MIN = 0.4
U_MAX = 2.4
TEMPLATE = (  # detrended log k^2 S(k) at u = k d, log-spaced from U_MIN to U_MAX, unit norm
    0.0484, 0.0362, 0.0176, 0.0056, -0.0006, -0.0005, 0.0021, 0.0066,
    0.0102, 0.0078, 0.0018, -0.0023, -0.0099, -0.0245, -0.0455, -0.0756,
    -0.1042, -0.1293, -0.1520, -0.1692, -0.1898, -0.1861, -0.1794, -0.1492,
    -0.0799, -0.0006, 0.0916, 0.1799, 0.2462, 0.2929, 0.3121, 0.3009,
    0.2730, 0.2402, 0.1914, 0.1510, 0.1143, 0.0691, 0.0246, -0.0213,
    -0.0660, -0.1150, -0.1761, -0.2359, -0.2243, -0.1688, -0.0801, -0.0372,
)
