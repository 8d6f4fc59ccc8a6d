"""Tables of the bed-top correction, written by benchmarks/imaging/bedtop_calibration.py (do not edit;
rerun it: see its docstring for the renders and the command)."""
BEAD_PX = (6.0, 11.0, 16.0, 23.0, 34.0)
BLUR_PX = (0.3, 0.75, 1.25, 1.75)  # optical blur (Gaussian sigma, px)
BIAS_PX = (  # whole_width_mean - the true whole-width mean, px; rows: BEAD_PX, columns: BLUR_PX
    (0.2771, 0.0478, 0.4069, 0.7363),
    (-0.2038, -0.4008, -0.4343, -0.2454),
    (-0.2904, -0.4416, -0.5631, -0.6517),
    (-0.321, -0.4705, -0.6375, -0.7856),
    (-0.3346, -0.5051, -0.6758, -0.8486),
)
MIN_ROUGHNESS_D = 0.2  # grain_roughness_px / bead px below this: not a rough 3-D top
