"""The paper's Voronoi figures: the standardised volume PDF (Fig. 5) and the
sigma_v–eta diagram (Fig. 6). Both return the matplotlib Axes."""
from __future__ import annotations

import numpy as np

from ftlab.errors import InputError
from ftlab.structure.stats import DODECAHEDRON_D3, gamma_pdf_std, standardized


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt
        _, ax = plt.subplots(figsize=(5, 3.8))
    return ax


def plot_pdf(data, labels=None, ax=None, *, bins=None, k=None, v_min=None, log=True, colors=None):
    """PDF of (V - mu_v)/sigma_v with the k-Gamma curve (the paper's Fig. 5).

    Parameters
    ----------
    data : list of DataFrames from ``voronoi_cells`` (their bulk cells are used)
        or of arrays of volumes (all used); a single one is accepted too.
    labels : list of str, optional
    k : float, optional
        Shape of the drawn Gamma curve; default: the mean of the data sets' k
        (from ``bulk_summary`` with ``v_min``; for bare arrays V_min = 0).
    log : bool
        Logarithmic PDF axis, as the paper's figure.
    colors : list of colours, optional
        One per data set (default: matplotlib's cycle).
    """
    import pandas as pd
    from ftlab.structure.stats import bulk_summary
    if isinstance(data, (pd.DataFrame, np.ndarray)):
        data = [data]
    if labels is not None and len(labels) != len(data):
        raise InputError(f"plot_pdf: {len(labels)} labels for {len(data)} data sets")
    ax = _axes(ax)
    ks = []
    markers = "osD^v<>p*h"
    for n, d in enumerate(data):
        x = standardized(d)
        if isinstance(d, pd.DataFrame):
            ks.append(bulk_summary(d, v_min=v_min)["k"])
        else:
            V = np.asarray(d, float)
            vm = 0.0 if v_min is None else float(v_min)
            ks.append((V.mean() - vm) ** 2 / V.var(ddof=1))
        b = bins if bins is not None else max(8, min(40, int(np.sqrt(x.size))))
        h, edges = np.histogram(x, bins=b, density=True)
        c = 0.5 * (edges[1:] + edges[:-1])
        keep = h > 0
        ax.plot(c[keep], h[keep], markers[n % len(markers)], mfc="none", ms=5,
                label=None if labels is None else labels[n], **({} if colors is None else {"color": colors[n]}))
    kk = float(np.mean([q for q in ks if q is not None])) if k is None else float(k)
    xs = np.linspace(-np.sqrt(kk) + 1e-9, 5, 400)
    ax.plot(xs, gamma_pdf_std(xs, kk), "k-", lw=1.2, label=f"k-Gamma, k = {kk:.1f}")
    if log:
        ax.set_yscale("log")
        ax.set_ylim(1e-4, 1)
    ax.set_xlim(-3, 5)
    ax.set_xlabel(r"$(V-\mu_v)/\sigma_v$ (–)")
    ax.set_ylabel("PDF (–)")
    ax.legend(fontsize=8, frameon=False)
    return ax


def aste_guide(eta, k=12.0, grain_diameter=1.0, v_min=None):
    """The guide drawn in the sigma_v–eta diagram.

    sigma_v(eta) = (V_grain/eta - V_min) / sqrt(k): the curve of constant
    Aste–Di Matteo k (k = (mu_v - V_min)^2/sigma_v^2 with mu_v = V_grain/eta),
    V_grain = pi d^3/6, V_min = 0.6938 d^3 (regular dodecahedron). Aste & Di
    Matteo found k ~ 12 across loose to dense packings; sigma_v then falls
    from RLP to RCP as the master curve does. This is a derived guide, not a
    digitisation of their data: the shallow minimum near eta = 0.60 that they
    report is not in it.
    """
    eta = np.asarray(eta, float)
    d3 = grain_diameter**3
    vg = np.pi / 6 * d3
    vm = DODECAHEDRON_D3 * d3 if v_min is None else float(v_min)
    return (vg / eta - vm) / np.sqrt(k)


def plot_sigma_eta(series, ax=None, *, grain_diameter=1.0, guide_k=(10.0, 14.0, 18.0), eta_range=(0.55, 0.65),
                   unit="d³", arrows=False, colors=None):
    """sigma_v against eta, several runs or cycles on one plot (the paper's Fig. 6).

    Parameters
    ----------
    series : list of (eta array, sigma_v array, label)
        sigma_v in the unit ``unit``.
    grain_diameter : float
        d in the length unit of ``unit`` (1 when sigma_v is in d^3), for the guide curves.
    guide_k : tuple of float
        k values of the dashed guide curves (``aste_guide``); () for none.
    unit : str
        The unit of sigma_v, written on the axis: "d³" (default, sigma_v / d^3)
        or e.g. "m³".
    arrows : bool
        Arrows from each point to the next (a run's cycles in order).
    colors : list of colours, optional
        One per series.
    """
    ax = _axes(ax)
    for n, s in enumerate(series):
        if len(s) != 3:
            raise InputError("plot_sigma_eta: each series is (eta, sigma_v, label)")
        eta, sig, lab = s
        eta = np.atleast_1d(np.asarray(eta, float))
        sig = np.atleast_1d(np.asarray(sig, float))
        if eta.shape != sig.shape:
            raise InputError(f"plot_sigma_eta: series {lab!r}: eta {eta.shape} and sigma_v {sig.shape} differ")
        kw = {} if colors is None else {"color": colors[n]}
        line, = ax.plot(eta, sig, "o" if arrows else "o-", ms=4, lw=0.8, mfc="none", label=lab, **kw)
        ax.plot(eta[:1], sig[:1], "o", ms=6, color=line.get_color())  # the start, filled
        if arrows:
            for i in range(eta.size - 1):
                ax.annotate("", xy=(eta[i + 1], sig[i + 1]), xytext=(eta[i], sig[i]),
                            arrowprops=dict(arrowstyle="->", color=line.get_color(), lw=0.8, shrinkA=2, shrinkB=2))
    e = np.linspace(eta_range[0], eta_range[1], 200)
    for k in guide_k:
        ax.plot(e, aste_guide(e, k, grain_diameter), "k--", lw=0.7, alpha=0.6)
        ax.annotate(f"k={k:g}", (e[0], aste_guide(e[0], k, grain_diameter)), fontsize=7, alpha=0.7)
    ax.set_xlabel(r"$\eta = V_{grain}/\mu_v$ (–)")
    ax.set_ylabel(rf"$\sigma_v$ ({unit})")
    ax.legend(fontsize=8, frameon=False)
    return ax


def plot_homogeneity(disp, rad, path):
    """`ftlab homogeneity`'s figure: the mean vertical and horizontal displacement per cycle against depth,
    core solid and ring dashed, one line per run coloured by its group; and the radial solid-fraction
    profiles at the first cycle (light) and the last (dark). ``disp``/``rad``: the rows of
    displacement.csv / radial.csv (with ``run`` and ``group``: an ensemble's scene, or the run itself). Writes ``path`` and returns the figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    groups_ = list(dict.fromkeys(r["group"] for r in disp))
    colour = {s: plt.get_cmap("tab10")(k % 10) for k, s in enumerate(groups_)}
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2))
    groups = {}
    for r in disp:
        groups.setdefault((r["run"], r["group"], r["region"]), {}).setdefault(r["depth_d"], []).append(r)
    seen = set()
    for (run, group, reg), bins in groups.items():
        depth = sorted(bins)
        dz = [np.average([q["dz_mean_d"] for q in bins[k]], weights=[q["n"] for q in bins[k]]) for k in depth]
        dxy = [np.mean([q["dxy_mean_d"] for q in bins[k]]) for k in depth]
        kw = dict(color=colour[group], ls="-" if reg == "core" else "--", lw=1.0,
                  label=f"{group} {reg}" if (group, reg) not in seen else None)
        seen.add((group, reg))
        ax[0].plot(dz, depth, **kw)
        ax[1].plot(dxy, depth, **kw)
    for a, xl in ((ax[0], "mean vertical displacement per cycle (d)"),
                  (ax[1], "mean horizontal displacement per cycle (d)")):
        a.invert_yaxis()
        a.set_xlabel(xl)
        a.set_ylabel("depth below the pile top (d)")
    ax[0].axvline(0, color="0.6", lw=0.8)
    ax[0].legend(fontsize=7, title="core r < R/2, ring r > R/2", title_fontsize=7)
    prof = {}
    for r in rad:
        prof.setdefault((r["run"], r["group"]), {}).setdefault(r["cycle"], []).append(r)
    seen = set()
    for (run, group), cyc in prof.items():
        last = max(cyc)
        for c, rows in sorted(cyc.items()):
            end = c == last
            ax[2].plot([q["wall_dist_d"] for q in rows], [q["phi"] for q in rows], color=colour[group],
                       alpha=1.0 if end else 0.35, lw=1.0,
                       label=f"{group}, {'last cycle' if end else 'cycle 0'}" if (group, end) not in seen else None)
            seen.add((group, end))
    ax[2].set_xlabel("distance from the tube wall (d)")
    ax[2].set_ylabel("solid fraction in the shell")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return fig
