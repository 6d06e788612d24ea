"""The checks of a step that stop a run (`SimulationError`, naming the step, time and cell).

Units: um, min.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ..geometry import polygon as geometry
from ..support.errors import SimulationError

if TYPE_CHECKING:
    from ..cells.cell import Cell
    from .state import Frame

__all__ = ["check_centres", "check_cells", "check_polygons"]


def check_centres(frames: list["Frame"], step: int, t: float) -> None:
    """Refuse non-finite node positions before they reach the fields: a NaN or infinite
    node makes the cell's centre (the node mean) NaN or infinite."""
    for i, frame in enumerate(frames):
        x, y = frame.centre
        if not (math.isfinite(x) and math.isfinite(y)):
            raise SimulationError("a node position is not finite (NaN/inf)", step, t, i)


def check_cells(cells: list["Cell"], width: float, height: float, step: int, t: float) -> None:
    """Every node finite and in the domain [0, width] x [0, height], every polygon of
    positive area."""
    for i, cell in enumerate(cells):
        x0, y0, x1, y1, area, _, _ = geometry.extent(cell.nodes)
        if not (math.isfinite(x0 + y0) and math.isfinite(x1 + y1)):
            raise SimulationError("a node position is not finite (NaN/inf)", step, t, i)
        if x0 < 0 or x1 > width or y0 < 0 or y1 > height:
            raise SimulationError("a node left the domain", step, t, i)
        if area <= 0:
            raise SimulationError("the cell polygon inverted (area <= 0)", step, t, i)


def check_polygons(cells: list["Cell"], step: int, t: float) -> None:
    """Self-intersection check of every cell (run at output times)."""
    for i, cell in enumerate(cells):
        if not geometry.is_simple(cell.nodes):
            raise SimulationError("the cell polygon self-intersects", step, t, i)
