"""Template of the bed texture's spectrum for the bead-size estimate, written by
benchmarks/imaging/beadsize_calibration.py (do not edit; rerun it: see its docstring)."""
U_MIN = 0.4
U_MAX = 2.4
TEMPLATE = (  # detrended log k^2 S(k) at u = k d, log-spaced from U_MIN to U_MAX, unit norm
    0.0448, 0.0322, 0.0203, 0.0066, -0.0017, -0.0027, -0.0006, 0.0042,
    0.0077, 0.0086, 0.0072, 0.0008, -0.0093, -0.0255, -0.0467, -0.0747,
    -0.1034, -0.1292, -0.1511, -0.1691, -0.1850, -0.1867, -0.1762, -0.1425,
    -0.0845, -0.0008, 0.0889, 0.1774, 0.2475, 0.2948, 0.3100, 0.3005,
    0.2736, 0.2357, 0.1937, 0.1539, 0.1193, 0.0734, 0.0255, -0.0195,
    -0.0650, -0.1144, -0.1837, -0.2346, -0.2274, -0.1704, -0.0827, -0.0390,
)
