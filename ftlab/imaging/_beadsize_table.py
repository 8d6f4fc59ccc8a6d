"""Template of the bed texture's spectrum for the bead-size estimate, written by
benchmarks/imaging/beadsize_calibration.py (do not edit; rerun it: see its docstring)."""
U_MIN = 0.4
U_MAX = 2.4
TEMPLATE = (  # detrended log k^2 S(k) at u = k d, log-spaced from U_MIN to U_MAX, unit norm
    0.0448, 0.0322, 0.0203, 0.0066, -0.0017, -0.0027, -0.0007, 0.0041,
    0.0076, 0.0086, 0.0071, 0.0008, -0.0093, -0.0255, -0.0466, -0.0746,
    -0.1031, -0.1289, -0.1509, -0.1690, -0.1851, -0.1868, -0.1763, -0.1427,
    -0.0845, -0.0008, 0.0889, 0.1773, 0.2475, 0.2948, 0.3100, 0.3005,
    0.2736, 0.2357, 0.1937, 0.1539, 0.1193, 0.0734, 0.0255, -0.0195,
    -0.0651, -0.1145, -0.1838, -0.2346, -0.2275, -0.1704, -0.0827, -0.0390,
)
