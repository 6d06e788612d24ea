"""The per-cell state of a simulation beside the polygon, in one place.

A cell's polygon, template and material (`cells.Cell`) are what the node step of
Eq 7.12 reads; :class:`CellState` holds everything else the loop keeps for the cell from
one step to the next: its traction, its phenotype and differentiation (Eq 7.15), the
template's stretch by the tissue, the corner segments of `channel.hold_edges` and the
barriers passed.  Last step's loads (Hertz forces, wall loads and the wall force per
length for the friction of Eq 7.14) are the simulation's `forces.Loads`.  :class:`Frame`
is a cell's geometry computed once a step.  This module imports nothing of the package.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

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
    corner: np.ndarray | None = None       # segments resting on a wall corner (hold_edges)
    passages: int = 0                      # barriers passed (cell_defaults.softening_per_passage)


class Frame(NamedTuple):
    """A cell's centre x_c (um), orientation phi (rad, Eq 7.11) and B(phi) xhat (N, 2) (um)."""

    centre: np.ndarray
    phi: float
    equilibrium: np.ndarray
