"""Figures of an ensemble folder.

- :func:`plot_bands`: per scene, the ensemble mean of a column against the
  cycle with its 95 % interval as a band, and every realisation as a thin line.
- :func:`plot_map`: per scene, the pairs (η_n, η_{n+1}), the fitted linear map
  F(η) against the diagonal, and its fixed point η* with its interval.
- :func:`plot_study`: a study over settings, one panel per start (every setting's
  mean and band) and η∞ against the knob's value.
- :func:`plot_increment`: the same pairs as the one-cycle change
  η_{n+1} − η_n against η_n, where the map's line crosses zero at η*: the
  departures from the diagonal, too small to see on the map, read directly.

Both take the tables of the folder (``realisations.csv``, ``ensemble.csv``,
``summary.json``) and return the Axes; :func:`write_figures` writes them
to ``DIR/figures/`` as PNG and PDF.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ftlab.provenance import atomic_write_bytes


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6.0, 4.0))
    return ax


def plot_bands(real: pd.DataFrame, ens: pd.DataFrame, col: str = "eta_bulk", ax=None):
    """Mean ± 95 % band per scene and thin per-realisation lines. Returns the Axes."""
    ax = _axes(ax)
    for k, (scene, e) in enumerate(ens.groupby("scene", sort=False)):
        colour = f"C{k % 10}"
        for _, r in real[real["scene"] == scene].groupby("realisation"):
            ax.plot(r["cycle"], r[col], color=colour, lw=0.5, alpha=0.35)
        ax.fill_between(e["cycle"], e[f"{col}_lo"], e[f"{col}_hi"], color=colour, alpha=0.25, lw=0)
        n = int(e["n"].iloc[0]) if len(e) else 0
        ax.plot(e["cycle"], e[f"{col}_mean"], color=colour, lw=2, label=f"{scene} (mean of {n}, 95 % band)")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("cycle n")
    ax.set_ylabel(col.replace("_", " "))
    ax.legend(fontsize="small")
    return ax


def plot_map(real: pd.DataFrame, summary: dict, col: str = "eta_bulk", ax=None):
    """η_{n+1} against η_n per scene, the fitted linear map and its fixed point. Returns the Axes."""
    ax = _axes(ax)
    lo, hi = np.inf, -np.inf
    for k, (scene, t) in enumerate(real.groupby("scene", sort=False)):
        colour = f"C{k % 10}"
        x, y = _pairs(t, col)
        ax.plot(x, y, "o", ms=2.5, color=colour, alpha=0.5)
        lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
        s = summary.get("scenes", {}).get(scene, {})
        m, fp = s.get("map"), s.get("eta_inf_map", {})
        if m and "value" in fp:
            xs = np.linspace(min(x.min(), fp["value"]), max(x.max(), fp["value"]), 50)
            ax.plot(xs, m["a"] + m["b"] * xs, color=colour, lw=1.5,
                    label=f"{scene}: F(η) = {m['a']:.4f} + {m['b']:.3f} η")
            ax.errorbar([fp["value"]], [fp["value"]], xerr=[[fp["value"] - fp["lo"]], [fp["hi"] - fp["value"]]],
                        fmt="s", color=colour, ms=6, capsize=3,
                        label=f"η* = {fp['value']:.4f} [{fp['lo']:.4f}, {fp['hi']:.4f}]")
            lo, hi = min(lo, fp["lo"]), max(hi, fp["hi"])
    pad = 0.05 * (hi - lo if hi > lo else 1e-3)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=0.8, label="diagonal")
    ax.set_xlabel(f"{col.replace('_', ' ')} at cycle n")
    ax.set_ylabel(f"{col.replace('_', ' ')} at cycle n + 1")
    ax.legend(fontsize="x-small")
    return ax


def _pairs(t, col):
    x, y = [], []
    for _, r in t.sort_values("cycle").groupby("realisation"):
        v = r[col].to_numpy(float)
        x.append(v[:-1])
        y.append(v[1:])
    return np.concatenate(x), np.concatenate(y)


def plot_increment(real: pd.DataFrame, summary: dict, col: str = "eta_bulk", ax=None):
    """η_{n+1} − η_n against η_n per scene, the map's line a + (b − 1) η and η* (where it is 0) with its
    interval. Returns the Axes."""
    ax = _axes(ax)
    for k, (scene, t) in enumerate(real.groupby("scene", sort=False)):
        colour = f"C{k % 10}"
        x, y = _pairs(t, col)
        ax.plot(x, y - x, "o", ms=2.5, color=colour, alpha=0.5)
        s = summary.get("scenes", {}).get(scene, {})
        m, fp = s.get("map"), s.get("eta_inf_map", {})
        if m and "value" in fp:
            xs = np.linspace(min(x.min(), fp["value"]), max(x.max(), fp["value"]), 50)
            ax.plot(xs, m["a"] + (m["b"] - 1.0) * xs, color=colour, lw=1.5, label=f"{scene}: map")
            ax.errorbar([fp["value"]], [0.0], xerr=[[fp["value"] - fp["lo"]], [fp["hi"] - fp["value"]]],
                        fmt="s", color=colour, ms=6, capsize=3, label=f"η* = {fp['value']:.4f}")
    ax.axhline(0.0, color="k", ls="--", lw=0.8)
    ax.set_xlabel(f"{col.replace('_', ' ')} at cycle n")
    ax.set_ylabel("change over cycle n + 1")
    if ax.get_legend_handles_labels()[0]:  # no map fitted (too few pairs): no legend
        ax.legend(fontsize="x-small")
    return ax


def plot_study(table: pd.DataFrame, summary: dict, col: str = "eta_bulk", reference: dict | None = None):
    """A study over settings (``ftlab.ensemble.study``) in one figure: one panel per start with every
    setting's mean of `col` against the cycle and its 95 % band (over the realisations every setting
    has), and a last panel of η∞ (Mehta of the mean, and the map's fixed point, with their intervals)
    against the knob's value for the settings that have one (the others at the right, by label).
    ``reference``: {start: η∞} to compare with (e.g. the paper's), a dashed line in the start's panel and
    in the η∞ panel. Returns the Figure."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from ftlab.ensemble import stats as S

    starts = list(dict.fromkeys(table["start"]))
    settings = list(dict.fromkeys(table["setting"]))
    colours = {lab: f"C{k % 10}" for k, lab in enumerate(settings)}
    fig, axes = plt.subplots(1, len(starts) + 1, figsize=(4.6 * (len(starts) + 1), 4.2))
    for ax, st in zip(axes, starts):
        for lab in settings:
            t = table[(table["start"] == st) & (table["setting"] == lab)]
            if not len(t):
                continue
            m = t.pivot_table(index="realisation", columns="cycle", values=col).sort_index(axis=1)
            e = m.to_numpy(float)
            cyc = m.columns.to_numpy()
            if len(e) >= 2:
                c = S.cycle_stats(e)
                ax.fill_between(cyc, c["lo"], c["hi"], color=colours[lab], alpha=0.2, lw=0)
            ax.plot(cyc, e.mean(0), color=colours[lab], lw=1.8, label=f"{lab} ({len(e)})")
        if reference and st in reference:
            ax.axhline(reference[st], color="0.3", ls="--", lw=1, label=f"reference η∞ {reference[st]:g}")
        ax.set_title(st, fontsize="medium")
        ax.set_xlabel("cycle n")
        ax.set_ylabel(f"{col.replace('_', ' ')} (mean, 95 % band)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(fontsize="x-small")
    ax = axes[-1]
    rows = summary.get("rows", [])
    # each setting's knob value (summary["settings"]), None/NaN for one off the line (e.g. "wet")
    value = {lab: summary["settings"][lab].get("value") for lab in settings}
    on_line = {lab: float(v) for lab, v in value.items() if v is not None and np.isfinite(v)}
    finite = sorted(set(on_line.values()))
    span = (finite[-1] - finite[0]) if len(finite) >= 2 else 1.0
    off_line = [lab for lab in settings if lab not in on_line]
    xpos = dict(on_line)
    xpos.update({lab: (finite[-1] if finite else 0.0) + span * 0.25 * (k + 1) for k, lab in enumerate(off_line)})
    start_colours = ("k", "tab:red", "tab:purple", "tab:brown")  # not the settings' colours of the other panels
    for j, st in enumerate(starts):
        if reference and st in reference:
            ax.axhline(reference[st], color=start_colours[j % 4], ls="--", lw=1, label=f"{st}: reference")
        for est, mk, dx in (("eta_inf_mehta", "o", -0.012), ("eta_inf_map", "s", 0.012)):
            xs, ys, lo, hi = [], [], [], []
            for r in rows:
                if r["start"] != st or not np.isfinite(r.get(est, np.nan)):
                    continue
                xs.append(xpos[r["setting"]] + dx * span)
                ys.append(r[est])
                lo.append(r[est] - r[est + "_lo"])
                hi.append(r[est + "_hi"] - r[est])
            if xs:
                ax.errorbar(xs, ys, yerr=[lo, hi], fmt=mk, color=start_colours[j % 4], ms=4, capsize=2, lw=1,
                            mfc="none" if est == "eta_inf_map" else start_colours[j % 4],
                            label=f"{st}: η∞ {'Mehta' if est == 'eta_inf_mehta' else 'map'}")
    if off_line:
        ticks = finite + [xpos[lab] for lab in off_line]
        ax.set_xticks(ticks, [f"{v:g}" for v in finite] + off_line, fontsize="x-small")
    ax.set_xlabel("setting value")
    ax.set_ylabel("η∞ (95 % interval)")
    ax.legend(fontsize="x-small")
    fig.suptitle(f"{summary.get('cycles', '?')} cycles; the realisations every setting has", fontsize="medium")
    fig.tight_layout()
    return fig


def write_study_figure(table: pd.DataFrame, summary: dict, out, reference: dict | None = None) -> Path:
    """``OUT/study.png`` of :func:`plot_study`."""
    import io

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = plot_study(table, summary, reference=reference)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    path = Path(out) / "study.png"
    atomic_write_bytes(path, buf.getvalue())
    return path


def _save(fig, path: Path):
    import io

    for ext in ("png", "pdf"):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=150, bbox_inches="tight")
        atomic_write_bytes(path.with_suffix("." + ext), buf.getvalue())


def write_figures(out) -> list[Path]:
    """Write DIR/figures/eta_bulk.{png,pdf}, sigma_v.{png,pdf} and map.{png,pdf}."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out)
    real = pd.read_csv(out / "realisations.csv")
    ens = pd.read_csv(out / "ensemble.csv")
    summary = json.loads((out / "summary.json").read_text())
    written = []
    if not len(real):
        return written
    for col in ("eta_bulk", "sigma_v"):
        if f"{col}_mean" in ens and ens[f"{col}_mean"].notna().any():
            fig, ax = plt.subplots(figsize=(6.0, 4.0))
            plot_bands(real, ens, col, ax=ax)
            _save(fig, out / "figures" / col)
            plt.close(fig)
            written.append(out / "figures" / f"{col}.png")
    if real["cycle"].nunique() >= 2:
        fig, ax = plt.subplots(1, 2, figsize=(10.0, 4.6))
        plot_map(real, summary, ax=ax[0])
        plot_increment(real, summary, ax=ax[1])
        fig.tight_layout()
        _save(fig, out / "figures" / "map")
        plt.close(fig)
        written.append(out / "figures" / "map.png")
    return written
