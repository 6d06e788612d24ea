"""Static figures of a run, drawn from its saved files (`rundata.RunData`).

- ``csi_area.png``: CSI and area ratio A/A(0) of every cell against time (thesis Fig 7.9);
  one colour per cell (distinct for any number of cells), the legend outside the plot;
- ``shapes.png``: the cells at several times, one panel per time (thesis Figs 7.8,
  7.10-7.12), over the signal c (square-root colour scale), with walls, sources, the wound subdomain and the initial
  outlines;
- ``wound_area.png``: deformed wound-subdomain area / initial area (with a wound);
- ``transit.png``: velocity, Hertz load, wall contact stress and CSI of cell 0 with the
  SNB span shaded (thesis Fig 7.13; in a channel).

Matplotlib's object API (`Figure` + `FigureCanvasAgg`): no global backend is selected,
so importing this module changes nothing for a program that shows figures itself.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

DPI = 130


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    """Write under a temporary name, then rename (a reader never sees half a PNG); a
    symlink planted at either name is replaced, never followed (`output.write_atomic`)."""
    from .output import write_atomic

    write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=DPI))
    return path


def cell_colours(n: int) -> list:
    """n distinct colours: tab10 up to 10 cells, else evenly spaced on a perceptual map."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["turbo"](x) for x in np.linspace(0.05, 0.95, n)]


def csi_area(run, path: Path) -> Path:
    """CSI (top) and A/A(0) (bottom) of each cell against t (min): thesis Fig 7.9."""
    n = run.n_cells
    colours = cell_colours(n)
    ncol = 1 if n <= 14 else 2
    fig = _figure(7.5 + 1.2 * ncol, 5.5)
    ax_csi, ax_area = fig.subplots(2, 1, sharex=True)
    for i in range(n):
        t = run.column("t", i)
        E_c = run.scenario.cell_param(i, "E_c")
        ax_csi.plot(t, run.column("csi", i), color=colours[i], lw=1.2,
                    label=f"cell {i} (E_c = {E_c:g} 1/min)")
        ax_area.plot(t, run.column("area_ratio", i), color=colours[i], lw=1.2)
    ax_csi.set_ylabel("CSI = 4 pi A / P^2 (-)")
    ax_area.set_ylabel("A / A(0) (-)")
    ax_area.set_xlabel("t (min)")
    for ax in (ax_csi, ax_area):
        ax.grid(alpha=0.3)
    ax_csi.set_title(f"{run.scenario.name}: cell shape index and area ratio (cf. thesis Fig 7.9)",
                     fontsize=10)
    fig.legend(*ax_csi.get_legend_handles_labels(), loc="center right", fontsize=7,
               ncol=ncol, frameon=False)
    fig.subplots_adjust(left=0.1, right=1 - (1.9 * ncol) / fig.get_figwidth(), hspace=0.08)
    return _save(fig, path)


def wound_area(run, path: Path) -> Path:
    fig = _figure(6, 3.5)
    ax = fig.subplots()
    ratio = run.column("wound_area_ratio", 0) if run.n_cells else np.ones(run.n_out)
    t = run.column("t", 0) if run.n_cells else run.times
    ax.plot(t, ratio)
    ax.set_xlabel("t (min)")
    ax.set_ylabel("wound area / initial area (-)")
    ax.set_title(f"{run.scenario.name}: deformed wound subdomain", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def _snb_spans(run, cell: int = 0) -> list[tuple[float, float]]:
    """(t0, t1) min in which the cell overlaps each barrier (`Channel.barriers`) it reached."""
    t, front, rear = (run.column(c, cell) for c in ("t", "front", "rear"))
    spans = []
    for s0, s1 in run.channel.barriers:
        inside = (front >= s0) & (rear <= s1)
        if inside.any():
            spans.append((t[inside].min(), t[inside].max()))
    return spans


def transit(run, path: Path) -> Path:
    """Velocity (um/min), the Hertz load (pi/4) d_max E* (kPa um: the thesis's "pressure"),
    the wall contact stress (kPa) and CSI of cell 0 against t: thesis Fig 7.13."""
    fig = _figure(7, 9)
    axes = fig.subplots(4, 1, sharex=True)
    t = run.column("t", 0)
    spans = _snb_spans(run)
    for ax, name, label in zip(axes, ["speed", "hertz_load", "wall_stress", "csi"],
                               ["velocity (um/min)",
                                "(pi/4) d_max E* (kPa um)\n= thesis 'pressure'",
                                "wall contact stress (kPa)", "CSI (-)"]):
        ax.plot(t, run.column(name, 0))
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        for k, span in enumerate(spans):
            ax.axvspan(*span, color="orange", alpha=0.25,
                       label="cell in a barrier (SNB)" if k == 0 else None)
    if spans:
        axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (min)")
    axes[0].set_title(f"{run.scenario.name}: transit (cf. thesis Fig 7.13)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def shape_times(run, n_panels: int = 5) -> np.ndarray:
    """Indices of the output times shown in shapes.png: evenly spread, first and last."""
    n = min(n_panels, run.n_out)
    return np.unique(np.linspace(0, run.n_out - 1, n).round().astype(int))


def shapes(run, path: Path, n_panels: int = 5) -> Path:
    """The cells at several output times, one panel each (thesis Figs 7.8, 7.10-7.12)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import PowerNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .animation import _view, draw_walls, interpolation_matrix

    x0, x1, y0, y1 = _view(run)
    ks = shape_times(run, n_panels)
    aspect = (y1 - y0) / (x1 - x0)
    long = aspect < 0.5                        # a channel: panels stacked, one per row
    rows, cols = (len(ks), 1) if long else (1, len(ks))
    pw = 9.0 if long else 3.0
    ph = max(1.2, pw * aspect)
    fig = _figure(pw * cols + 1.2, ph * rows + 1.3)
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True)).ravel()
    image = None
    if "c" in run.snaps:
        nx, ny = int(min(300, 2 * (x1 - x0))), int(min(300, 2 * (y1 - y0)))
        M = interpolation_matrix(run.mesh, np.linspace(x0, x1, max(nx, 20)),
                                 np.linspace(y0, y1, max(ny, 20)))
        cmax = max(float(np.max(run.snaps["c"][k])) for k in ks) or 1.0
    ch = run.channel
    for ax, k in zip(axes, ks):
        if "c" in run.snaps:
            c = M @ np.asarray(run.snaps["c"][k], float)
            image = ax.imshow(c.reshape(max(ny, 20), max(nx, 20)), origin="lower",
                              extent=(x0, x1, y0, y1), cmap="Blues",
                              norm=PowerNorm(0.5, 0.0, cmax), interpolation="bilinear")
        if ch is not None:
            draw_walls(ax, ch, y0, y1)
        for nodes in run.frame_nodes(0):
            ax.plot(*np.vstack([nodes, nodes[:1]]).T, color="k", lw=0.6, ls="--")
        faces = [run.phenotype_colour(p) for p in run.phenotypes[k]]
        ax.add_collection(PolyCollection(run.frame_nodes(k), facecolors=faces, edgecolors="k",
                                         linewidths=0.7))
        if "wound" in run.snaps:
            w = np.asarray(run.snaps["wound"][k])
            ax.plot(*np.vstack([w, w[:1]]).T, color="#1f77b4", lw=0.9)
        if len(run.sources):
            on = (np.asarray(run.snaps["sources_on"][k]) if "sources_on" in run.snaps
                  else np.ones(len(run.sources), bool))
            ax.scatter(run.sources[:, 0], run.sources[:, 1], marker="*", s=60,
                       c=np.where(on, "red", "0.6"), edgecolors="k", linewidths=0.4, zorder=5)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_title(f"t = {run.times[k]:.1f} min", fontsize=9)
    for ax in axes:
        ax.set_xlabel("x (um)") if (long and ax is axes[-1]) or not long else None
    axes[0].set_ylabel("y (um)")
    if long:
        for ax in axes:
            ax.set_ylabel("y (um)")
    labels = sorted(set(run.phenotypes.ravel()))
    handles = [Patch(facecolor=run.phenotype_colour(p), edgecolor="k", label=p) for p in labels]
    handles.append(Line2D([], [], color="k", ls="--", lw=0.6, label="initial outline"))
    if len(run.sources):
        handles.append(Line2D([], [], marker="*", ls="", color="red", markeredgecolor="k",
                              label="source secreting (grey: engulfed)"))
    if "wound" in run.snaps:
        handles.append(Line2D([], [], color="#1f77b4", label="wound subdomain"))
    if ch is not None:
        handles.append(Patch(facecolor="0.55", edgecolor="k", label="channel wall"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False)
    fig.suptitle(f"{run.scenario.name}: cell shapes (cf. thesis Figs 7.8, 7.10-7.12)", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.86 if image is not None else 0.97,
                        bottom=0.9 / fig.get_figheight(), top=1 - 0.8 / fig.get_figheight(),
                        wspace=0.08, hspace=0.35)
    if image is not None:
        cax = fig.add_axes([0.88, 0.25, 0.015, 0.5])
        fig.colorbar(image, cax=cax, label="c (signal unit)")
    return _save(fig, path)


def write_figures(run_dir, out=None, should_stop=None) -> list[Path]:
    """Every figure of the run in `run_dir` (a path or a RunData), into `out` (default:
    that directory).  `should_stop()`, checked after each figure, ends with
    KeyboardInterrupt."""
    from . import rundata

    run = run_dir if isinstance(run_dir, rundata.RunData) else rundata.load(run_dir)
    out = run.dir if out is None else Path(out)
    plan = []
    if run.n_out == 0:
        return []
    if run.n_cells:
        plan.append((csi_area, "csi_area.png"))
    plan.append((shapes, "shapes.png"))
    if run.scenario.wound is not None and "wound_area_ratio" in run.columns:
        plan.append((wound_area, "wound_area.png"))
    if run.scenario.channel is not None and run.n_cells:
        plan.append((transit, "transit.png"))
    written = []
    for draw, name in plan:
        written.append(draw(run, out / name))
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt
    return written
