"""One frame of a run's animation, drawn from its files (`FrameRenderer`); the GIF palette."""
from __future__ import annotations

import math

import numpy as np


#: Pixels per um of the frame: at least this, so the 3.3 um barrier is >= 16 px wide.
MIN_PX_PER_UM = 5.0
#: Longest side of the axes in pixels (before the colour bar and the legend).
MAX_AXES_PX = 560
CMAP = "Blues"
#: Levels of the colour scale of c (and of |u|): exactly the palette's entries of the GIF,
#: so the background needs no dithering and shows no bands.
LEVELS, U_LEVELS = 180, 48
#: The GIF's palette index of a pixel that keeps the previous frame's colour.
TRANSPARENT = 255


def _lut(cmap: str, levels: int) -> np.ndarray:
    """(levels,) uint32 RGBA words (native byte order) of `levels` samples of `cmap`."""
    from matplotlib import colormaps

    rgba = (colormaps[cmap](np.linspace(0, 1, levels)) * 255).round().astype(np.uint8)
    rgba[:, 3] = 255
    return np.ascontiguousarray(rgba).view(np.uint32).ravel()
SIGNAL_UNIT = "signal unit"


def _view(run, pad: float = 8.0) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) um: around everything that moves, clipped to the domain; the whole
    domain without cells (a field-only run: the signal spreads over it)."""
    s = run.scenario
    if not run.n_cells:
        return (0.0, s.domain.width, 0.0, s.domain.height)
    pts = [np.asarray(n).reshape(-1, 2) for n in run.nodes]
    if "wound" in run.snaps:
        w = run.snaps["wound"]
        pts += [np.asarray(w[0]), np.asarray(w[-1])]
    if len(run.sources):
        pts.append(run.sources)
    ch = run.channel
    if ch is not None:
        pts.append(np.array([[ch.x_start, ch.y_axis], [ch.x_end, ch.y_axis]]))
    pts = np.concatenate(pts)
    x0, y0 = pts.min(0) - pad
    x1, y1 = pts.max(0) + pad
    if (y1 - y0) < 0.3 * (x1 - x0):          # keep long thin views (a channel) readable
        yc, half = 0.5 * (y0 + y1), 0.15 * (x1 - x0)
        y0, y1 = yc - half, yc + half
    return (max(0.0, x0), min(s.domain.width, x1), max(0.0, y0), min(s.domain.height, y1))


def draw_walls(ax, ch, y0: float, y1: float, lw: float = 1.0) -> None:
    """The channel's wall solids on `ax`: grey between each wall y_axis +- w(x)/2 and the
    view's edge y0 / y1 (um), the walls themselves as black lines (width `lw` pt)."""
    xs = np.unique(np.r_[np.linspace(ch.x_start, ch.x_end, 400), ch.edges,
                         ch.edges - 1e-9, ch.edges + 1e-9])
    xs = xs[(xs >= ch.x_start) & (xs <= ch.x_end)]
    hw = ch.half_width(xs)
    for sign, edge in ((1, y1), (-1, y0)):
        wall = ch.y_axis + sign * hw
        ax.fill_between(xs, wall, edge, color="0.55", lw=0, zorder=1)
        ax.plot(xs, wall, color="k", lw=lw, zorder=2)


def interpolation_matrix(mesh, xs: np.ndarray, ys: np.ndarray):
    """Sparse (len(ys) * len(xs), n_vertices) P1 interpolation onto the grid of xs x ys (um).

    Row r = j * len(xs) + i holds the barycentric weights of the point (xs[i], ys[j]) in its
    triangle; points outside the mesh get an empty row (value 0).
    """
    import scipy.sparse as sp
    from matplotlib.tri import Triangulation

    tri = Triangulation(mesh.p[0], mesh.p[1], mesh.t.T)
    X, Y = np.meshgrid(xs, ys)
    X, Y = X.ravel(), Y.ravel()
    k = tri.get_trifinder()(X, Y)
    inside = k >= 0
    rows = np.flatnonzero(inside)
    t = mesh.t[:, k[inside]]                       # (3, n)
    px, py = mesh.p[0][t], mesh.p[1][t]
    det = (px[1] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (py[1] - py[0])
    l1 = ((X[rows] - px[0]) * (py[2] - py[0]) - (px[2] - px[0]) * (Y[rows] - py[0])) / det
    l2 = ((px[1] - px[0]) * (Y[rows] - py[0]) - (X[rows] - px[0]) * (py[1] - py[0])) / det
    w = np.stack([1 - l1 - l2, l1, l2])
    return sp.csr_matrix((w.ravel(), (np.tile(rows, 3), t.ravel())),
                         shape=(X.size, mesh.n_vertices))


def _row_pairs(a: np.ndarray) -> np.ndarray:
    """(h/2, 2, w) view of an (h, w) array: its pairs of rows (a field's 2 x 2 pixel
    blocks are filled a pair of rows at a time)."""
    h, w = a.shape
    return np.reshape(a, (h // 2, 2, w), copy=False)     # a view, never a copy


def nearest_table(palette: np.ndarray) -> np.ndarray:
    """(2**18,) uint8: the index of the `palette` colour nearest to each colour of 6 bits
    a channel (key (r >> 2) << 12 | (g >> 2) << 6 | b >> 2), by Pillow's own look-up."""
    from PIL import Image

    v = np.arange(64, dtype=np.uint8)
    v = (v << 2) | (v >> 4)
    rgb = np.stack(np.meshgrid(v, v, v, indexing="ij"), axis=-1).reshape(512, 512, 3)
    pal = Image.new("P", (1, 1))
    flat = palette.reshape(-1).tolist()
    pal.putpalette(flat + [0] * (768 - len(flat)))
    im = Image.fromarray(rgb, "RGB").quantize(palette=pal, dither=Image.Dither.NONE)
    return np.asarray(im).ravel()


class _TimeLabel:
    """The time above the axes, drawn into the frame by Pillow (FreeType) in matplotlib's
    font and size at the place matplotlib lays the title out: per frame ~0.1 ms, against
    ~1.3 ms for matplotlib's text layout and rendering."""

    def __init__(self, title, renderer, height: int):
        from matplotlib import font_manager
        from matplotlib.colors import to_rgba
        from PIL import ImageFont

        box = title.get_window_extent(renderer)
        px = title.get_fontsize() * renderer.dpi / 72.0
        self.font = ImageFont.truetype(font_manager.findfont(title.get_fontproperties()), px)
        self.colour = tuple(int(round(255 * v)) for v in to_rgba(title.get_color()))
        # room for a longer time (more digits) than the sample
        half = int(math.ceil(box.width)) + 4
        cx = 0.5 * (box.x0 + box.x1)
        self.cols = slice(max(0, int(cx) - half), int(cx) + half)
        self.rows = slice(max(0, height - int(math.ceil(box.y1)) - 3), height - int(box.y0) + 3)
        # Pillow's anchor "md" (horizontal middle, the font's descender line), in the canvas
        self.anchor = (int(round(cx)), int(round(height - box.y0)))

    def draw(self, words: np.ndarray, text: str) -> None:
        """Draw `text` over the (H, W) uint32 RGBA words of the canvas (over its static
        background: the label's place is restored with it every frame)."""
        mask, (dx, dy) = self.font.getmask2(text, mode="L", anchor="md")
        w, h = mask.size
        if not w or not h:
            return
        alpha = np.asarray(mask, dtype=np.uint16).reshape(h, w)[..., None]
        x, y = self.anchor[0] + dx, self.anchor[1] + dy
        region = words[y:y + h, x:x + w].view(np.uint8).reshape(h, w, 4)
        rgb = region[..., :3].astype(np.uint16)
        ink = np.array(self.colour[:3], np.uint16)
        region[..., :3] = (rgb * (255 - alpha) + ink * alpha + 127) // 255


class FrameRenderer:
    """Draws frame k of a run into an RGB array; the static parts are built once."""

    def __init__(self, run, substrate: bool = False, dpi: int = 100):
        from matplotlib.collections import PolyCollection
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import to_rgba
        from matplotlib.lines import Line2D
        from matplotlib.markers import MarkerStyle
        from matplotlib.patches import Patch

        self.run = run
        s = run.scenario
        x0, x1, y0, y1 = self.view = _view(run)
        w_um, h_um = x1 - x0, y1 - y0
        ppu = max(MIN_PX_PER_UM, min(MAX_AXES_PX / max(w_um, h_um), 10.0))
        ax_w, ax_h = w_um * ppu / dpi, h_um * ppu / dpi           # inches
        self.substrate = substrate and "u" in run.snaps
        panels = 2 if self.substrate else 1
        legend_h = 0.55
        fig_w, fig_h = ax_w + 2.1, panels * (ax_h + 0.75) + legend_h + 0.35
        fig = Figure(figsize=(fig_w, fig_h), dpi=dpi)
        self.canvas = FigureCanvasAgg(fig)
        self.fig = fig
        left, bottom = 0.75 / fig_w, (legend_h + 0.55) / fig_h
        axes = []
        for p in range(panels):
            b = bottom + (panels - 1 - p) * (ax_h + 0.75) / fig_h
            ax = fig.add_axes([left, b, ax_w / fig_w, ax_h / fig_h])
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            ax.set_aspect("equal")
            ax.set_xlabel("x (um)")
            ax.set_ylabel("y (um)")
            axes.append(ax)
        self.ax = axes[0]
        # fields: sampled at each screen pixel of the axes (sparse P1 interpolation, built
        # once) and coloured through a 256-level table, written straight into the frame
        from matplotlib import colormaps
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize, PowerNorm

        self.fields = []           # (name, axes, vmax, lut)
        if "c" in run.snaps:
            cmax = float(np.max(run.snaps["c"])) or 1.0
            sm = ScalarMappable(PowerNorm(0.5, 0.0, cmax), CMAP)
            fig.colorbar(sm, ax=self.ax, fraction=0.04, pad=0.02, label=f"c ({SIGNAL_UNIT})")
            self.fields.append(("c", self.ax, cmax, CMAP))
        if self.substrate:
            u = run.snaps["u"]
            umax = max(float(np.max(np.linalg.norm(np.asarray(u[k]), axis=1)))
                       for k in range(0, len(u), max(1, len(u) // 50))) or 1.0
            sm = ScalarMappable(Normalize(0.0, umax), "Oranges")
            fig.colorbar(sm, ax=axes[1], fraction=0.04, pad=0.02, label="|u| (um)")
            axes[1].set_title("substrate displacement |u| (um)", fontsize=9)
            self.fields.append(("u", axes[1], umax, "Oranges"))
        self.fields = [(name, ax, vmax, _lut(cm, LEVELS if name == "c" else U_LEVELS))
                        for name, ax, vmax, cm in self.fields]
        ch = run.channel
        for ax in axes:
            if ch is not None:
                draw_walls(ax, ch, y0, y1, lw=1.2)
        first = run.frame_nodes(0)
        # everything in the axes that a frame changes, as one collection drawn in this
        # order (one draw per frame, ~0.3 ms each): the initial outlines (dashed), the
        # wound subdomain, the cells (filled by phenotype), the sources (stars: red while
        # secreting, grey once engulfed)
        wound = [np.asarray(run.snaps["wound"][0])] if "wound" in run.snaps else []
        star = MarkerStyle("*")
        star = star.get_path().transformed(star.get_transform()).vertices[:-1]
        self.ax.apply_aspect()                         # the axes' final size (the colour bar's taken)
        px_per_um = self.ax.get_position().width * fig.bbox.width / (x1 - x0)
        star_um = star * math.sqrt(90.0) * dpi / 72.0 / px_per_um   # a scatter's s = 90 pt^2
        self._stars = [xy + star_um for xy in run.sources]
        self._parts = (len(first), len(wound), len(first))          # outlines, wound, cells
        n_items = sum(self._parts) + len(self._stars)
        kinds = (["outline"] * len(first) + ["wound"] * len(wound) + ["cell"] * len(first)
                 + ["source"] * len(self._stars))
        self._face = np.zeros((n_items, 4))
        self._face[[i for i, k in enumerate(kinds) if k == "source"]] = to_rgba("red")
        edges = [to_rgba("#1f77b4") if k == "wound" else to_rgba("k") for k in kinds]
        self.shapes = PolyCollection(first + wound + first + self._stars, closed=True,
                                     facecolors=self._face, edgecolors=edges,
                                     linewidths=[{"wound": 1.0, "source": 0.5}.get(k, 0.8)
                                                 for k in kinds],
                                     linestyles=["--" if k == "outline" else "-" for k in kinds],
                                     zorder=4)
        self.ax.add_collection(self.shapes)
        self._first = first
        self.outlines = None
        if self.substrate:                 # the cells' outlines over |u|
            self.outlines = PolyCollection(first, facecolors="none", edgecolors="k",
                                           linewidths=0.8, zorder=4)
            axes[1].add_collection(self.outlines)
        self.wound = bool(wound)
        # the time above the axes: laid out by matplotlib (a sample string), drawn by
        # Pillow with the same font and size (`_TimeLabel`: ~0.1 ms, matplotlib's text ~1.3 ms)
        self.title = self.ax.set_title("t = 0.00 min", fontsize=10)
        labels = sorted(set(run.phenotypes.ravel()))
        handles = [Patch(facecolor=run.phenotype_colour(p), edgecolor="k", label=p) for p in labels]
        if run.n_cells:
            handles.append(Line2D([], [], color="k", ls="--", lw=0.8, label="initial outline"))
        if len(run.sources):
            handles += [Line2D([], [], marker="*", ls="", color="red", markeredgecolor="k",
                               ms=10, label="source (secreting)"),
                        Line2D([], [], marker="*", ls="", color="0.6", markeredgecolor="k",
                               ms=10, label="source (engulfed, off)")]
        if self.wound:
            handles.append(Line2D([], [], color="#1f77b4", label="wound subdomain"))
        if ch is not None:
            handles.append(Patch(facecolor="0.55", edgecolor="k", label="channel wall"))
        fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 4),
                   fontsize=8, frameon=False, bbox_to_anchor=(0.5, 0.0))
        self.name = s.name
        fig.suptitle(s.name, fontsize=10, x=left + 0.5 * ax_w / fig_w, y=1 - 0.08 / fig_h,
                     va="top")
        # blitting: the static parts (axes, ticks, colour bars, legend) are drawn once;
        # a frame redraws only the axes' contents, in z-order
        dynamic = self._dynamic(axes)
        self.animated = sorted((a for ax in axes for a in ax.get_children() if a in dynamic),
                               key=lambda a: a.get_zorder())
        for a in self.animated:
            a.set_animated(True)
        self.title.set_animated(True)     # laid out, not drawn: `_TimeLabel` draws it
        self.canvas.draw()
        height = int(round(fig.bbox.height))
        self.label = _TimeLabel(self.title, self.canvas.get_renderer(), height)
        # the part of the frame that changes: the axes and the time above them (the GIF
        # stores the rest once, in the first frame)
        boxes = [ax.get_window_extent() for ax in axes]
        x0p = max(0, int(min(b.x0 for b in boxes)) - 3)
        x1p = min(int(round(fig.bbox.width)), int(math.ceil(max(b.x1 for b in boxes))) + 3)
        top = max(0, min(self.label.rows.start, height - int(math.ceil(max(b.y1 for b in boxes))) - 3))
        bottom = min(height, height - int(min(b.y0 for b in boxes)) + 3)
        x0p, x1p = min(x0p, self.label.cols.start), max(x1p, self.label.cols.stop)
        self.changing = (top, bottom, x0p, x1p)
        # restored every frame: the part that changes (artists are clipped to their axes)
        from matplotlib.transforms import Bbox

        self.background = self.canvas.copy_from_bbox(
            Bbox([[x0p, height - bottom], [x1p, height - top]]))
        self.samplers = []          # (name, rows, cols, M, block grid shape, vmax, lut, offset)
        for name, ax, vmax, lut in self.fields:
            b = ax.get_window_extent()
            # 2 px inside the axes: the frame (spines) drawn once stays intact; an even
            # number of rows and columns: 2 x 2 pixel blocks
            c0, c1 = int(math.ceil(b.x0)) + 2, int(math.floor(b.x1)) - 2
            r0, r1 = height - int(math.floor(b.y1)) + 2, height - int(math.ceil(b.y0)) - 2
            c1, r1 = c0 + 2 * ((c1 - c0) // 2), r0 + 2 * ((r1 - r0) // 2)
            inv = ax.transData.inverted()
            # sampled at the centres of 2 x 2 pixel blocks (<= 0.2 um at >= 5 px/um; c and u
            # vary over microns), each block then filled with its colour
            xs = inv.transform(np.c_[np.arange(c0, c1, 2) + 1.0, np.zeros(len(range(c0, c1, 2)))])[:, 0]
            ys = inv.transform(np.c_[np.zeros(len(range(r0, r1, 2))),
                                     height - (np.arange(r0, r1, 2) + 1.0)])[:, 1]
            M = interpolation_matrix(run.mesh, xs, ys).astype(np.float32)
            self.samplers.append((name, slice(r0, r1), slice(c0, c1), M, (len(ys), len(xs)),
                                  vmax, lut, 0 if name == "c" else LEVELS))
        # the GIF's palette indices: the static parts' once, the fields' levels exactly
        # (their palette entries), whatever the artists drew through a look-up table
        self._nearest = nearest_table(self.palette())
        self.static_words = np.asarray(self.canvas.buffer_rgba()).view(np.uint32)[..., 0].copy()
        self.static_index = self._quantise(self.static_words)
        self._blocks = []
        self._face_cache: dict[tuple, np.ndarray] = {}

    def _quantise(self, words: np.ndarray) -> np.ndarray:
        """Palette indices of RGBA words (any shape): Pillow's nearest colour, 6 bits a channel."""
        rgb = words.view(np.uint8).reshape(*words.shape, 4)
        key = ((rgb[..., 0].astype(np.uint32) >> 2) << 12) | ((rgb[..., 1] >> 2).astype(np.uint32) << 6) \
            | (rgb[..., 2] >> 2)
        return self._nearest[key]

    def _dynamic(self, axes) -> set:
        """The artists drawn in every frame: everything inside the axes but their frame."""
        keep = set()
        for ax in axes:
            keep.update(ax.images, ax.lines, ax.collections)
        return keep

    def _faces(self, phenotypes: tuple) -> np.ndarray:
        """(n_cells, 4) RGBA fills of the cells of these phenotypes (computed once each)."""
        from matplotlib.colors import to_rgba_array

        if phenotypes not in self._face_cache:
            self._face_cache[phenotypes] = to_rgba_array(
                [self.run.phenotype_colour(p) for p in phenotypes])
        return self._face_cache[phenotypes]

    def render(self, k: int) -> np.ndarray:
        """Frame k (output time index) as an (H, W, 4) uint8 RGBA array: a view of the
        canvas, valid until the next call (copy it to keep it)."""
        run = self.run
        nodes = run.frame_nodes(k)
        wound = [np.asarray(run.snaps["wound"][k])] if self.wound else []
        self.shapes.set_verts(self._first + wound + nodes + self._stars)
        n_outline, n_wound, n_cells = self._parts
        cells = slice(n_outline + n_wound, n_outline + n_wound + n_cells)
        self._face[cells] = self._faces(tuple(run.phenotypes[k]))
        if self._stars and "sources_on" in run.snaps:
            on = np.asarray(run.snaps["sources_on"][k])
            self._face[cells.stop:] = np.where(on[:, None], [[1.0, 0, 0, 1]], [[0.6, 0.6, 0.6, 1]])
        self.shapes.set_facecolor(self._face)
        if self.outlines is not None:
            self.outlines.set_verts(nodes)
        self.canvas.restore_region(self.background)
        words = np.asarray(self.canvas.buffer_rgba()).view(np.uint32)[..., 0]
        self._blocks = []
        for name, rows, cols, M, shape, vmax, lut, offset in self.samplers:
            if name == "c":
                values = np.asarray(run.snaps["c"][k], dtype=np.float32)
            else:
                values = np.linalg.norm(np.asarray(run.snaps["u"][k], dtype=np.float32), axis=1)
            level = M @ (values * np.float32(1.0 / vmax))
            np.clip(level, 0.0, 1.0, out=level)
            if name == "c":               # square-root scale: c peaks sharply at a source
                np.sqrt(level, out=level)
            level *= len(lut) - 1
            index = level.astype(np.uint8).reshape(shape)       # one level per 2 x 2 block
            colour = np.repeat(lut[index], 2, axis=1)           # (rows / 2, columns)
            _row_pairs(words[rows, cols])[...] = colour[:, None, :]
            self._blocks.append((rows, cols, index + np.uint8(offset), colour))
        renderer = self.canvas.get_renderer()
        for a in self.animated:
            a.draw(renderer)
        self.label.draw(words, f"t = {run.times[k]:.2f} min")
        return np.asarray(self.canvas.buffer_rgba())

    def gif_frame(self, whole: bool) -> tuple[np.ndarray, tuple[int, int]]:
        """The frame last rendered as GIF palette indices (`palette`) and its (left, top)
        offset: the whole figure (`whole`) or the part that changes (`changing`).

        A field's pixels get their level's palette index directly (no quantising, so
        the colour scale shows no bands); any pixel that differs from the static parts and
        the field (an artist drew there) gets its nearest palette colour."""
        top, bottom, left, right = (0, self.static_words.shape[0], 0,
                                    self.static_words.shape[1]) if whole else self.changing
        words = np.asarray(self.canvas.buffer_rgba()).view(np.uint32)[top:bottom, left:right, 0]
        drawn = words != self.static_words[top:bottom, left:right]
        index = self.static_index[top:bottom, left:right].copy()
        for rows, cols, level, colour in self._blocks:
            r = slice(rows.start - top, rows.stop - top)
            c = slice(cols.start - left, cols.stop - left)
            np.not_equal(_row_pairs(words[r, c]), colour[:, None, :], out=_row_pairs(drawn[r, c]))
            _row_pairs(index[r, c])[...] = np.repeat(level, 2, axis=1)[:, None, :]
        at = np.divmod(np.flatnonzero(drawn), drawn.shape[1])   # (np.nonzero: ~20x slower)
        index[at] = self._quantise(words[at])
        return index, (left, top)

    def pixel(self, xy: np.ndarray, shape) -> np.ndarray:
        """(row, column) in a frame of `shape` of the points xy (um) of the main axes."""
        d = self.ax.transData.transform(np.asarray(xy).reshape(-1, 2))
        return np.c_[shape[0] - d[:, 1], d[:, 0]].round().astype(int)

    def palette(self) -> np.ndarray:
        return palette(self.run, self.substrate)


def palette(run, substrate: bool) -> np.ndarray:
    """(<= 255, 3) uint8: the colour scale's levels and the figure's fixed colours (the
    GIF's index 255 is `TRANSPARENT`)."""
    from matplotlib.colors import to_rgb

    cmap = _lut(CMAP, LEVELS).view(np.uint8).reshape(-1, 4)[:, :3] / 255.0
    fixed = [to_rgb(c) for c in ("white", "black", "red", "0.6", "0.55", "#1f77b4")]
    fixed += [to_rgb(c) for c in (run.phenotype_colour(p)
                                  for p in sorted(set(run.phenotypes.ravel())))]
    greys = [(g, g, g) for g in np.linspace(0.1, 0.95, 12)]
    rest = fixed + greys
    if substrate and "u" in run.snaps:        # the |u| levels right after c's (index LEVELS)
        rest = list(_lut("Oranges", U_LEVELS).view(np.uint8).reshape(-1, 4)[:, :3] / 255.0) + rest
    colours = np.vstack([cmap, rest])
    return (np.clip(colours[:TRANSPARENT], 0, 1) * 255).round().astype(np.uint8)
