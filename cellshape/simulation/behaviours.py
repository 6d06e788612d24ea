"""What cells do besides moving: engulf signal sources, differentiate (thesis section 7.2).

* Engulfment: a source of the chemotaxis signal (Eq 7.1) that lies inside a cell, or
  within ``signal.engulf_distance`` (um) of its boundary, is switched off (rate 0).
* Differentiation (Eq 7.15): once the signal c at a differentiating cell's centre exceeds
  the threshold, at t_w, the cell's template and traction move from the fibroblast's to
  the myofibroblast's as w(t) = 1 - exp(-lambda_w (t - t_w)):
  xhat = (1 - w) xhat_fibro + w xhat_myo (`shapes.blend`), P = (1 - w) P_0 + w P_myo.

Both act at the end of a step, on the state the step left.
"""
from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np

from ..contact import cellcell as contact
from ..geometry import shapes

if TYPE_CHECKING:
    from ..cells.cell import Cell
    from ..params.model import Differentiation
    from .state import CellState

__all__ = ["engulf", "differentiate", "soften"]

log = logging.getLogger(__name__)


def engulf(sources: np.ndarray, rates: np.ndarray, engulfs: np.ndarray, cells: list["Cell"],
           reach: float, t: float) -> None:
    """Switch off (``rates[j] = 0``, in place) every engulfing source j (sources (m, 2) um)
    inside a cell or within `reach` (um) of its boundary; t (min) for the log."""
    for j in np.flatnonzero(engulfs & (rates > 0)):
        point = sources[j:j + 1]
        for cell in cells:
            # a source farther than `reach` from the cell's bounding box is neither
            # inside the cell nor within `reach` of its boundary
            gap = np.maximum(np.maximum(cell.nodes.min(axis=0) - point[0],
                                        point[0] - cell.nodes.max(axis=0)), 0.0)
            if math.hypot(gap[0], gap[1]) > reach:
                continue
            _, dist = contact.nearest_on_polygon(point, cell.nodes)
            if contact.inside(point, cell.nodes)[0] or dist[0] <= reach:
                rates[j] = 0.0
                log.info("source %d engulfed at t = %.3g min", j, t)
                break


def differentiate(cells: list["Cell"], states: list["CellState"], differentiates: list[bool],
                  d: "Differentiation", c_at: np.ndarray, t: float) -> None:
    """Start (c at the centre > d.threshold) and advance differentiation (Eq 7.15) of the
    cells with ``differentiates[i]``; c_at (n,) the signal at the cell centres, t (min)."""
    for i, (cell, st) in enumerate(zip(cells, states)):
        if st.t_w is None and differentiates[i] and c_at[i] > d.threshold:
            st.t_w = t
            st.origin = st.base
            st.target = shapes.from_spec(d.target, cell.n_nodes)
            st.phenotype = d.phenotype
            cell.phenotype = d.phenotype
            st.traction_origin = st.traction
        if st.t_w is not None:
            w = 1.0 - math.exp(-d.lambda_w * (t - st.t_w))           # Eq 7.15
            st.w = w
            st.base = shapes.blend(st.origin, st.target, w)
            st.traction = (1 - w) * st.traction_origin + w * d.traction
            cell.set_template(st.base @ st.stretch.T)


def soften(cells: list["Cell"], states: list["CellState"], passed: list[int],
           factor: float) -> None:
    """Passage memory (a hypothesis, ``cell_defaults.softening_per_passage``): E_c <-
    factor E_c once for each barrier cell i has passed (`passed[i]`, observed) since it
    was last softened (``CellState.passages``)."""
    for cell, st, n in zip(cells, states, passed):
        while st.passages < n:
            cell.E_c = cell.E_c * factor
            st.passages += 1
