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
  `walls.wall_forces`) and never pulls: their traction is dropped.

A cell with P = 0 and no cell contact exerts only its wall forces (its zero midpoint
forces add nothing to the load and are left out).  Forces in kg um/min^2, points in um.

`substrate_load` is a pure function of the cells and their states: it returns the
step's :class:`Loads` (the point forces and, per cell, the Hertz force, the overlap
depth and the wall load), which the simulation keeps for the next step's wall friction.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import channel as channelmod

from . import law, walls
from . import cellcell as contact
from ..support.jit import kernel
from .cellcell import _contact_mask
from ..support.tolerances import CELL_CONTACT_TOL

if TYPE_CHECKING:
    from ..cells.cell import Cell
    from ..simulation.state import CellState, Frame

__all__ = ["Loads", "at_rest", "substrate_load", "in_point_order"]


@dataclass(frozen=True, eq=False)
class Loads:
    """What the cells exert in a step (Eq 7.4-7.8), per cell in the cells' order.

    Attributes
    ----------
    points, forces : (m, 2) arrays
        The point forces on the substrate: where (um) and how much (kg um/min^2).
    contact_force : tuple of float
        Each cell's total Hertz force from other cells (kg um/min^2).
    penetration : tuple of float
        Each cell's largest overlap depth with another cell (um).
    wall : tuple of `walls.WallLoad` or None
        Each cell's wall load (Eq 7.8); None without walls.
    wall_node_force : tuple of (N_i,) arrays
        |f_j| of Eq 7.14 per node (kg/min^2): the wall force per length at the nodes,
        which the next step's friction reads (zeros without walls).
    """

    points: np.ndarray
    forces: np.ndarray
    contact_force: tuple
    penetration: tuple
    wall: tuple
    wall_node_force: tuple


def at_rest(cells: list["Cell"]) -> Loads:
    """The loads before the first step: none (zero node forces, no wall load)."""
    n = len(cells)
    return Loads(np.zeros((0, 2)), np.zeros((0, 2)), (0.0,) * n, (0.0,) * n, (None,) * n,
                 tuple(np.zeros(c.n_nodes) for c in cells))


def substrate_load(cells: list["Cell"], states: list["CellState"], frames: list["Frame"],
                   near: tuple[np.ndarray, np.ndarray] | None,
                   channel: channelmod.Channel | None = None,
                   E_wall: float = np.inf, nu_wall: float = walls.NU_WALL) -> Loads:
    """The loads of all cells (:class:`Loads`): their point forces on the substrate
    (points (m, 2) um, forces (m, 2) kg um/min^2, cell by cell in the cells' order: see
    `in_point_order`), each cell's total Hertz force from other cells (kg um/min^2), its
    largest overlap depth (um), its wall load (Eq 7.8) and the wall force per length at
    its nodes (kg/min^2, for the friction of Eq 7.14 in the next step).

    Reads each state's traction and corner segments; changes nothing.  near: the cells
    whose bounding box, grown by `CELL_CONTACT_TOL`, meets each cell's, as the compressed
    rows (start, index) of `contact.box_neighbours`, or None without cell-cell contact.

    The segments and tractions of all cells and the contact segments of every near pair
    are one compiled pass (:func:`_segments_and_contacts`, the arithmetic of
    `geometry.segments`, ``P n dGamma`` and `contact.contact_nodes`); the Hertz law is
    applied to the touching pairs only.
    """
    n = len(cells)
    if n == 0:
        return at_rest(cells)
    contact_force = [0.0] * n
    penetration = [0.0] * n
    if (near is None or len(near[1]) == 0) and all(st.traction == 0.0 for st in states):
        return _wall_loads(cells, states, frames, channel, E_wall, nu_wall,  # walls only
                           contact_force, penetration)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum([c.n_nodes for c in cells], out=offsets[1:])
    nodes = cells[0].nodes if n == 1 else np.concatenate([c.nodes for c in cells])
    traction = np.array([st.traction for st in states], dtype=float)
    start, index = (np.zeros(n + 1, np.int64), np.zeros(0, np.int64)) if near is None else near
    exerts = traction != 0.0
    mid, length, normal, force, touch = _segments_and_contacts(
        np.ascontiguousarray(nodes, dtype=float), offsets, traction,
        np.asarray(start, np.int64), np.asarray(index, np.int64), CELL_CONTACT_TOL)
    for i in range(n):
        rows = slice(offsets[i], offsets[i + 1])
        for e in range(start[i], start[i + 1]):
            seg = touch[e, :offsets[i + 1] - offsets[i]]
            if not seg.any():
                continue
            exerts[i] = True
            k = index[e]
            f, le, no = force[rows], length[rows], normal[rows]
            d = contact.penetration_depth(frames[i].centre, frames[i].equilibrium,
                                          frames[k].centre, frames[k].equilibrium)
            e_star = law.effective_modulus(cells[i].E_c, cells[i].nu_c, cells[k].E_c, cells[k].nu_c)
            l_m = float(le[seg].sum())
            q = law.hertz_q(d, e_star, l_m)                             # Eq 7.7
            f[seg] = -q * no[seg] * le[seg, None]                       # Eq 7.5
            contact_force[i] += q * l_m
            penetration[i] = max(penetration[i], d)
    return _wall_loads(cells, states, frames, channel, E_wall, nu_wall, contact_force,
                       penetration, exerts, offsets, mid, force)


def _wall_loads(cells, states, frames, channel, E_wall, nu_wall, contact_force, penetration,
                exerts=None, offsets=None, mid=None, force=None) -> Loads:
    """The loads: the points and forces of the cells that exert (`mid`, `force` rows;
    exerts None: none does), with each cell's wall load (Eq 7.8) first when there is a
    channel."""
    contact_force, penetration = tuple(contact_force), tuple(penetration)
    if channel is None:
        rest = at_rest(cells)
        if exerts is None or not exerts.any():
            points, forces = rest.points, rest.forces
        elif exerts.all():
            points, forces = mid, force
        else:
            keep = np.repeat(exerts, np.diff(offsets))
            points, forces = mid[keep], force[keep]
        return Loads(points, forces, contact_force, penetration, rest.wall,
                     rest.wall_node_force)
    pts, frc, loads = [], [], []
    for i, cell in enumerate(cells):
        wall = walls.wall_forces(channel, cell.nodes, frames[i].equilibrium,
                                      frames[i].centre, cell.E_c, cell.nu_c,
                                      E_wall=E_wall, nu_wall=nu_wall, corner=states[i].corner)
        loads.append(wall)
        pts.append(wall.points)
        frc.append(wall.forces)
        if exerts is not None and exerts[i]:
            rows = slice(offsets[i], offsets[i + 1])
            force[rows][wall.segments] = 0.0      # wall segments push (Eq 7.8), never pull
            pts.append(mid[rows])
            frc.append(force[rows])
    points, forces = ((np.concatenate(pts), np.concatenate(frc)) if pts
                      else (np.zeros((0, 2)), np.zeros((0, 2))))
    return Loads(points, forces, contact_force, penetration, tuple(loads),
                 tuple(w.node_force for w in loads))


@kernel
def _segments_and_contacts(x, offsets, traction, start, index, tol):
    """All cells' segments (midpoints, lengths, inward unit normals: `geometry.segments`),
    traction forces P_i n_j dGamma_j (Eq 7.4) and, per near pair e = (i, index[e]), the
    mask of i's segments with an end node in contact with the other cell
    (touch[e, :N_i], `contact.contact_segments` of `contact.contact_nodes`)."""
    n_all = x.shape[0]
    mid = np.empty((n_all, 2))
    length = np.empty(n_all)
    normal = np.empty((n_all, 2))
    force = np.empty((n_all, 2))
    width = 0
    for i in range(offsets.shape[0] - 1):
        width = max(width, offsets[i + 1] - offsets[i])
    touch = np.zeros((index.shape[0], width), dtype=np.bool_)
    node = np.zeros(width, dtype=np.bool_)
    for i in range(offsets.shape[0] - 1):
        a, b = offsets[i], offsets[i + 1]
        p = traction[i]
        for j in range(a, b):
            k = j + 1 if j + 1 < b else a
            tx = x[k, 0] - x[j, 0]
            ty = x[k, 1] - x[j, 1]
            le = np.sqrt(tx * tx + ty * ty)
            safe = le if le > 0 else 1.0
            nx = -ty / safe
            ny = tx / safe
            mid[j, 0] = 0.5 * (x[j, 0] + x[k, 0])
            mid[j, 1] = 0.5 * (x[j, 1] + x[k, 1])
            length[j] = le
            normal[j, 0] = nx
            normal[j, 1] = ny
            force[j, 0] = p * nx * le
            force[j, 1] = p * ny * le
        m = b - a
        for e in range(start[i], start[i + 1]):
            other = index[e]
            node[:] = False
            _contact_mask(x[a:b], x[offsets[other]:offsets[other + 1]], tol, node)
            for j in range(m):
                touch[e, j] = node[j] or node[j + 1 if j + 1 < m else 0]
    return mid, length, normal, force, touch


def in_point_order(points: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point forces sorted by point x, y, then force x, y: the load assembled from them
    sums in an order that does not depend on the cells' order in the scenario.

    The permutation of ``np.lexsort`` over those four keys.  When the points' x are
    distinct and finite (every step but a symmetric start: cells in a column of a grid
    have equal x) it is the stable sort of x alone, ~7x cheaper (0.35 against 2.6 ms for
    64 cells' 2560 points, timeit on the 2-core machine); otherwise the lexsort itself.
    """
    x = points[:, 0]
    order = np.argsort(x, kind="stable")
    sx = x[order]
    if not (np.isfinite(sx).all() and (sx[1:] != sx[:-1]).all()):
        order = np.lexsort((forces[:, 1], forces[:, 0], points[:, 1], x))
    return points[order], forces[order]
