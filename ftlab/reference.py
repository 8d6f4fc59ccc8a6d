"""The reference paper's numbers, as data.

Ludewig, Vandewalle, Dorbolo, Pakpour, Lumay, *Toward Bernal Random Loose
Packing through freeze-thaw cycling* (``shared/paper/freeze_thaw_brlp.tex``).
These are the values DESIGN.md ("Numbers to check against") tabulates: the
Mehta-law fits ``eta(n) = eta_inf - delta_eta * exp(-n / tau)`` of Fig. 3,
and the geometry of the experiment and of the simulation. They are used as
an optional reference column in ``ftlab report`` and as the parameters the
demo renders its sample frames from.
"""
from __future__ import annotations

PAPER = (
    "Ludewig, Vandewalle, Dorbolo, Pakpour, Lumay, "
    "'Toward Bernal Random Loose Packing through freeze-thaw cycling'"
)

#: Bernal's random loose packing fraction, to which both starts converge.
ETA_BRLP = 0.60

#: Mehta-law fits of the paper (Fig. 3): (kind, start) -> {param: (value, stderr)}.
#: kind is "experiment" or "simulation"; start is "loose" or "dense".
MEHTA_FITS: dict[tuple[str, str], dict[str, tuple[float, float]]] = {
    ("experiment", "loose"): {"eta_inf": (0.592, 0.001), "delta_eta": (0.019, 0.001), "tau": (3.5, 0.3)},
    ("experiment", "dense"): {"eta_inf": (0.596, 0.002), "delta_eta": (-0.021, 0.001), "tau": (3.4, 0.7)},
    ("simulation", "loose"): {"eta_inf": (0.594, 0.001), "delta_eta": (0.019, 0.001), "tau": (9.7, 1.2)},
    ("simulation", "dense"): {"eta_inf": (0.600, 0.001), "delta_eta": (-0.005, 0.001), "tau": (5.0, 0.5)},
}

#: The experiment's geometry and protocol (paper, "Experimental set-up").
EXPERIMENT = {
    "tube_inner_diameter_mm": 18.4,
    "grain_diameter_mm": 0.5,
    "T_cold_C": -4.0,
    "T_warm_C": 24.0,
    "eta0_fig2": 0.573,  # the cycle of Fig. 2 (bottom)
}

#: The simulation's geometry (paper, "Numerical simulations").
SIMULATION = {
    "tube_diameter_mm": 10.0,
    "grain_diameter_mm": 1.0,
    "n_grains": 1850,
    "grain_density_kg_m3": 2500.0,
    "n_void_spheres_typical": 8000,
    "cycles": 20,
}


def mehta_reference(kind: str, start: str) -> dict[str, tuple[float, float]] | None:
    """The paper's Mehta fit for one series, or None where it has none.

    Parameters
    ----------
    kind : {"experiment", "simulation"}
    start : str
        The initial packing: "loose" or "dense" (the paper gives no fit for
        its third series, started near eta = 0.60, which barely moves).

    Returns
    -------
    dict or None
        ``{"eta_inf": (value, stderr), "delta_eta": (...), "tau": (...)}``,
        tau in cycles.
    """
    return MEHTA_FITS.get((kind, start))


def classify_start(eta0: float, loose_below: float = 0.59, dense_above: float = 0.602) -> str:
    """Name an initial packing by its packing fraction eta0.

    "loose" below ``loose_below``, "dense" above ``dense_above``, "near BRLP"
    between (the paper's third series starts close to eta_BRLP = 0.60). The
    thresholds sit between the paper's starts: experiment loose 0.573 and
    dense 0.617, simulation loose 0.575 and dense 0.605 (eta_inf - delta_eta
    of the fits above).
    """
    if eta0 < loose_below:
        return "loose"
    if eta0 > dense_above:
        return "dense"
    return "near BRLP"
