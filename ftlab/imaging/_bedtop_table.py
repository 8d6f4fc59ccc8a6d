"""Tables of the bed-top correction, written by benchmarks/imaging/bedtop_calibration.py (do not edit;
rerun it: see its docstring for the renders and the command)."""
BEAD_PX = (6.0, 11.0, 16.0, 23.0, 34.0)
BLUR_PX = (0.3, 0.75, 1.25, 1.75)  # optical blur (Gaussian sigma, px)
EDGE_PX = (  # grain_row_px - truth over the kept columns, px; rows: BEAD_PX, columns: BLUR_PX
    (0.4566, 0.2987, 0.6456, 0.9983),
    (-0.2202, -0.3376, -0.2957, 0.0115),
    (-0.264, -0.4416, -0.5451, -0.4964),
    (-0.2883, -0.4475, -0.5585, -0.6435),
    (-0.3178, -0.4462, -0.5537, -0.6544),
)
WALL_S_D = (0.0147, 0.0265, 0.0516, 0.0835, 0.1225, 0.1562, 0.2386, 0.4167)  # distance of a wall column from the inner wall edge, d
WALL_DEPTH_D = (1.5302, 1.1517, 0.7917, 0.7173, 0.6158, 0.5367, 0.483, 0.3747)  # its depth below the kept columns' mean, d
MARGIN_PX = 3.0  # wall_margin_px of the calibration
