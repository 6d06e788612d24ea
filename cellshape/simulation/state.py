"""The per-cell state of a simulation beside the polygon, in one place.

A cell's polygon, template and material (`cells.Cell`) are what the node step of
Eq 7.12 reads; :class:`CellState` holds everything else the loop keeps for the cell from
one step to the next: its traction, its phenotype and differentiation (Eq 7.15), the
template's stretch by the tissue, and last step's contact results (the wall load of
Eq 7.8 and the wall force per length for the friction of Eq 7.14, the corner segments
of `channel.hold_edges`, the Hertz force from other cells).  :class:`Frame` is a cell's
geometry computed once a step.  The trajectory over the steps (centre, front, rear) is
the simulation's record, `Simulation.track`.  This module imports nothing of the package
at run time.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from ..contact.walls import WallLoad

__all__ = ["CellState", "Frame"]


@dataclass
class CellState:
    """Per-cell state the node model does not hold (units: um, min, kg)."""

    traction: float                  # P, traction per membrane length (kg/min^2), Eq 7.4
    phenotype: str
    base: np.ndarray                 # unstretched template (blend of the phenotypes' shapes)
    stretch: np.ndarray = field(default_factory=lambda: np.eye(2))   # carried by the tissue
    origin: np.ndarray | None = None       # fibroblast template, while differentiating
    target: np.ndarray | None = None       # myofibroblast template
    t_w: float | None = None               # time differentiation started (min)
    traction_origin: float = 0.0           # traction before differentiation
    w: float = 0.0                         # blend weight of Eq 7.15
    area_initial: float = 0.0              # um^2
    wall_node_force: np.ndarray | None = None   # |f_j| of Eq 7.14 per node (kg/min^2)
    corner: np.ndarray | None = None       # segments resting on a wall corner (hold_edges)
    wall: "WallLoad | None" = None         # last step's wall load (Eq 7.8); None without walls
    contact_force: float = 0.0             # total Hertz force from other cells (kg um/min^2)
    penetration: float = 0.0               # largest overlap depth with another cell (um)
    passages: int = 0                      # barriers passed (cell_defaults.softening_per_passage)


class Frame(NamedTuple):
    """A cell's centre x_c (um), orientation phi (rad, Eq 7.11) and B(phi) xhat (N, 2) (um)."""

    centre: np.ndarray
    phi: float
    equilibrium: np.ndarray
