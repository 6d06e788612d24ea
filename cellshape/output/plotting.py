"""What every figure shares: `FigureOptions`, a backend-free Figure, saving, cell colours."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

DPI = 130


def _figure(w: float, h: float, layout: str | None = None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout=layout)
    FigureCanvasAgg(fig)
    return fig


#: The file formats a figure can be written in (`FigureOptions.formats`).
FORMATS = ("png", "svg", "pdf")


@dataclass(frozen=True)
class FigureOptions:
    """How the figures are written (``--format``, ``--dpi``, ``--shapes-at``).

    formats : each figure is written once per format, of `FORMATS` (vector: svg, pdf);
    dpi : the resolution of png files and of the images inside svg/pdf (the signal
    field); None: each figure's own default (`DPI`); shapes_at : times (min) drawn in
    shapes.png besides the detected events (each at the nearest output time).
    """

    formats: tuple[str, ...] = ("png",)
    dpi: float | None = None
    shapes_at: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        from ..support.errors import ScenarioError

        formats = tuple(self.formats)
        bad = [f for f in formats if f not in FORMATS]
        if not formats or bad:
            raise ScenarioError("--format", "", f"comma-separated formats of {', '.join(FORMATS)}",
                                ",".join(formats))
        object.__setattr__(self, "formats", tuple(dict.fromkeys(formats)))
        if self.dpi is not None and not (np.isfinite(self.dpi) and 10 <= self.dpi <= 2400):
            raise ScenarioError("--dpi", "", "a number in [10, 2400]", self.dpi)
        times = tuple(float(t) for t in self.shapes_at)
        if not all(np.isfinite(t) and t >= 0 for t in times):
            raise ScenarioError("--shapes-at", "", "comma-separated times >= 0 (min)",
                                ",".join(map(str, self.shapes_at)))
        object.__setattr__(self, "shapes_at", times)

    @classmethod
    def from_text(cls, formats: str | None = None, dpi: float | None = None,
                  shapes_at: str | None = None) -> FigureOptions:
        """From the command line's ``--format png,svg``, ``--dpi`` and ``--shapes-at 2,5.5``."""
        from ..support.errors import ScenarioError

        fmts = ("png",) if formats is None else tuple(
            f.strip().lower().lstrip(".") for f in formats.split(",") if f.strip())
        times: tuple = ()
        if shapes_at is not None:
            try:
                times = tuple(float(t) for t in shapes_at.split(",") if t.strip())
            except ValueError:
                raise ScenarioError("--shapes-at", "", "comma-separated times >= 0 (min), "
                                    "e.g. 2,5.5", shapes_at) from None
            if not times:
                raise ScenarioError("--shapes-at", "", "comma-separated times >= 0 (min), "
                                    "e.g. 2,5.5", shapes_at)
        return cls(fmts, dpi, times)


#: Metadata without the creation date: the same run gives the same svg and pdf bytes.
_METADATA = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}


def _save(fig, path: Path, options: FigureOptions | None = None,
          dpi: float = DPI) -> list[Path]:
    """Write `fig` as `path` in each format of `options` (the suffix replaced), each under
    a temporary name, then renamed (a reader never sees half a file; a symlink planted at
    either name is replaced, never followed: `output.write_atomic`).  `dpi`: the
    resolution when `options` gives none."""
    from matplotlib import rc_context

    from .manifest import write_atomic

    options = options or FigureOptions()
    written = []
    for fmt in options.formats:
        target = Path(path).with_suffix("." + fmt)
        with rc_context({"svg.hashsalt": "cellshape"}):     # svg ids not random
            write_atomic(target, lambda fh: fig.savefig(
                fh, dpi=options.dpi or dpi, format=fmt, metadata=_METADATA.get(fmt)))
        written.append(target)
    return written


def cell_colours(n: int) -> list:
    """n distinct colours: tab10 up to 10 cells, else evenly spaced on a perceptual map."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["turbo"](x) for x in np.linspace(0.05, 0.95, n)]


def cell_label(run, i: int) -> str:
    """The legend entry of cell i: its index, start position, phenotype (and the time it
    changed) and E_c, e.g. ``cell 1 at (60, 84): fibroblast -> myofibroblast at t = 2.3
    min, E_c = 5 1/min``."""
    t, phen = run.column("t", i), run.column("phenotype", i)
    x, y = run.column("x", i), run.column("y", i)
    where = f" at ({x[0]:.0f}, {y[0]:.0f})" if len(x) else ""
    kind = str(phen[0]) if len(phen) else "?"
    changed = np.flatnonzero(phen != phen[0]) if len(phen) else []
    if len(changed):
        kind += f" -> {phen[changed[0]]} at t = {t[changed[0]]:.1f} min"
    E_c = run.scenario.cell_param(i, "E_c")
    return f"cell {i}{where}: {kind}, E_c = {E_c:g} 1/min"
