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
so importing this module changes nothing for a program that shows figures itself.  The
options, the saving and the cell colours are `plotting`'s.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .plotting import FigureOptions, _figure, _save, cell_colours, cell_label


def csi_area(run, path: Path, options: FigureOptions | None = None) -> list[Path]:
    """CSI = 4 pi A / l^2 (l the perimeter; top) and A/A(0) (bottom) of each cell against
    t (min): thesis Fig 7.9.  The legend names each cell (`cell_label`)."""
    n = run.n_cells
    colours = cell_colours(n)
    ncol = 1 if n <= 14 else 2
    labels = [cell_label(run, i) for i in range(n)]
    width = max(len(lab) for lab in labels) * 0.055 + 0.4      # in, at fontsize 7
    fig = _figure(6.3 + width * ncol, 5.5, layout="constrained")
    ax_csi, ax_area = fig.subplots(2, 1, sharex=True)
    for i in range(n):
        t = run.column("t", i)
        ax_csi.plot(t, run.column("csi", i), color=colours[i], lw=1.2, label=labels[i])
        ax_area.plot(t, run.column("area_ratio", i), color=colours[i], lw=1.2)
    ax_csi.set_ylabel(r"CSI = $4\pi A/l^2$ (-)")
    ax_area.set_ylabel(r"$A/A(0)$ (-)")
    ax_area.set_xlabel("t (min)")
    for ax in (ax_csi, ax_area):
        ax.grid(alpha=0.3)
    ax_csi.set_title(f"{run.scenario.name}: cell shape index and area ratio (cf. thesis Fig 7.9)",
                     fontsize=10)
    fig.legend(*ax_csi.get_legend_handles_labels(), loc="outside right center", fontsize=7,
               ncol=ncol, frameon=False)
    return _save(fig, path, options)


def wound_area(run, path: Path, options: FigureOptions | None = None) -> list[Path]:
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
    return _save(fig, path, options)


#: Fill colours of the transit phases 1-4 (transit.png, shapes.png's titles say the event).
PHASE_COLOURS = {1: "#9ecae1", 2: "#fdd0a2", 3: "#fc9272", 4: "#a1d99b"}
PHASE_NAMES = {1: "phase 1: front in the LC before the barrier",
               2: "phase 2: in the barrier (SNB), advancing",
               3: "phase 3: in the barrier, fell back > tolerance",
               4: "phase 4: rear past the barrier"}


def transit_phases(run, cell: int = 0) -> list:
    """The transit phases of `cell` at each barrier (`phases.Phases`, docs/model.md 6),
    detected on the output rows of timeseries.csv (centre x, front, rear) with the
    scenario's tolerance and observation interval: the run's own phases when every step
    is an output (``time.output_every: 1``, the shipped channels), else at output
    resolution."""
    from ..observation.phases import detect_phases
    from ..observation.transit import barrier_stretches

    t, x, front, rear = (run.column(c, cell) for c in ("t", "x", "front", "rear"))
    ph = run.scenario.phases
    if len(t) == 0:
        return []
    return [detect_phases(t, x, front, rear, x_start=a, s0=s0, s1=s1, x_end=z,
                          tolerance=ph.tolerance, observe_every=ph.observe_every)
            for a, s0, s1, z in barrier_stretches(run.channel)]


def _runs(labels) -> list[tuple[int, int, int]]:
    """(value, first, last) index of each run of equal consecutive values."""
    labels = np.asarray(labels)
    if len(labels) == 0:
        return []
    cut = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts, ends = np.r_[0, cut], np.r_[cut, len(labels)] - 1
    return [(labels[i], i, j) for i, j in zip(starts, ends)]


def transit(run, path: Path, options: FigureOptions | None = None) -> list[Path]:
    """Velocity (um/min), the Hertz load (pi/4) d_max E* (kPa um: the thesis's "pressure"),
    the wall contact stress (kPa) and CSI of cell 0 against t: thesis Fig 7.13.

    On top, one row per barrier with its phases 1-4 (`transit_phases`; a later barrier's
    phase 1 begins while the cell is still in the previous one); the panels below are
    shaded by the phase of the barrier the cell is at (the ``phase`` and ``barrier``
    columns: the last barrier whose s0 the front reached), barriers told apart by dotted
    lines.  The velocity is blank before the first minute (the ``speed`` column)."""
    from matplotlib.patches import Patch

    t = run.column("t", 0)
    per_barrier = transit_phases(run)
    nb = len(per_barrier)
    fig = _figure(7.5, 9 + 0.18 * nb)
    grid = fig.add_gridspec(5, 1, height_ratios=[0.25 + 0.22 * nb, 2, 2, 2, 2], hspace=0.12)
    strip = fig.add_subplot(grid[0])
    axes = [fig.add_subplot(grid[k], sharex=strip) for k in range(1, 5)]
    for b, ph in enumerate(per_barrier):
        for k in (1, 2, 3, 4):
            span = ph.intervals.get(str(k))
            if span is not None:
                strip.broken_barh([(span[0], max(span[1] - span[0], 1e-9))], (b - 0.4, 0.8),
                                  facecolors=PHASE_COLOURS[k], edgecolors="k", linewidths=0.4)
    strip.set_yticks(range(nb), [f"barrier {b}" for b in range(nb)], fontsize=7)
    strip.set_ylim(nb - 0.5, -0.5)
    strip.tick_params(labelbottom=False)
    strip.set_title(f"{run.scenario.name}: transit of cell 0 (cf. thesis Fig 7.13)", fontsize=10)
    phase, barrier = run.column("phase", 0), run.column("barrier", 0)
    edges = np.r_[t[:1], 0.5 * (t[1:] + t[:-1]), t[-1:]] if len(t) else t
    shaded = [(int(v), edges[i], edges[j + 1]) for v, i, j in
              _runs(np.nan_to_num(phase, nan=0)) if 1 <= v <= 4]
    changes = [edges[i] for _, i, _ in _runs(np.nan_to_num(barrier, nan=0))[1:]]
    for ax, name, label in zip(axes, ["speed", "hertz_load", "wall_stress", "csi"],
                               ["velocity over the\nlast minute (um/min)",
                                "(pi/4) d_max E* (kPa um)\n= thesis 'pressure'",
                                "wall contact\nstress (kPa)", "CSI (-)"]):
        for k, t0, t1 in shaded:
            ax.axvspan(t0, t1, color=PHASE_COLOURS[k], alpha=0.6, lw=0)
        for tc in changes:
            ax.axvline(tc, color="k", ls=":", lw=0.8)
        ax.plot(t, run.column(name, 0), color="k", lw=1.0)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
        if ax is not axes[-1]:
            ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("t (min)")
    handles = [Patch(facecolor=PHASE_COLOURS[k], edgecolor="k", lw=0.4, label=PHASE_NAMES[k])
               for k in (1, 2, 3, 4)]
    if changes:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="k", ls=":", lw=0.8,
                              label="front reaches the next barrier (shading: its phases)"))
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7, frameon=False)
    legend_rows = -(-len(handles) // 2)
    fig.subplots_adjust(left=0.15, right=0.97, top=1 - 0.45 / fig.get_figheight(),
                        bottom=(0.7 + 0.16 * legend_rows) / fig.get_figheight())
    return _save(fig, path, options)


def _nearest(run, t: float) -> int:
    return int(np.argmin(np.abs(run.times - t)))


def shape_moments(run, at: tuple[float, ...] = (), n_panels: int = 5) -> list[tuple[int, str]]:
    """(output index, what happens there) of the panels of shapes.png, in time order.

    The first and the last output time; in a channel cell 0's transit events at each
    barrier (`transit_phases`: entering the channel, the front reaching the barrier, a
    fall-back (phase 3), the rear passing it, the exit); elsewhere the lowest CSI of
    any cell while a source secretes (the nose; over the whole run without sources), each
    source's engulfment, the first cell-cell contact and each phenotype change.  Each
    time of `at` (min) is shown at its nearest output time.  With no event, `n_panels`
    evenly spread times.
    """
    n = run.n_out
    moments: dict[int, list[str]] = {0: ["start"], n - 1: ["end"]}

    def add(k: int, what: str) -> None:
        moments.setdefault(int(k), []).append(what)

    events = 0
    if run.channel is not None and run.n_cells:
        per_barrier = transit_phases(run)
        nb = len(per_barrier)
        for b, ph in enumerate(per_barrier):
            where = "the barrier" if nb == 1 else f"barrier {b}"
            ev = ph.events
            names = [("enter", "enters the channel")] if b == 0 else []
            names += [("s0", f"front reaches {where}"), ("phase3", f"falls back in {where}"),
                      ("s1", f"rear passes {where}")]
            names += [("exit", "exits the channel")] if b == nb - 1 else []
            for key, what in names:
                if ev.get(key) is not None:
                    add(_nearest(run, ev[key]), what)
                    events += 1
    elif run.n_cells:
        on = (np.asarray(run.snaps["sources_on"][:n], bool).reshape(n, -1)
              if "sources_on" in run.snaps and len(run.sources) else None)
        csi = np.array([run.column("csi", i)[:n] for i in range(run.n_cells)])
        if csi.shape[1] == n and n > 2:
            window = on.any(axis=1) if on is not None else np.ones(n, bool)
            window[0] = False
            if window.any():
                masked = np.where(window[None, :], csi, np.inf)
                i, k = np.unravel_index(np.argmin(masked), masked.shape)
                add(k, f"lowest CSI (cell {i}: {csi[i, k]:.2f})")
                events += 1
        if on is not None:
            for j in range(on.shape[1]):
                off = np.flatnonzero(~on[:, j])
                if len(off) and off[0] > 0:
                    add(off[0], f"source {j} engulfed" if on.shape[1] > 1 else "source engulfed")
                    events += 1
        if run.n_cells > 1:
            touching = np.flatnonzero(np.any([run.column("contact_force", i)[:n] > 0
                                              for i in range(run.n_cells)], axis=0))
            if len(touching):
                add(touching[0], "first contact")
                events += 1
        for i in range(run.n_cells):
            phen = run.column("phenotype", i)[:n]
            changed = np.flatnonzero(phen[1:] != phen[:-1]) + 1
            for k in changed:
                add(k, f"cell {i} becomes {phen[k]}")
                events += 1
    for t in at:
        add(_nearest(run, t), f"asked: t = {t:g}")
    if not events and not at:
        for k in np.linspace(0, n - 1, min(n_panels, n)).round().astype(int):
            moments.setdefault(int(k), [])
    return [(k, "; ".join(dict.fromkeys(moments[k]))) for k in sorted(moments)]


def _contact_zoom(run, k: int, pad: float = 1.5, near: float = 2.0):
    """(x0, x1, y0, y1) um, square, around the interface of the two cells most in contact
    at output k (the pair with the most nodes within `near` um of the other cell's nodes,
    among cells whose ``contact_force`` > 0), or None without contact."""
    touching = [i for i in range(run.n_cells) if run.column("contact_force", i)[k] > 0]
    nodes = run.frame_nodes(k)
    best = None
    for a in touching:
        for b in range(a + 1, run.n_cells):
            d = np.linalg.norm(nodes[a][:, None, :] - nodes[b][None, :, :], axis=2)
            pts = np.concatenate([nodes[a][d.min(axis=1) <= near], nodes[b][d.min(axis=0) <= near]])
            if len(pts) and (best is None or len(pts) > len(best)):
                best = pts
    if best is None:
        return None
    lo, hi = best.min(0), best.max(0)
    c, half = 0.5 * (lo + hi), 0.5 * max(hi - lo) + pad
    return c[0] - half, c[0] + half, c[1] - half, c[1] + half


def _inset_corner(ax, nodes, frame, size: float) -> list[float]:
    """Axes-fraction bounds [x, y, w, h] of the corner of `ax` (size `size`) that covers
    the fewest cell nodes and least of the zoomed `frame` (x0, x1, y0, y1): the inset hides
    as little of the panel as it can."""
    (vx0, vx1), (vy0, vy1) = ax.get_xlim(), ax.get_ylim()
    pts = np.concatenate(nodes) if nodes else np.zeros((0, 2))
    u = (pts[:, 0] - vx0) / (vx1 - vx0)
    v = (pts[:, 1] - vy0) / (vy1 - vy0)
    fx = (np.array(frame[:2]) - vx0) / (vx1 - vx0)
    fy = (np.array(frame[2:]) - vy0) / (vy1 - vy0)
    best = None
    for cx, cy in ((1 - size, 1 - size), (0, 1 - size), (1 - size, 0), (0, 0)):
        covered = np.count_nonzero((u >= cx) & (u <= cx + size) & (v >= cy) & (v <= cy + size))
        overlap = (max(0.0, min(fx[1], cx + size) - max(fx[0], cx))
                   * max(0.0, min(fy[1], cy + size) - max(fy[0], cy)))
        score = covered + 1e4 * overlap
        if best is None or score < best[0]:
            best = (score, [cx, cy, size, size])
    return best[1]


def shapes(run, path: Path, options: FigureOptions | None = None,
           n_panels: int = 5) -> list[Path]:
    """The cells at the moments that matter (`shape_moments`; ``--shapes-at`` adds
    times), one panel each, titled with the event (thesis Figs 7.8, 7.10-7.12).  Where
    cells touch, an inset zooms on the interface with its nodes (thesis Fig 7.11), in the
    corner of the panel that hides the fewest nodes, its region framed in the panel."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import PowerNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .frames import _view, draw_walls, interpolation_matrix

    options = options or FigureOptions()
    x0, x1, y0, y1 = _view(run)
    moments = shape_moments(run, options.shapes_at, n_panels)
    ks = [k for k, _ in moments]
    zooms = ({k: _contact_zoom(run, k) for k in ks} if run.n_cells > 1 and run.channel is None
             and "contact_force" in run.columns else {})
    zooms = {k: z for k, z in zooms.items() if z is not None}
    aspect = (y1 - y0) / (x1 - x0)
    long = aspect < 0.5                        # a channel: wide panels, two columns
    n = len(ks)
    if long:
        cols = 1 if n <= 3 else 2
        pw = 6.0 if cols == 1 else 5.0
    else:
        cols = min(n, 4)
        pw = 3.0
    rows = -(-n // cols)
    # a channel's tick labels take ~0.5 in of its wide panels' width
    ph = (pw - 0.5) * aspect if long else pw * aspect
    fig = _figure(pw * cols + (1.0 if "c" in run.snaps else 0.3),
                  (ph + (0.45 if long else 0.6)) * rows + 0.9, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True,
                                      squeeze=False)).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    image = None
    if "c" in run.snaps:
        nx, ny = int(min(300, 2 * (x1 - x0))), int(min(300, 2 * (y1 - y0)))
        M = interpolation_matrix(run.mesh, np.linspace(x0, x1, max(nx, 20)),
                                 np.linspace(y0, y1, max(ny, 20)))
        cmax = max(float(np.max(run.snaps["c"][k])) for k in ks) or 1.0
    ch = run.channel
    for ax, (k, what) in zip(axes, moments):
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
        title = f"t = {run.times[k]:.1f} min" + (f": {what}" if what else "")
        ax.set_title(title if long or len(title) < 34 else title.replace(": ", "\n", 1),
                     fontsize=8)
        ax.tick_params(labelsize=7)
        if k in zooms:
            frame = zooms[k]
            zax = ax.inset_axes(_inset_corner(ax, run.frame_nodes(k), frame, 0.4))
            zax.add_collection(PolyCollection(run.frame_nodes(k), facecolors=faces,
                                              edgecolors="k", linewidths=0.8))
            for nodes in run.frame_nodes(k):
                zax.plot(nodes[:, 0], nodes[:, 1], "k.", ms=2.0)
            zax.set_xlim(frame[0], frame[1])
            zax.set_ylim(frame[2], frame[3])
            zax.set_aspect("equal")
            zax.set_xticks([])
            zax.set_yticks([])
            for side in zax.spines.values():
                side.set_edgecolor("r")
            ax.indicate_inset_zoom(zax, edgecolor="r", lw=0.8, alpha=1.0)
    for m, ax in enumerate(axes[:n]):
        c = m % cols
        if c == 0:
            ax.set_ylabel("y (um)", fontsize=8)
        if m + cols >= n:
            ax.set_xlabel("x (um)", fontsize=8)
            ax.tick_params(labelbottom=True)
    labels = sorted(set(run.phenotypes.ravel()))
    handles = [Patch(facecolor=run.phenotype_colour(p), edgecolor="k", label=p) for p in labels]
    if run.n_cells:
        handles.append(Line2D([], [], color="k", ls="--", lw=0.6, label="initial outline"))
    if len(run.sources):
        handles.append(Line2D([], [], marker="*", ls="", color="red", markeredgecolor="k",
                              label="source secreting (grey: engulfed)"))
    if "wound" in run.snaps:
        handles.append(Line2D([], [], color="#1f77b4", label="wound subdomain"))
    if ch is not None:
        handles.append(Patch(facecolor="0.55", edgecolor="k", label="channel wall"))
    if zooms:
        handles.append(Patch(fill=False, edgecolor="r", label="zoom on the contact (nodes as dots)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3 * cols),
               fontsize=7, frameon=False)
    fig.suptitle(f"{run.scenario.name}: cell shapes (cf. thesis Figs 7.8, 7.10-7.12)", fontsize=10)
    if image is not None:
        fig.colorbar(image, ax=axes[:n].tolist(), shrink=0.6, label="c (signal unit)")
    return _save(fig, path, options)


def write_figures(run_dir, out=None, should_stop=None,
                  options: FigureOptions | None = None) -> list[Path]:
    """Every figure of the run in `run_dir` (a path or a RunData), into `out` (default:
    that directory), in each format of `options` (default png at `DPI`).  `should_stop()`,
    checked after each figure, ends with KeyboardInterrupt."""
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
        written += draw(run, out / name, options)
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt
    return written
