"""Summarise a speed-accuracy sweep: CPU time against the error in eta.

    python benchmarks/speed_accuracy/summarize.py SWEEP_OUT [SWEEP_OUT ...] [--ref KEY=VALUE ...] [--plot FILE]

Groups the runs of ``SWEEP_OUT/results.csv`` by their overridden keys (the
seed aside) and prints, per setting: runs, CPU seconds of the cycles per run (median; wall seconds for runs that did not record them),
eta_bulk at cycle 0 and at the last cycle (mean and seed-to-seed standard
deviation), the change over the run, and its difference from the reference
setting (``--ref``; default the smallest time step).

Differences are *paired* by seed whenever the reference ran the same seeds:
every seed pours the same pile for every setting that does not change the
pour, so the pile-to-pile scatter cancels and a bias can be told from the
remaining (dynamical) scatter: ``diff ± s.e.`` is the mean over seeds of
(setting - reference) and its standard error.  With the per-cycle table
(``SWEEP_OUT/cycles.csv``) the seed-averaged eta_bulk(n) of each setting is
also fitted with the Mehta law (``ftlab.fit``): eta_inf and tau with their
standard errors.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd


def _parse_ref(items):
    ref = {}
    for it in items or []:
        if "=" not in it:
            raise SystemExit(f"--ref {it!r}: expected KEY=VALUE")
        k, v = it.split("=", 1)
        ref[k] = float(v)
    return ref


def _setting_keys(res):
    """The swept keys, less text keys that only follow the seed (a per-seed pile)."""
    keys = [c for c in res.columns if "." in c and c != "seed" and res[c].nunique(dropna=False) > 1]
    if "seed" in res:
        keys = [c for c in keys if not (not pd.api.types.is_numeric_dtype(res[c])
                                        and res.groupby("seed")[c].nunique(dropna=False).max() == 1)]
    return keys


def _label(row, keys):
    """The setting's name: its swept keys, less the step counts scaled with dt."""
    main = [k for k in keys if not k.endswith(("_steps", "_chunk"))] or keys
    return ", ".join(f"{k.split('.')[-1].removesuffix('_steps')}={row[k]:g}" for k in main if pd.notna(row[k]))


def _seed_mean_fit(cyc: pd.DataFrame, runs) -> dict:
    """Mehta fit of the seed-averaged eta_bulk(n) of these runs."""
    from ftlab.fit import fit_law

    c = cyc[cyc["run"].isin(runs)]
    if c.empty or "eta_bulk" not in c:
        return {}
    m = c.groupby("cycle")["eta_bulk"].agg(["mean", "std", "count"]).reset_index()
    if len(m) < 5:
        return {}
    sig = (m["std"] / np.sqrt(m["count"])).to_numpy(float)
    sig = sig if np.isfinite(sig).all() and (sig > 0).all() else None
    try:
        rep = fit_law(m["cycle"].to_numpy(float), m["mean"].to_numpy(float), sigma=sig, law="mehta")
    except Exception as exc:  # a fit that fails is reported, not fatal
        return {"fit": f"failed: {exc}".splitlines()[0]}
    d = rep.to_dict()
    out = {"identifiable": bool(d.get("identifiable"))}
    for name in ("eta_inf", "tau"):
        p = d["params"].get(name) or {}
        out[name] = p.get("value")
        out[name + "_se"] = p.get("stderr")
    return out


def summarize(out, ref: dict | None = None) -> pd.DataFrame:
    """``out``: one sweep folder or several (their runs are pooled: a key one
    sweep did not override is blank there, i.e. its base scene's value)."""
    outs = [Path(out)] if isinstance(out, (str, Path)) else [Path(o) for o in out]
    res = pd.concat([pd.read_csv(o / "results.csv") for o in outs], ignore_index=True)
    res = res[res["status"] == "done"].copy()
    cyc = [pd.read_csv(o / "cycles.csv") for o in outs if (o / "cycles.csv").exists()]
    cyc = pd.concat(cyc, ignore_index=True) if cyc else pd.DataFrame()
    keys = _setting_keys(res)
    res["d_eta"] = res["eta_bulk_final"] - res["eta_bulk_0"]
    # the cost: CPU seconds of the cycles where the runs recorded them (a busy
    # machine does not inflate those), else the run's wall seconds
    use_cpu = "cpu_s" in res and res["cpu_s"].notna().all()
    res["cost_s"] = res["cpu_s"] if use_cpu else res["wall_s"]
    if not ref:
        ref = {"time.dt_fraction": res["time.dt_fraction"].min()} if "time.dt_fraction" in res else {}
    is_ref = np.ones(len(res), bool)
    for k, v in ref.items():
        if k not in res:
            raise SystemExit(f"--ref {k}: not a swept key (swept: {', '.join(keys)})")
        is_ref &= np.isclose(res[k].astype(float), float(v))
    # the reference is the first setting matching --ref
    groups = list(res.groupby(keys, dropna=False)) if keys else [((), res)]
    ref_runs = None
    for vals, g in groups:
        if is_ref[res.index.get_indexer(g.index)].all():
            ref_runs = g
            break
    if ref_runs is None:
        raise SystemExit(f"no setting matches the reference {ref}")
    rows = []
    for vals, g in groups:
        vals = vals if isinstance(vals, tuple) else (vals,)
        row = dict(zip(keys, vals))
        row["runs"] = len(g)
        row["cost_s"] = float(np.median(g["cost_s"]))
        row["is_ref"] = g.index.equals(ref_runs.index)
        for col in ("eta_bulk_0", "eta_bulk_final", "d_eta"):
            row[col] = float(g[col].mean())
            row[col + "_sd"] = float(g[col].std(ddof=1)) if len(g) > 1 else math.nan
        pair = g.merge(ref_runs[["seed", "eta_bulk_final", "d_eta", "eta_bulk_0"]], on="seed",
                       suffixes=("", "_ref"))
        same_pile = len(pair) and np.allclose(pair["eta_bulk_0"], pair["eta_bulk_0_ref"], atol=1e-12)
        row["paired"] = bool(len(pair) >= 2 and same_pile)
        for col in ("eta_bulk_final", "d_eta"):
            if row["paired"]:
                dd = pair[col] - pair[col + "_ref"]
                row[col + "_minus_ref"] = float(dd.mean())
                row[col + "_minus_ref_se"] = float(dd.std(ddof=1) / np.sqrt(len(dd)))
            else:
                r_sd = float(ref_runs[col].std(ddof=1))
                row[col + "_minus_ref"] = row[col] - float(ref_runs[col].mean())
                row[col + "_minus_ref_se"] = float(np.sqrt(row[col + "_sd"] ** 2 / len(g)
                                                           + r_sd ** 2 / len(ref_runs)))
        if not cyc.empty:
            row.update({f"fit_{k}": v for k, v in _seed_mean_fit(cyc, set(g["run"])).items()})
        rows.append(row)
    t = pd.DataFrame(rows)
    t["cost_vs_ref"] = t["cost_s"] / float(t.loc[t["is_ref"], "cost_s"].iloc[0])
    t.attrs["keys"] = keys
    t.attrs["cost"] = "CPU s/run" if use_cpu else "wall s/run"
    return t


def _pm(v, e, fmt=".4f"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if e is None or (isinstance(e, float) and math.isnan(e)):
        return f"{v:{fmt}}"
    return f"{v:{fmt}} ± {e:{fmt.lstrip('+')}}"


def markdown(t: pd.DataFrame) -> str:
    """The table for docs/speed_accuracy.md."""
    keys = t.attrs.get("keys") or [c for c in t.columns if "." in c]
    fits = "fit_eta_inf" in t
    head = ["setting", "runs", t.attrs.get("cost", "wall s/run"), "cost vs ref", "η0", "η last", "η last − ref",
            "change − ref"] + (["η∞ (seed mean)", "τ (seed mean)"] if fits else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in t.iterrows():
        lab = _label(r, keys) + (" (ref)" if r["is_ref"] else "")
        p = "" if r["paired"] else " (unpaired)"
        cells = [lab, f"{int(r['runs'])}", f"{r['cost_s']:.0f}", f"{r['cost_vs_ref']:.2f}",
                 _pm(r["eta_bulk_0"], r["eta_bulk_0_sd"]), _pm(r["eta_bulk_final"], r["eta_bulk_final_sd"]),
                 _pm(r["eta_bulk_final_minus_ref"], r["eta_bulk_final_minus_ref_se"], "+.4f") + p,
                 _pm(r["d_eta_minus_ref"], r["d_eta_minus_ref_se"], "+.4f") + p]
        if fits:
            cells += [_pm(r.get("fit_eta_inf"), r.get("fit_eta_inf_se")),
                      _pm(r.get("fit_tau"), r.get("fit_tau_se"), ".2f")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(t: pd.DataFrame, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = t.attrs.get("keys") or []
    ref = t[t["is_ref"]].iloc[0]

    def short(row):
        """Only what differs from the reference."""
        if row["is_ref"]:
            return "reference: " + _label(row, keys)
        diff = [k for k in keys if not (pd.isna(row[k]) and pd.isna(ref[k])) and row[k] != ref[k]]
        return _label(row, diff or keys)

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.errorbar(t["cost_s"], t["eta_bulk_final_minus_ref"], yerr=t["eta_bulk_final_minus_ref_se"],
                fmt="o", capsize=3)
    for _, row in t.iterrows():
        ax.annotate(short(row), (row["cost_s"], row["eta_bulk_final_minus_ref"]), fontsize=7,
                    xytext=(5, -3), textcoords="offset points")
    lo, hi = float(t["cost_s"].min()), float(t["cost_s"].max())
    ax.set_xlim(lo - 0.05 * (hi - lo + 1), hi + 0.45 * (hi - lo + 1))
    ax.set_xlabel(("CPU" if t.attrs.get("cost", "").startswith("CPU") else "wall")
                  + " seconds per run (1 core)")
    ax.set_ylabel("η_bulk after the last cycle − reference (±1 s.e.)")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, nargs="+", help="sweep folder(s); several are pooled")
    ap.add_argument("--ref", action="append", metavar="KEY=VALUE",
                    help="the reference setting (repeat for several keys)")
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--title", default="cost against accuracy")
    a = ap.parse_args()
    t = summarize(a.out, _parse_ref(a.ref))
    print(markdown(t))
    if a.plot:
        plot(t, a.plot, a.title)
    (a.out[0] / "summary.json").write_text(json.dumps(t.to_dict(orient="records"), indent=1, default=float))


if __name__ == "__main__":
    main()
