"""The cells' point forces on the substrate: traction, cell-cell and wall Hertz contact.

Thesis Eq 7.4-7.8 (docs/model.md section 3).  For every cell, at every segment midpoint m_j:

* traction (Eq 7.4): P n_j dGamma_j, P the cell's traction per membrane length
  (kg/min^2), n_j the inward unit normal, dGamma_j the segment length (um), pulling;
* on the segments touching another cell k (`contact.contact_nodes`, within
  `tolerances.CELL_CONTACT_TOL`) the Hertz repulsion replaces it (Eq 7.5-7.7):
  -Q n_j dGamma_j with Q = (pi/4) d E* / |l_m|, d the depth of the two equilibrium shapes'
  overlap along the line of centres (`contact.penetration_depth`, um), E* of Eq 7.6 and
  |l_m| the cell's contact length with k (um);
* on the segments touching a channel wall the cell pushes (Eq 7.8,
  `channel.wall_forces`) and never pulls: their traction is dropped.

A cell with P = 0 and no cell contact exerts only its wall forces (its zero midpoint
forces add nothing to the load and are left out).  Forces in kg um/min^2, points in um.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from . import channel as channelmod
from . import contact, geometry

if TYPE_CHECKING:
    from .cells import Cell
    from .state import CellState, Frame

__all__ = ["substrate_load", "in_point_order"]


def substrate_load(cells: list["Cell"], states: list["CellState"], frames: list["Frame"],
                   near: list[list[int]] | None, channel: channelmod.Channel | None = None,
                   E_wall: float = np.inf, nu_wall: float = channelmod.wall_load.NU_WALL
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Point forces of all cells on the substrate: (points (m, 2) um, forces (m, 2) kg um/min^2).

    near[i]: the cells whose bounding box, grown by `CELL_CONTACT_TOL`, meets cell i's
    (`contact.near_pairs`), or None without cell-cell contact.  Records each cell's total
    Hertz force from other cells (`CellState.contact_force`, kg um/min^2), its largest
    overlap depth (`penetration`, um), its wall load (`wall`, Eq 7.8) and the wall force
    per length at its nodes (`wall_node_force`, kg/min^2, for the friction of Eq 7.14 in
    the next step).  Cell by cell, in the cells' order (see `in_point_order`).
    """
    pts, frc = [], []
    for i, cell in enumerate(cells):
        st = states[i]
        st.contact_force = 0.0
        st.penetration = 0.0
        touching = []
        if near is not None:
            for k in near[i]:
                seg = contact.contact_segments(contact.contact_nodes(cell.nodes, cells[k].nodes))
                if seg.any():
                    touching.append((k, seg))
        traction = st.traction
        force = None
        if traction != 0.0 or touching:
            mid, length, normal = geometry.segments(cell.nodes)
            force = traction * normal * length[:, None]    # pulling, Eq 7.4
            for k, seg in touching:
                d = contact.penetration_depth(frames[i].centre, frames[i].equilibrium,
                                              frames[k].centre, frames[k].equilibrium)
                e_star = contact.hertz_modulus(cell.E_c, cell.nu_c, cells[k].E_c, cells[k].nu_c)
                l_m = float(length[seg].sum())
                q = math.pi / 4 * d * e_star / l_m                          # Eq 7.7
                force[seg] = -q * normal[seg] * length[seg, None]          # Eq 7.5
                st.contact_force += q * l_m
                st.penetration = max(st.penetration, d)
        if channel is not None:
            wall = channelmod.wall_forces(channel, cell.nodes, frames[i].equilibrium,
                                          frames[i].centre, cell.E_c, cell.nu_c,
                                          E_wall=E_wall, nu_wall=nu_wall, corner=st.corner)
            st.wall = wall
            st.wall_node_force = wall.node_force
            if force is not None:
                force[wall.segments] = 0.0      # wall segments push (Eq 7.8), never pull
            pts.append(wall.points)
            frc.append(wall.forces)
        if force is not None:
            pts.append(mid)
            frc.append(force)
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(pts), np.concatenate(frc)


def in_point_order(points: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point forces sorted by point x, y, then force x, y: the load assembled from them
    sums in an order that does not depend on the cells' order in the scenario."""
    order = np.lexsort((forces[:, 1], forces[:, 0], points[:, 1], points[:, 0]))
    return points[order], forces[order]
