"""The calibration's figures: the posterior (`posterior.png`) and the posterior predictive
(`predictive.png`), each drawn as a `matplotlib.figure.Figure` (no pyplot) and written in
the formats of a `plotting.FigureOptions`."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...output.plotting import _figure, _save
from ..montecarlo.observed import PHASES
from ...observation.stats import wilson_interval
from .spec import Calibration, prior_bounds, scipy_rv

DPI = 120


def _weighted_kde(x: np.ndarray, w: np.ndarray, grid: np.ndarray) -> np.ndarray | None:
    from scipy.stats import gaussian_kde

    if len(np.unique(x)) < 2:
        return None
    return gaussian_kde(x, weights=w)(grid)


def _density_contours(ax, x, y, w, xr, yr) -> None:
    """The weighted 2-D density's contours holding 50% and 90% of the mass."""
    from scipy.stats import gaussian_kde

    if len(np.unique(x)) < 3 or len(np.unique(y)) < 3:
        return
    try:
        kde = gaussian_kde(np.vstack([x, y]), weights=w)
    except np.linalg.LinAlgError:          # particles on a line: no 2-D density
        return
    gx, gy = np.meshgrid(np.linspace(*xr, 80), np.linspace(*yr, 80))
    z = kde(np.vstack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    flat = np.sort(z.ravel())[::-1]
    mass = np.cumsum(flat) / flat.sum()
    levels = sorted({float(flat[min(np.searchsorted(mass, q), len(flat) - 1)]) for q in (0.9, 0.5)})
    if len(levels) == 2 and levels[0] < levels[1]:
        ax.contour(gx, gy, z, levels=levels, colors="tab:blue", linewidths=(0.8, 1.2))


def posterior_figure(cal: Calibration, table, summary: dict):
    """Marginals on the diagonal (weighted histogram and density, the prior dashed, the
    90% interval shaded, the true value if known in red) and, below it, each pair's
    weighted particles with the contours of their density holding 50% and 90% of it."""
    keys = list(cal.priors)
    d = len(keys)
    fig = _figure(2.6 * d + 0.6, 2.4 * d + 0.6, layout="constrained")
    axes = np.atleast_2d(fig.subplots(d, d, squeeze=False))
    w = table["weight"].to_numpy(float)
    for i, ki in enumerate(keys):
        lo_i, hi_i = prior_bounds(cal.priors[ki])
        xi = table[ki].to_numpy(float)
        for j, kj in enumerate(keys):
            ax = axes[i, j]
            if j > i:
                ax.set_visible(False)
                continue
            if i == j:
                grid = np.linspace(lo_i, hi_i, 200)
                ax.hist(xi, bins=20, range=(xi.min(), xi.max()) if np.ptp(xi) > 0 else None,
                        weights=w, density=True, color="tab:blue", alpha=0.35)
                dens = _weighted_kde(xi, w, grid)
                if dens is not None:
                    ax.plot(grid, dens, color="tab:blue", lw=1.2, label="posterior")
                ax.plot(grid, scipy_rv(cal.priors[ki]).pdf(grid), "k--", lw=0.9, label="prior")
                p = summary["parameters"][ki]
                ax.axvspan(*p["ci90"], color="tab:blue", alpha=0.1, lw=0, label="90% interval")
                if "truth" in p:
                    ax.axvline(p["truth"], color="tab:red", lw=1.2, label="true value")
                ax.set_yticks([])
                ax.set_title(f"{ki}\nmedian {p['median']:.3g}, 90% [{p['ci90'][0]:.3g}, "
                             f"{p['ci90'][1]:.3g}]", fontsize=8)
                if i == 0:
                    ax.legend(fontsize=6, frameon=False, loc="upper right")
            else:
                lo_j, hi_j = prior_bounds(cal.priors[kj])
                xj = table[kj].to_numpy(float)
                ax.scatter(xj, xi, s=6 + 60 * w / w.max(), alpha=0.4, color="tab:blue", lw=0)
                _density_contours(ax, xj, xi, w, (lo_j, hi_j), (lo_i, hi_i))
                tj, ti = (summary["parameters"][k].get("truth") for k in (kj, ki))
                if tj is not None and ti is not None:
                    ax.plot(tj, ti, "x", color="tab:red", ms=8, mew=2)
                ax.set_xlim(lo_j, hi_j)
                ax.set_ylim(lo_i, hi_i)
                ax.set_ylabel(ki, fontsize=7)
            ax.set_xlim(*prior_bounds(cal.priors[kj]))
            ax.tick_params(labelsize=7)
            if i == d - 1:
                ax.set_xlabel(kj, fontsize=8)
    fig.suptitle(f"{cal.name}: posterior ({summary['status']})\n{len(summary['populations'])} "
                 f"populations of {cal.population} particles, {cal.transits_per_particle} "
                 "transits per group and particle", fontsize=9)
    return fig


def predictive_figure(cal: Calibration, summary: dict, predictive, observed_table):
    """Posterior predictive against the observations.  With observed transits: P(phase 3)
    per group (observed with its 95% Wilson interval; each posterior draw's simulated
    value as a box) and each phase's durations (observed and simulated boxes).  With
    aggregates: each statistic's observed value +- 2 se against the draws' values."""
    groups = [g.name for g in cal.groups]
    ok = predictive[predictive["status"] == "completed"]
    if observed_table is None:
        stats = summary["predictive"]["statistics"]
        names = list(stats)
        fig = _figure(7.5, 1.4 + 0.45 * len(names), layout="constrained")
        ax = fig.subplots()
        per_draw = {k: [] for k in names}
        for _, rows in ok.groupby("draw"):
            from . import statistics as st

            values = cal.summarise(st.table(rows.to_dict("records")))
            for k in names:
                per_draw[k].append(values.get(k, np.nan))
        y = np.arange(len(names))
        ax.boxplot([np.asarray(per_draw[k])[np.isfinite(per_draw[k])] for k in names],
                   positions=y, orientation="horizontal", widths=0.5, manage_ticks=False)
        se = cal.standard_errors or {}
        ax.errorbar([stats[k]["observed"] for k in names], y,
                    xerr=[2 * se.get(k, 0) for k in names], fmt="o", color="tab:red",
                    capsize=3, label="observed +- 2 se")
        ax.set_yticks(y, names, fontsize=8)
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.set_xlabel("statistic value (P(phase 3): probability; durations: min)", fontsize=8)
        ax.legend(fontsize=8, frameon=False, loc="lower right")
        fig.suptitle(f"{cal.name}: posterior predictive ({summary['predictive']['draws']} draws "
                     f"of {cal.transits_per_particle} transits per group)", fontsize=9)
        return fig
    fig = _figure(14, 1.8 + 0.7 * len(groups), layout="constrained")
    axes = fig.subplots(1, 5, sharey=True)
    y = np.arange(len(groups))
    ax = axes[0]
    draws_p = [ok[ok["group"] == g].groupby("draw")["phase3"].mean().to_numpy(float)
               for g in groups]
    ax.boxplot(draws_p, positions=y + 0.18, orientation="horizontal", widths=0.3,
               manage_ticks=False, boxprops={"color": "tab:blue"})
    for k, g in enumerate(groups):
        for rows, offset, colour in ((observed_table[observed_table["group"] == g], -0.18,
                                      "tab:red"), (ok[ok["group"] == g], 0.18, "tab:blue")):
            n, hits = len(rows), int(rows["phase3"].sum())
            if n:
                lo, hi = wilson_interval(hits, n)
                ax.errorbar([hits / n], [k + offset], xerr=[[hits / n - lo], [hi - hits / n]],
                            fmt="s", color=colour, capsize=3, zorder=3)
    ax.set_xlim(0, 1)
    ax.set_xlabel("P(phase 3)", fontsize=8)
    ax.set_title("P(phase 3), 95% Wilson: observed (red), all\nsimulated (blue; box: per draw)",
                 fontsize=8)
    ax.set_yticks(y, groups, fontsize=8)
    ax.set_ylim(len(groups) - 0.5, -0.5)
    for ax, ph in zip(axes[1:], PHASES):
        col = f"phase{ph}_min"
        sim = [ok[(ok["group"] == g)][col].dropna().to_numpy(float) for g in groups]
        obs = [observed_table[observed_table["group"] == g][col].dropna().to_numpy(float)
               for g in groups]
        for data, offset, colour in ((obs, -0.18, "tab:red"), (sim, 0.18, "tab:blue")):
            keep = [k for k, v in enumerate(data) if len(v)]
            if keep:
                ax.boxplot([data[k] for k in keep], positions=[y[k] + offset for k in keep],
                           orientation="horizontal", widths=0.3, manage_ticks=False,
                           boxprops={"color": colour}, flierprops={"markersize": 2})
        ax.set_xlabel("duration (min)", fontsize=8)
        ax.set_title(f"phase {ph} (where it occurred)", fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(f"{cal.name}: posterior predictive, observed (red) vs simulated (blue; "
                 f"{summary['predictive']['draws']} posterior draws of "
                 f"{cal.transits_per_particle} transits per group)", fontsize=9)
    return fig


def write_plots(cal: Calibration, summary: dict, out: Path, options=None) -> list[Path]:
    import pandas as pd

    from . import statistics as st
    from .spec import POSTERIOR_FILE, PREDICTIVE_FILE

    written = [_save(posterior_figure(cal, pd.read_csv(out / POSTERIOR_FILE), summary),
                     out / "posterior.png", options, dpi=DPI)[0]]
    if "predictive" in summary and (out / PREDICTIVE_FILE).is_file():
        observed_table = None
        if cal.observed["kind"] == "transits":
            from ..montecarlo.observed import read

            one = cal.groups[0].name if len(cal.groups) == 1 else None
            observed_table = st.observed_table(read(cal.observed["file"]), one)
        predictive = pd.read_csv(out / PREDICTIVE_FILE)
        written.append(_save(predictive_figure(cal, summary, predictive, observed_table),
                             out / "predictive.png", options, dpi=DPI)[0])
    return written
