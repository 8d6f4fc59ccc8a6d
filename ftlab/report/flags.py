"""What the report must not hide: per-series flags and the verdict sentences.

- **τ determined?** The report's rule, stricter than the fit's own
  ``identifiable`` (a finite stderr below the value): τ counts as determined
  only when the fit is identifiable, τ is not at a bound and its relative
  error is at most ``TAU_REL_MAX`` (50 %). Otherwise it is "not identifiable"
  and the page shows a bound, τ ≤ τ̂ + 2σ, instead of a value.
- **Settle cap**: cycles of a run whose settle ended at ``settle_max_steps``
  (``static = 0`` in ``cycles.csv``; for an ensemble, (realisation, cycle)
  pairs).
- **Frames rejected**: frames of an experiment whose bed interface is flagged
  (``grain_ok`` False in ``heights.csv``); ``images cycles`` does not use them.
"""
from __future__ import annotations

import math

import numpy as np

from ftlab.report import html as H

TAU_REL_MAX = 0.5  #: relative error of tau above which it is "not identifiable"

#: what each packing fraction is, in one line (shown beside every curve)
ETA_DEFINITIONS = {
    "experiment": "η = M / (ρ π R² H): bed height H from the frames (mean over the tube's inner width of the "
                  "bed's top seen from the side, wall layer included)",
    "eta_height": "η_height = N V_grain / (π R² H): the same definition on the simulated packing (H = mean over "
                  "the full inner width of its side-view silhouette, wall layer included; 4 view directions)",
    "eta_bulk": "η_bulk = V_grain / μ_v over the bulk Voronoi cells (grains farther than the bulk margin from "
                "wall, floor and top: the paper's simulation value)",
}


def tau_status(fit: dict | None) -> dict:
    """Is τ determined? ``{"ok": bool, "text": str, "reason": str}``; ``text``
    is the value ± error, or a bound when it is not identifiable."""
    if not fit:
        return {"ok": False, "text": "—", "reason": "no fit"}
    if fit.get("model") == "constant":
        return {"ok": False, "text": "— (η constant: τ not identifiable)", "reason": "the law does not beat a constant η"}
    t = (fit.get("params") or {}).get("tau") or {}
    v, e = t.get("value"), t.get("stderr")
    if v is None:
        return {"ok": False, "text": "—", "reason": "τ not fitted"}
    if t.get("at_bound"):
        return {"ok": False, "text": f"τ at its bound {H.fmt_num(v)} (not identifiable)",
                "reason": "τ hit a bound of the fit"}
    if e is None or not math.isfinite(e):
        return {"ok": False, "text": f"τ ≈ {H.fmt_num(v)}, no error bar (not identifiable)",
                "reason": "τ has no error bar"}
    rel = e / abs(v) if v else math.inf
    if not fit.get("identifiable", True) or rel > TAU_REL_MAX:
        return {"ok": False, "text": f"τ ≤ {H.fmt_num(v + 2 * e, 3)} (not identifiable)",
                "reason": f"relative error of τ {100 * rel:.0f} % > {100 * TAU_REL_MAX:.0f} %"}
    return {"ok": True, "text": H.fmt_pm(v, e), "reason": f"relative error {100 * rel:.0f} %"}


def unsettled(sim) -> tuple[int, int, list[int]]:
    """(capped, total, cycles) of a run: settles that ended at the cap."""
    c = sim.cycles
    proto = c["cycle"].to_numpy(int) >= 1  # cycle 0 is the pile (its pour has its own check)
    if "unsettled" in c.columns:  # an ensemble: realisations per cycle
        n = (c["n"].to_numpy(int) if "n" in c.columns else np.ones(len(c), int))[proto]
        k = c["unsettled"].to_numpy(int)[proto]
        return int(k.sum()), int(n.sum()), [int(x) for x in c["cycle"].to_numpy(int)[proto][k > 0]]
    if "static" not in c.columns:
        return 0, 0, []
    st = c["static"].astype(str).str.strip().str.lower()
    capped = st.isin(("0", "false", "0.0"))
    return int((capped & proto).sum()), int(proto.sum()), [int(x) for x in c["cycle"][capped & proto]]


def rejected_frames(exp) -> tuple[int, int] | None:
    """(flagged, total) frames of an experiment's heights table, or None without one."""
    h = exp.heights
    if h is None or "grain_ok" not in h.columns:
        return None
    ok = h["grain_ok"].astype(str).str.strip().str.lower().isin(("true", "1", "1.0"))
    return int((~ok).sum()), int(len(h))


def compare(a: tuple, b: tuple) -> tuple[float, float | None]:
    """Difference of two (value, stderr) and its size in combined stderrs."""
    (va, ea), (vb, eb) = a, b
    d = va - vb
    if ea is None or eb is None:
        return d, None
    s = math.hypot(ea, eb)
    return d, (d / s if s > 0 else None)


def agreement(z: float | None) -> str:
    if z is None:
        return "cannot be judged (an error bar is missing)"
    if abs(z) <= 2:
        return f"agree ({abs(z):.1f} σ)"
    return f"differ ({abs(z):.1f} σ)"
