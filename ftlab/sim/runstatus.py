"""How a finished run went: capped settles and collapsed cycles, and the exit status.

The work of a run is done when its cycles are; a settle that hit its cap
(``freeze_thaw.settle_max_steps``, ``static = 0`` in ``cycles.csv``) is a
warning, not a failure.  ``docs/sim.md`` ("Exit status") has the rule:

====================================================  ===========
outcome                                                exit status
====================================================  ===========
finished, every settle static                          0
finished, some settles capped (warning on stderr)      0
finished, some settles capped, ``--strict``            1 (STRICT_EXIT)
bad input, unwritable output                           2
the work failed (numerical trouble)                    1 (with ``--strict`` too)
====================================================  ===========

Sweeps and ensembles read a finished run with :func:`run_status` and apply
:func:`exit_status` to its result.
"""
from __future__ import annotations

import json
from pathlib import Path

from ftlab.errors import InputError

#: exit status of a finished run with capped settles under ``--strict``
STRICT_EXIT = 1
#: a cycle whose eta_bulk falls by more than this below the previous one's
#: while its settle is capped has collapsed (the paper's whole compaction is
#: |delta_eta| ~ 0.02; a normal cycle moves eta_bulk by < 0.01)
COLLAPSE_DROP = 0.05


def _flag(v) -> bool:
    return str(v).strip() not in ("0", "False", "false")


def settle_status(rows) -> dict:
    """Capped and collapsed cycles of a run's ``cycles.csv`` rows.

    Parameters
    ----------
    rows : sequence of dict
        One per cycle (cycle 0 = the initial pile), with at least
        ``cycle``, ``static`` and ``eta_bulk``; values as read from the CSV
        (strings) or as computed (numbers, bools).

    Returns
    -------
    dict
        ``capped_cycles``: cycles >= 1 whose settle hit
        ``settle_max_steps``; ``collapsed_cycles``: those of them whose
        ``eta_bulk`` fell by more than :data:`COLLAPSE_DROP` below the
        previous cycle's (a pile blown apart by the ice and still moving;
        ``ke_end_mgd`` says how fast).
    """
    capped, collapsed = [], []
    prev = None
    for r in rows:
        n = int(float(r["cycle"]))
        eta = float(r["eta_bulk"]) if str(r.get("eta_bulk", "")).strip() not in ("", "None") else None
        if n >= 1 and not _flag(r.get("static", 1)):
            capped.append(n)
            if prev is not None and eta is not None and prev - eta > COLLAPSE_DROP:
                collapsed.append(n)
        prev = eta
    return {"capped_cycles": capped, "collapsed_cycles": collapsed}


def warning_lines(status: dict, rows=None, where: str = "") -> list[str]:
    """The stderr warnings for a run's :func:`settle_status` (none when all settled)."""
    out = []
    by = {int(float(r["cycle"])): r for r in (rows or [])}
    pre = f"{where}: " if where else ""
    for n in status.get("collapsed_cycles", []):
        r, p = by.get(n, {}), by.get(n - 1, {})
        detail = ""
        if r and p:
            detail = (f" eta_bulk fell from {float(p['eta_bulk']):.3f} to {float(r['eta_bulk']):.3f} "
                      f"with KE {float(r['ke_end_mgd']):.2g} m g d at the end of its settle:")
        out.append(f"ftlab: warning: {pre}cycle {n} collapsed:{detail} the ice blew the pile apart "
                   "and it had not come to rest; lengthen freeze_thaw.freeze_steps and thaw_steps, "
                   "or lower freeze_thaw.dilation")
    capped = status.get("capped_cycles", [])
    if capped:
        shown = ", ".join(map(str, capped[:10])) + (", ..." if len(capped) > 10 else "")
        out.append(f"ftlab: warning: {pre}{len(capped)} cycle(s) ended their settle at "
                   f"freeze_thaw.settle_max_steps before KE < settle_ke (cycles {shown}; static = 0 "
                   "in cycles.csv); raise settle_max_steps or settle_ke")
    return out


def exit_status(status: dict, strict: bool = False) -> int:
    """0 for a finished run; :data:`STRICT_EXIT` when ``strict`` and a
    settle was capped (``status`` from :func:`settle_status`/:func:`run_status`)."""
    return STRICT_EXIT if strict and status.get("capped_cycles") else 0


def run_status(run_dir) -> dict:
    """The status of a freeze–thaw RUN folder from its ``manifest.json``.

    Returns
    -------
    dict
        ``complete`` (bool), ``cycles_done``, ``cycles_planned``,
        ``capped_cycles`` and ``collapsed_cycles`` (lists of cycle numbers).
    """
    path = Path(run_dir) / "manifest.json"
    try:
        man = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: not found; {run_dir} is not a freeze-thaw run (or it has not "
                         "finished its initial pile)") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    return {"complete": bool(man.get("complete", False)), "cycles_done": man.get("cycles_done"),
            "cycles_planned": man.get("cycles_planned"),
            "capped_cycles": list(man.get("capped_cycles", [])),
            "collapsed_cycles": list(man.get("collapsed_cycles", []))}
