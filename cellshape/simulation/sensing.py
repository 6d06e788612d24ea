"""What a step samples on the fixed mesh, located once (`fields.coupling.locate`).

:class:`Sampler` locates in one call all that is sampled on the mesh until the nodes move
again - the force points, the cell centres (carry, differentiation), the wound markers
and the nodes themselves - and gives the nodes' location to the next step's sensing
while they are unchanged; :func:`sense` samples grad c and the substrate velocity v at
the nodes.  Units: um, min.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..fields import coupling

if TYPE_CHECKING:
    from ..cells.cell import Cell
    from .state import Frame

__all__ = ["Sampler", "sense"]


class Sampler:
    """Point locations on `mesh`, the nodes' kept from one step to the next."""

    def __init__(self, mesh):
        self.mesh = mesh
        self._located: tuple[np.ndarray, coupling.Located] | None = None  # nodes, location

    def locate_step(self, cells: list["Cell"], frames: list["Frame"],
                    points: np.ndarray | None, wound: np.ndarray | None):
        """One point location for the force points (if given), the cell centres, the wound
        markers (if any) and the nodes (kept for `nodes`).  Returns (points, centres,
        wound) as Located (None where absent)."""
        nodes = np.concatenate([c.nodes for c in cells]) if cells else np.zeros((0, 2))
        centres = np.array([f.centre for f in frames]).reshape(-1, 2)
        with_points = points is not None
        parts = [nodes, centres] + ([points] if with_points else [])
        if wound is not None:
            parts.append(wound)
        located = coupling.locate(self.mesh, np.concatenate(parts))
        where, start = [], 0
        for q in parts:
            where.append(located[start:start + len(q)])
            start += len(q)
        self._located = (nodes, where[0])
        return (where[2] if with_points else None, where[1],
                where[-1] if wound is not None else None)

    def nodes(self, cells: list["Cell"]) -> coupling.Located | None:
        """Located nodes of every cell (concatenated in cell order), or None without cells.

        The last step located the nodes it left (in its one `coupling.locate` call); that
        location is reused while the nodes are unchanged.
        """
        if not cells:
            return None
        nodes = cells[0].nodes if len(cells) == 1 else np.concatenate([c.nodes for c in cells])
        cached = self._located
        if cached is not None and cached[0].shape == nodes.shape and np.array_equal(cached[0], nodes):
            return cached[1]
        return coupling.locate(self.mesh, nodes)


def sense(located: coupling.Located | None, signal, substrate, chemotaxis: bool):
    """(grad c, v) at the located nodes, or None where not needed (no chemotaxis, no
    signal, substrate at rest: v = 0 would add exact zeros)."""
    grad_c = v_nodes = None
    if located is not None and signal is not None and chemotaxis:
        grad_c = signal.gradient(located)
    if located is not None and substrate is not None and substrate.moving:
        v_nodes = substrate.velocity_at(located)
    return grad_c, v_nodes
