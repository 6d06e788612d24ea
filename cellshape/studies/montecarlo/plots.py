"""Monte Carlo figures (Figs 7.14-7.15 and the tolerance sensitivity); after a run only.

Each is drawn by a ``*_figure`` function (a `matplotlib.figure.Figure`, no pyplot, no
backend selected) and written by its ``plot_*`` function in the formats of a
`plotting.FigureOptions`.  Variants are rows (horizontal bars and boxes, small multiples
for the tolerance curves), so ten variants stay as readable as two.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ...output.plotting import _figure as _plain_figure
from ...output.plotting import _save
from ...observation.stats import wilson_interval
from . import observed as observed_csv
from .store import SAMPLES_FILE, read_samples
from .summary import _by_variant, _durations, _ok, duration_values

if TYPE_CHECKING:
    from .spec import MonteCarlo


#: The resolution of the Monte Carlo png files when no ``--dpi`` is given.
DPI = 120


def _figure(w: float, h: float):
    """A Figure with constrained layout: legends placed "outside" the axes."""
    return _plain_figure(w, h, layout="constrained")


def _row_height(n_rows: int) -> float:
    """Figure height (in) of a horizontal chart with one row per variant."""
    return 1.6 + 0.32 * max(n_rows, 2)


#: How observed transits are drawn beside the model's bars and boxes.
OBSERVED_STYLE = {"facecolor": "0.7", "edgecolor": "0.3", "hatch": "//"}


def _rows(names: list[str], groups: list[str]) -> list[tuple[str, str]]:
    """The figure's rows, top to bottom: ("model", variant) in the given order, each
    followed by ("observed", group) of the group of its name; the other groups last."""
    rows, placed = [], set()
    for v in names:
        rows.append(("model", v))
        if v in groups:
            rows.append(("observed", v))
            placed.add(v)
    return rows + [("observed", g) for g in groups if g not in placed]


def _observed_label(group: str) -> str:
    return "observed" if group == observed_csv.NO_GROUP else f"{group} (observed)"


def phase3_figure(summary: dict):
    """Fig 7.14 as a `matplotlib.figure.Figure`: P(phase 3) per variant, one horizontal
    bar each (variants top to bottom in the file's order) with its 95% Wilson interval;
    the number of samples n in a column right of the axes, the legend and the note on
    the experiment below them (nothing is drawn over the bars).

    The groups of the summary's ``observed`` table (`summary.observed_table`), if any, are
    grey hatched bars with their own Wilson interval and n, each below the variant of its
    name (the others last); without one a note under the plot says that no data file of
    observed transits was given.
    """
    from matplotlib.patches import Patch

    entries = {v: e for v, e in summary["variants"].items() if e.get("p_phase3") is not None}
    table = summary.get("observed")
    groups = table["groups"] if table else {}
    rows = _rows(list(entries), list(groups))
    p, lo, hi, labels, counts = [], [], [], [], []
    for kind, name in rows:
        if kind == "model":
            e = entries[name]
            pi, ni = e["p_phase3"], e["n"]
            low, high = wilson_interval(round(pi * ni), ni)
            labels.append(name)
        else:
            g = groups[name]
            pi, ni, (low, high) = g["p_phase3"], g["n"], g["wilson_95"]
            labels.append(_observed_label(name))
        p.append(pi)
        lo.append(low)
        hi.append(high)
        counts.append(f"n = {ni}")
    p, lo, hi = (np.asarray(a, float) for a in (p, lo, hi))
    tols = {entries[v]["tolerance"] for v in entries}
    fig = _figure(7.5, _row_height(len(rows)) + 0.4)
    ax = fig.subplots()
    y = np.arange(len(rows))
    model = np.array([kind == "model" for kind, _ in rows], bool)
    err = np.vstack([p - lo, hi - p])
    if model.any():
        ax.barh(y[model], p[model], xerr=err[:, model], capsize=3, color="tab:blue", height=0.6)
    handles = [Patch(color="tab:blue", label="model (95% Wilson interval)")]
    if table:
        if (~model).any():
            ax.barh(y[~model], p[~model], xerr=err[:, ~model], capsize=3, height=0.6,
                    **OBSERVED_STYLE)
        handles.append(Patch(**OBSERVED_STYLE, label=f"observed ({table['name']})"))
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_xlim(0, 1)
    ax.set_xlabel("P(phase 3)")
    ax.grid(axis="x", alpha=0.3)
    right = ax.secondary_yaxis("right")
    right.set_yticks(y, counts, fontsize=8)
    right.tick_params(length=0)
    tol = ", ".join("drawn" if t is None else f"{t:g} um" for t in sorted(tols, key=str))
    ax.set_title(f"{summary['name']}: probability of phase 3 (tolerance {tol})", fontsize=10)
    note = None if table else "experiment: no data file given"
    fig.legend(handles=handles, loc="outside lower left", fontsize=8, frameon=False,
               ncol=2, title=note, title_fontsize=8, alignment="left")
    return fig


def plot_phase3(summary: dict, path: str | Path, options=None) -> Path:
    """Fig 7.14 (`phase3_figure`) written to `path` in each format of `options`
    (`plotting.FigureOptions`; default png at `DPI`); returns the first file."""
    return _save(phase3_figure(summary), Path(path), options, dpi=DPI)[0]


def durations_figure(durations: dict[str, dict[str, list[float]]], title: str = "",
                     observed: dict[str, dict[str, list[float]]] | None = None,
                     observed_name: str = ""):
    """Fig 7.15 as a Figure: one panel per phase, a horizontal box plot (min) per
    variant (rows shared by the panels, variants top to bottom), the number of samples
    of each box right of its panel.

    durations : {variant: {"1": [...], ..., "4": [...]}}.  observed : the same per group
    of observed transits, drawn as grey hatched boxes, each below the variant of its name
    (the others last), with a legend naming `observed_name` (the file).
    """
    from matplotlib.patches import Patch

    observed = observed or {}
    rows = _rows(list(durations), list(observed))
    n_rows = len(rows)
    fig = _figure(12.5, _row_height(n_rows) + (0.3 if observed else 0))
    axes = fig.subplots(1, 4, sharey=True)
    y = np.arange(n_rows)
    for ax, ph in zip(axes, ("1", "2", "3", "4")):
        data = [(durations if kind == "model" else observed)[name][ph] for kind, name in rows]
        for kind in ("model", "observed"):
            keep = [i for i, d in enumerate(data) if d and rows[i][0] == kind]
            if not keep:
                continue
            style = {} if kind == "model" else {
                "patch_artist": True, "boxprops": OBSERVED_STYLE,
                "medianprops": {"color": "k"}}
            ax.boxplot([data[i] for i in keep], positions=[y[i] for i in keep],
                       orientation="horizontal", widths=0.6, manage_ticks=False,
                       flierprops={"markersize": 3}, **style)
        if not any(data):
            ax.text(0.5, 0.5, "no samples", transform=ax.transAxes, ha="center", va="center",
                    fontsize=8, color="gray")
        counts = ax.secondary_yaxis("right")
        counts.set_yticks(y, [f"n = {len(d)}" for d in data], fontsize=7)
        counts.tick_params(length=0, pad=2)
        ax.set_title(f"phase {ph}", fontsize=9)
        ax.set_xlabel("duration (min)", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, [name if kind == "model" else _observed_label(name)
                           for kind, name in rows], fontsize=8)
    axes[0].set_ylim(n_rows - 0.5, -0.5)
    fig.suptitle(title or "phase durations", fontsize=10)
    if observed:
        fig.legend(handles=[Patch(**OBSERVED_STYLE, label=f"observed ({observed_name})")],
                   loc="outside lower left", fontsize=8, frameon=False)
    return fig


def plot_durations(durations: dict[str, dict[str, list[float]]], path: str | Path,
                   title: str = "", options=None,
                   observed: dict[str, dict[str, list[float]]] | None = None,
                   observed_name: str = "") -> Path:
    """Fig 7.15 (`durations_figure`) written to `path` in each format of `options`."""
    return _save(durations_figure(durations, title, observed, observed_name), Path(path),
                 options, dpi=DPI)[0]


def tolerance_figure(summary: dict):
    """P(phase 3) against the fall-back tolerance (um) as a Figure: one small panel per
    variant (shared axes), its curve and 95% Wilson band in colour over the other
    variants' curves in grey, the scenario's tolerance dashed; the legend below."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator

    curves = [(v, e["phase3_vs_tolerance"], e.get("tolerance"))
              for v, e in summary["variants"].items() if e.get("phase3_vs_tolerance")]
    k = max(len(curves), 1)
    cols = min(k, 4)
    rows = -(-k // cols)
    fig = _figure(2.4 * cols + 1.0, 2.0 * rows + 1.4)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False)).ravel()
    data = []
    for _, curve, _ in curves:
        t, p = (np.asarray(curve[key], float) for key in ("tolerance", "p"))
        lo, hi = np.array([wilson_interval(round(pi * curve["n"]), curve["n"])
                           for pi in p]).reshape(-1, 2).T
        data.append((t, p, lo, hi))
    for m, ax in enumerate(axes):
        if m >= len(curves):
            ax.set_visible(False)
            continue
        v, curve, tol = curves[m]
        for other, (t, p, _, _) in enumerate(data):
            if other != m:
                ax.plot(t, p, color="0.75", lw=0.8)
        t, p, lo, hi = data[m]
        ax.fill_between(t, lo, hi, color="tab:blue", alpha=0.3, lw=0)
        ax.plot(t, p, "o-", color="tab:blue", ms=3, lw=1.2)
        if tol is not None:
            ax.axvline(tol, color="k", ls="--", lw=0.8)
        ax.set_title(f"{v} (n = {curve['n']})", fontsize=8)
        ax.set_ylim(0, 1)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        c = m % cols
        if c == 0:
            ax.set_ylabel("P(phase 3)", fontsize=8)
        if m + cols >= len(curves):
            ax.set_xlabel("fall-back tolerance (um)", fontsize=8)
            ax.tick_params(labelbottom=True)
    handles = [Line2D([], [], color="tab:blue", marker="o", ms=3, label="this variant"),
               Patch(color="tab:blue", alpha=0.3, label="95% Wilson band"),
               Line2D([], [], color="0.75", label="the other variants"),
               Line2D([], [], color="k", ls="--", lw=0.8, label="the scenario's tolerance")]
    fig.legend(handles=handles, loc="outside lower center", ncol={1: 1, 2: 2}.get(cols, 4),
               fontsize=8, frameon=False)
    fig.suptitle(f"{summary['name']}: sensitivity of P(phase 3) to the tolerance", fontsize=10)
    return fig


def plot_tolerance(summary: dict, path: str | Path, options=None) -> Path:
    """P(phase 3) against the tolerance (`tolerance_figure`), in each format of `options`."""
    return _save(tolerance_figure(summary), Path(path), options, dpi=DPI)[0]


def write_plots(mc: MonteCarlo, summary: dict, out: Path, samples: int,
                options=None) -> list[Path]:
    """The three figures, for the variants with phase outputs, in each format of
    `options` (`plotting.FigureOptions`; default png at `DPI`), with the observed transits
    of ``mc.observed`` (and the summary's table of them) if any; returns the png paths
    (the first format's)."""
    written = []
    if any(e.get("p_phase3") is not None for e in summary["variants"].values()):
        written.append(plot_phase3(summary, out / "phase3_probability.png", options))
    if any("phase3_vs_tolerance" in e for e in summary["variants"].values()):
        written.append(plot_tolerance(summary, out / "phase3_tolerance.png", options))
    if "phase_durations" in mc.outputs:
        grouped = _by_variant(mc, read_samples(out / SAMPLES_FILE, variants=mc.fingerprints,
                                              root_seed=mc.seed), samples)
        durations = {}
        for v, recs in grouped.items():
            ok = [r for r in recs if _ok(r)]
            if ok:
                durations[v] = duration_values(_durations(ok)[0])
        observed = ({g: observed_csv.durations(ts) for g, ts in mc.observed.groups().items()}
                    if mc.observed is not None else None)
        if durations:
            written.append(plot_durations(
                durations, out / "phase_durations.png", f"{mc.name}: phase durations", options,
                observed, Path(mc.observed.path).name if observed else ""))
    if mc.sweep:
        from .sweep_plots import plot_sweep

        written += plot_sweep(summary, out, options, DPI)
    return written
