"""Resource limits of a run: what it would need, estimated at load before anything is
allocated (steps, output rows, mesh vertices in closed form, memory in bytes), and the
caps checked against it (README "Limits").  Called by `cellshape.scenario.schema` at load.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..support.errors import ScenarioError

if TYPE_CHECKING:
    from .schema import Scenario

__all__ = ["Limits", "DEFAULT_LIMITS", "MEMORY_BASE", "MEMORY_PER_VERTEX", "MEMORY_PER_ROW",
           "mesh_vertices", "estimate", "check_limits"]

@dataclass(frozen=True)
class Limits:
    """Caps on what one run may need, checked at load (`check_limits`; README "Limits").

    ``cellshape run/check --no-limits`` lifts them all, ``--max-memory GB`` sets the
    memory cap.  A run above a cap stops at load with one line giving the estimate.
    """
    max_steps: int = 10_000_000          # time steps, t_end / dt
    max_output_rows: int = 20_000_000    # rows of timeseries.csv (output times x cells)
    max_vertices: int = 2_000_000        # mesh vertices
    max_memory_gb: float = 8.0           # estimated peak resident memory (GB = 1e9 bytes)


DEFAULT_LIMITS = Limits()

#: Memory model of a run (bytes), from peak RSS measured on this project's scenarios:
#: 150 MB of code and libraries plus ~27 kB per mesh vertex (matrices, the L D L^T factors
#: in 2x2 blocks, fields: peak RSS 351 / 941 MB for 7.6k / 29.9k vertices, migration at
#: mesh.h = 1.4 / 0.7, either substrate scheme), the trajectory (8 bytes x 5 per
#: step and cell), ~800 bytes per recorded row, the node arrays of every output time and,
#: for the GIF/VTK, c, v and u (5 values) per vertex and output time.
MEMORY_BASE = 150e6
MEMORY_PER_VERTEX = 27e3
MEMORY_PER_ROW = 800.0


def _ceil(v: float) -> float:
    """math.ceil as a float, for counts too large for exact integers (inf stays inf)."""
    return float(math.ceil(v)) if v < 1e15 else float(v)


def _lines(a: float, b: float, h: float, h_coarse: float, ratio: float, band) -> float:
    """Number of grid lines `mesh.graded_lines` makes on [a, b] (within one or two a side),
    in closed form and floating point: nothing is allocated, any h gives a number."""
    if band is None:
        return _ceil((b - a) / h_coarse - 1e-9) + 1
    lo, hi = min(max(band[0], a), b), min(max(band[1], a), b)
    n = _ceil((hi - lo) / h - 1e-9) if hi > lo else 0.0
    h_band = (hi - lo) / n if n else h

    def side(length):
        if length <= 0:
            return 0.0
        if ratio <= 1.0 or h_band * ratio >= h_coarse:
            return _ceil(length / min(h_band * ratio, h_coarse))
        k = _ceil(math.log(h_coarse / h_band) / math.log(ratio))    # terms until h_coarse
        grown = h_band * ratio * (ratio ** min(k, 1e4) - 1) / (ratio - 1)
        if length <= grown:
            return _ceil(math.log1p(length * (ratio - 1) / (h_band * ratio)) / math.log(ratio))
        return k + _ceil((length - grown) / h_coarse)
    return n + 1 + side(lo - a) + side(b - hi)


def mesh_vertices(s: "Scenario") -> float:
    """Vertices of the scenario's mesh (as `simulation.build_mesh` makes it), estimated
    without building it."""
    W, H, m = s.domain.width, s.domain.height, s.mesh
    if m.h_coarse is None:
        return float(_lines(0, W, m.h, m.h, 1.0, None) * _lines(0, H, m.h, m.h, 1.0, None))
    x_band, y_band = m.x_band, m.y_band
    if s.channel is not None and (x_band is None or y_band is None):
        c = s.channel
        radius = max([_cell_radius(cell.shape) for cell in s.cells], default=0.0)
        reach = max(c.lc_width, 2 * radius) + 5.0
        x_end = c.x_start + c.lc_length_before + c.snb_length + c.lc_length_after
        x_band = x_band or (max(0.0, c.x_start - reach - 5.0), min(W, x_end + 10.0))
        half = max(c.lc_width / 2, radius) + 5.0
        y_band = y_band or (max(0.0, c.y_axis - half), min(H, c.y_axis + half))
    return float(_lines(0, W, m.h, m.h_coarse, m.ratio, x_band)
                 * _lines(0, H, m.h, m.h_coarse, m.ratio, y_band))


def _cell_radius(shape) -> float:
    return {"circle": lambda: shape.R, "ellipse": lambda: max(shape.a, shape.b),
            "hypocycloid": lambda: shape.a}[shape.kind]()


def estimate(s: "Scenario", keep_fields: bool = False) -> dict:
    """What a run of `s` needs: steps, output rows, mesh vertices, memory (bytes)."""
    steps = s.time.t_end / s.time.dt                           # may be inf: nothing is built
    outputs = steps / s.time.output_every + 2
    cells = len(s.cells)
    rows = outputs * cells
    vertices = mesh_vertices(s)
    nodes = sum(s.cell_param(i, "n_nodes") for i in range(cells))
    memory = (MEMORY_BASE + MEMORY_PER_VERTEX * vertices + 40.0 * (steps + 1) * cells
              + MEMORY_PER_ROW * rows + outputs * (16.0 * nodes + 150.0 * cells)
              + (40.0 * vertices * outputs if keep_fields else 0.0))
    return {"steps": steps, "output_rows": rows, "vertices": vertices, "memory": memory}


def check_limits(s: "Scenario", limits: Limits | None = DEFAULT_LIMITS, source: str = "<scenario>",
                 keep_fields: bool = False) -> dict:
    """Refuse (ScenarioError, one line with the estimate) a run above one of `limits`."""
    need = estimate(s, keep_fields)
    if limits is None:
        return need
    gb = need["memory"] / 1e9
    lift = "--no-limits lifts the caps"
    problems = [
        ("time", need["steps"] > limits.max_steps,
         f"at most {limits.max_steps:,} time steps, got t_end / dt = {s.time.t_end:g} / "
         f"{s.time.dt:g} = {need['steps']:.3g} steps"),
        ("time.output_every", need["output_rows"] > limits.max_output_rows,
         f"at most {limits.max_output_rows:,} rows of timeseries.csv, got "
         f"{need['output_rows']:.3g} (output times x {len(s.cells)} cells)"),
        ("mesh.h", need["vertices"] > limits.max_vertices,
         f"a mesh of at most {limits.max_vertices:,} vertices, got about "
         f"{need['vertices']:.3g} vertices for h = {s.mesh.h:g} um"),
        ("(resources)", gb > limits.max_memory_gb,
         f"a run needing at most {limits.max_memory_gb:g} GB of memory (--max-memory), got "
         f"an estimated {gb:.3g} GB ({need['steps']:.3g} steps, {need['output_rows']:.3g} "
         f"output rows, {need['vertices']:.3g} mesh vertices"
         + (", fields kept for the GIF/VTK" if keep_fields else "") + ")"),
    ]
    for key, over, text in problems:
        if over:
            raise ScenarioError(source, key, f"{text}; {lift}")
    return need
