"""Pictures of a run: time-series plots (Fig 7.9, 7.13), the animated GIF, VTK fields.

Everything here reads a `runner.Recorder` after the run; nothing runs in the time loop.
matplotlib is used with the Agg backend (no display needed).
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _column(rec, name: str, cell: int) -> np.ndarray:
    j = rec.columns.index(name)
    return np.array([r[j] for r in rec.rows if r[1] == cell], dtype=float)


def _snb_span(rec, cell: int = 0):
    """Time interval in which the cell overlaps the SNB, or None."""
    ch = rec.sim.channel
    t = _column(rec, "t", cell)
    front, rear = _column(rec, "front", cell), _column(rec, "rear", cell)
    inside = (front >= ch.snb_start) & (rear <= ch.snb_end)
    if not inside.any():
        return None
    return t[inside].min(), t[inside].max()


def timeseries_plots(rec, out: Path) -> list[Path]:
    """CSI and area ratio (Fig 7.9); wound-area ratio; velocity/pressure/CSI (Fig 7.13)."""
    written = []
    n_cells = len(rec.sim.cells)
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(n_cells):
        t = _column(rec, "t", i)
        line, = ax.plot(t, _column(rec, "area_ratio", i), label=f"cell {i} area ratio "
                        f"(E_c = {rec.sim.cells[i].E_c:g})")
        ax.plot(t, _column(rec, "csi", i), "--", color=line.get_color(), label=f"cell {i} CSI")
    ax.set_xlabel("t (min)")
    ax.set_ylabel("CSI (dashed), A / A(0) (solid)")
    ax.set_title(f"{rec.sim.scenario.name}: cell shape index and area ratio")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(out / "csi_area.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)

    if rec.sim.wound is not None:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        t = _column(rec, "t", 0) if n_cells else np.asarray(rec.times)
        ratio = _column(rec, "wound_area_ratio", 0) if n_cells else np.ones_like(t)
        ax.plot(t, ratio)
        ax.set_xlabel("t (min)")
        ax.set_ylabel("wound area / initial")
        ax.set_title("deformed wound subdomain")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        written.append(out / "wound_area.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)

    if rec.sim.channel is not None and n_cells:
        t = _column(rec, "t", 0)
        span = _snb_span(rec)
        fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
        depth = rec.sim.scenario.channel.depth
        for ax, name, label in zip(axes, ["speed", "hertz_load", "wall_stress", "csi"],
                                   ["velocity (um/min)",
                                    "(pi/4) d_max E* (kPa um)\n= thesis 'pressure'",
                                    f"wall contact stress (kPa)\ndepth {depth:g} um", "CSI"]):
            ax.plot(t, _column(rec, name, 0))
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if span is not None:
                ax.axvspan(*span, color="orange", alpha=0.25, label="cell in the SNB")
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t (min)")
        axes[0].set_title(f"{rec.sim.scenario.name}: transit (cf. thesis Fig 7.13)")
        fig.tight_layout()
        written.append(out / "transit.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)
    return written


def _view(rec, pad: float = 8.0):
    """Plot window: around everything that moves (cells over time, wound, sources, channel),
    clipped to the domain, so that a cell of 10 um is not lost in a 400 um domain."""
    s = rec.sim.scenario
    pts = [np.concatenate([np.concatenate(frame) for frame in rec.nodes])]
    if rec.wound:
        pts.append(np.concatenate(rec.wound))
    if len(rec.sim.sources):
        pts.append(rec.sim.sources)
    ch = rec.sim.channel
    if ch is not None:
        pts.append(np.array([[ch.x_start, ch.y_axis], [ch.x_end, ch.y_axis]]))
    pts = np.concatenate(pts)
    x0, y0 = pts.min(0) - pad
    x1, y1 = pts.max(0) + pad
    if (y1 - y0) < 0.3 * (x1 - x0):          # keep long thin views (a channel) readable
        yc, half = 0.5 * (y0 + y1), 0.15 * (x1 - x0)
        y0, y1 = yc - half, yc + half
    return (max(0.0, x0), min(s.domain.width, x1), max(0.0, y0), min(s.domain.height, y1))


def animation(rec, path: Path, fps: int = 10, max_frames: int | None = None) -> Path:
    """Animated GIF: concentration background, cells (filled), initial outlines, sources,
    the deformed wound subdomain and the channel walls; one frame per output time.

    Returns (path, pixels): pixels[k] holds the (row, column) of each cell centre in
    frame k, so a caller can check what is drawn there.
    """
    import imageio.v2 as imageio
    from matplotlib.collections import PolyCollection
    from matplotlib.tri import Triangulation

    sim = rec.sim
    mesh = sim.mesh
    x0, x1, y0, y1 = _view(rec)
    aspect = (y1 - y0) / (x1 - x0)
    fig, ax = plt.subplots(figsize=(6, max(2.5, 6 * aspect)), dpi=80)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    background = None
    if rec.fields and "c" in rec.fields[0]:
        cmax = max(float(np.max(f["c"])) for f in rec.fields) or 1.0
        background = ax.tripcolor(tri, rec.fields[0]["c"], shading="gouraud", cmap="Blues",
                                  vmin=0.0, vmax=cmax)
        fig.colorbar(background, ax=ax, shrink=0.7, label="c")
    for nodes in rec.nodes[0]:
        ax.plot(*np.vstack([nodes, nodes[:1]]).T, color="red", lw=0.8)
    if sim.channel is not None:
        ch = sim.channel
        xs = np.linspace(ch.x_start, ch.x_end, 2000)
        hw = ch.half_width(xs)
        for sign in (1, -1):
            ax.plot(xs, ch.y_axis + sign * hw, color="k", lw=1.2)
    cells = PolyCollection(rec.nodes[0], facecolors="tab:green", edgecolors="k", alpha=0.7)
    ax.add_collection(cells)
    wound_line = None
    if rec.wound:
        wound_line, = ax.plot(*np.vstack([rec.wound[0], rec.wound[0][:1]]).T, color="purple", lw=1)
    src = sim.sources
    src_dots = ax.scatter(src[:, 0], src[:, 1], c="red", s=12, zorder=5) if len(src) else None
    title = ax.set_title("")
    frames = []
    pixels = []
    indices = range(len(rec.times))
    if max_frames is not None and len(rec.times) > max_frames:
        indices = np.linspace(0, len(rec.times) - 1, max_frames).round().astype(int)
    for k in indices:
        cells.set_verts(rec.nodes[k])
        if background is not None:
            background.set_array(rec.fields[k]["c"])
        if wound_line is not None:
            w = rec.wound[k]
            wound_line.set_data(*np.vstack([w, w[:1]]).T)
        if src_dots is not None:
            src_dots.set_alpha(None)
            src_dots.set_facecolors(np.where(rec.sources_on[k][:, None], [[1, 0, 0, 1]], [[0.6, 0.6, 0.6, 1]]))
        title.set_text(f"{sim.scenario.name}  t = {rec.times[k]:.2f} min")
        fig.canvas.draw()
        frame = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        frames.append(frame)
        xy = ax.transData.transform(np.array([n.mean(axis=0) for n in rec.nodes[k]]).reshape(-1, 2))
        pixels.append(np.c_[frame.shape[0] - xy[:, 1], xy[:, 0]].round().astype(int))
    plt.close(fig)
    imageio.mimsave(path, frames, duration=1000 / fps, loop=0)
    return path, pixels


def write_vtk(rec, out: Path) -> Path:
    """ParaView series: fields/step_XXXXX.vtu (c, v, u on the mesh) and fields.pvd."""
    import meshio

    mesh = rec.sim.mesh
    folder = out / "fields"
    folder.mkdir(exist_ok=True)
    points = np.c_[mesh.p.T, np.zeros(mesh.n_vertices)]
    entries = []
    for k, (t, snap) in enumerate(zip(rec.times, rec.fields)):
        data = {}
        if "c" in snap:
            data["c"] = snap["c"]
        for name in ("v", "u"):
            if name in snap:
                data[name] = np.c_[snap[name], np.zeros(mesh.n_vertices)]
        name = f"step_{k:05d}.vtu"
        meshio.write(folder / name, meshio.Mesh(points, [("triangle", mesh.t.T)], point_data=data))
        entries.append(f'    <DataSet timestep="{t:.6g}" file="fields/{name}"/>')
    pvd = out / "fields.pvd"
    pvd.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                   "  <Collection>\n" + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
    return pvd
