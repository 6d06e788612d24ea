"""The membrane's acceptance rule: every accepted polygon is valid by construction.

After the node step of Eq 7.12 with the walls on the nodes (Eq 7.13-7.14,
`step.walled_node_step`), the cells move by their displacements dx so that the new state
is valid: every polygon simple and counter-clockwise with no node turning sharper than
`MAX_TURN` (or its template's angle there) unless it already did (no fold, not even a flat
one that `is_simple` lets pass: two edges doubling back on each other), its edges clear
of the walls (`channel.hold_edges`) and no two cells overlapping.

1. Each node's proposal x_j + f_j dx_j (f_j = 1 first) is clamped to the channel and the
   cell's edges are held off the wall corners (`step.propose`).
2. Cells whose boxes meet are put on shared flat interfaces together (``contacts``, the
   cell-cell contact resolution the caller gives: symmetric, independent of the cells'
   order).
3. The three nodes of a sharpened angle try again with the next fraction f_j of `BACKOFF`
   (1/2, 1/4, 1/8, then 0: the node stays); a cell that is not simple, inverted, not clear
   of the walls or still overlapping another does so with all its nodes (`step.check`).
   When no fraction changes, the failing cells keep their previous polygons (f = 0 for all
   nodes), which were valid, and the others adapt to them; if even that fails the state is
   kept as it is (``Moved.kept_invalid``).

:func:`move` does this for cells that may touch; :func:`move_alone` for cells that touch
none, the node step included, in one compiled pass a cell (`step.step_alone`).  Units: um.
"""
from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from . import step as cell_step
from .cell import Cell
from ..geometry.channel import Channel

__all__ = ["BACKOFF", "MAX_TURN", "Contacts", "Moved", "move", "move_alone"]

#: Fractions of a cell's displacement tried in turn until its new polygon is valid;
#: 0 keeps the previous, valid, polygon (the cell sits the step out).
BACKOFF = (1.0, 0.5, 0.25, 0.125, 0.0)

#: Largest turning angle (deg) a step may create at a node (`geometry.sharpened`), or
#: the template's own angle there if sharper (the cusps of a hypocycloid): a node whose
#: edges would double back (a fold too flat for `is_simple`, a spike) backs off.
MAX_TURN = 150.0


class Contacts(Protocol):
    """The cell-cell contact resolution `move` is given (from the contact layer)."""

    def pairs(self, polygons: list[np.ndarray]) -> list[tuple[int, int]]:
        """The pairs (i, k) of cells whose bounding boxes meet."""

    def resolve(self, polygons: list[np.ndarray], pairs: list[tuple[int, int]],
                fixed: list[bool]) -> list[np.ndarray]:
        """The polygons with every pair on a shared flat interface (`fixed` ones stay)."""

    def overlap(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether polygons a and b overlap."""


class Moved(NamedTuple):
    """The cells' accepted polygons (N_i, 2) um, their corner segments (`hold_edges`),
    the number of cells that needed a smaller displacement, and the number of steps or
    cells whose previous polygons were not valid (kept as they are)."""

    nodes: list[np.ndarray]
    corners: list[np.ndarray | None]
    backed_off: int
    kept_invalid: int


def move(starts: list[np.ndarray], displacements: list[np.ndarray],
         corners: list[np.ndarray | None], templates: list[np.ndarray],
         channel: Channel | None, contacts: Contacts | None = None) -> Moved:
    """Move every cell from its polygon `starts[i]` by `displacements[i]` (both (N_i, 2)
    um) under the acceptance rule of the module docstring; `corners` are the cells'
    corner segments of the previous step, `templates` their templates xhat (the
    turning-angle limit at a cusp), `contacts` None when no two cells can touch.

    A non-finite displacement is applied as it is (no back-off hides it: the caller's
    check of the step stops the run).
    """
    if not all(np.isfinite(dx).all() for dx in displacements):
        return Moved([x + dx for x, dx in zip(starts, displacements)], list(corners), 0, 0)
    n = len(starts)
    last = len(BACKOFF) - 1
    fractions = np.array(BACKOFF)
    levels: list[np.ndarray | None] = [None] * n   # per-node index into BACKOFF, once needed
    proposed, new_corners, faults = _attempt(starts, displacements, corners, templates,
                                             channel, contacts, levels, fractions, last)
    while any(f is not None for f in faults) and (_back_off(levels, faults, starts, last)
                                                  or _keep_previous(levels, faults, starts, last)):
        proposed, new_corners, faults = _attempt(starts, displacements, corners, templates,
                                                 channel, contacts, levels, fractions, last)
    kept_invalid = int(any(f is not None for f in faults))
    return Moved(proposed, new_corners, sum(1 for lv in levels if lv is not None), kept_invalid)


def move_alone(cells: list[Cell], mechanism, grads: list, velocities: list, dt: float,
               sigma_rw: float, noise: str, z: list[np.ndarray], corners: list,
               channel: Channel | None = None, wall_node_force=None, mu_f: float = 0.0) -> Moved:
    """The node step and the acceptance rule for cells that touch no other (one cell, or
    the contact off): `step.step_alone`, one compiled pass a cell, with its arguments per
    cell (grad c, substrate velocity, random-walk block, corner segments, wall force per
    node; the walls' friction coefficient `mu_f`).  A non-finite displacement is applied
    as it is; a non-finite proposal raises ValueError."""
    fractions = np.array(BACKOFF)
    moves = []
    for i, cell in enumerate(cells):
        if channel is None:
            moves.append(cell_step.step_alone(cell, mechanism, grads[i], velocities[i], dt,
                                              sigma_rw, noise, z[i], fractions, MAX_TURN))
        else:
            moves.append(cell_step.step_alone(cell, mechanism, grads[i], velocities[i], dt,
                                              sigma_rw, noise, z[i], fractions, MAX_TURN,
                                              channel, wall_node_force[i], mu_f, corners[i]))
    codes = [m.code for m in moves]
    if cell_step.DX_NOT_FINITE in codes:    # as `move`: no back-off hides it
        return Moved([c.nodes + m.dx for c, m in zip(cells, moves)], list(corners), 0, 0)
    if cell_step.NOT_FINITE in codes:
        raise ValueError("is_simple: node positions must be finite (got NaN or inf)")
    nodes = [c.nodes if m.kept else m.x for c, m in zip(cells, moves)]
    new_corners = [corner if m.kept else m.corner for corner, m in zip(corners, moves)]
    return Moved(nodes, new_corners, sum(m.code != cell_step.FULL for m in moves),
                 sum(m.code == cell_step.KEPT_INVALID for m in moves))


def _attempt(starts, displacements, corners, templates, channel, contacts, levels, fractions,
             last):
    """The proposals at the current back-off levels, after the contact resolution, and
    their faults: per cell None (valid), True (the whole cell fails) or the mask of its
    failing nodes."""
    n = len(starts)
    proposed, new_corners, held = [], [], []
    for i in range(n):
        lv = levels[i]
        if lv is not None and lv.min() == last:
            proposed.append(starts[i])
            new_corners.append(corners[i])
            held.append(True)
            continue
        # constrain_step clamped the full step; a backed-off one is clamped here
        x, corner, ok = cell_step.propose(starts[i], displacements[i], lv, fractions, channel)
        proposed.append(x)
        new_corners.append(corner)
        held.append(ok)
    pairs = []
    if contacts is not None:
        pairs = contacts.pairs(proposed)
        if pairs:
            fixed = [lv is not None and lv.min() == last for lv in levels]
            proposed = contacts.resolve(proposed, pairs, fixed)
    faults: list = [None] * n
    for i in range(n):
        if not held[i]:
            faults[i] = True
            continue
        # simple (the compiled `geometry.is_simple`), counter-clockwise, clear of the walls
        # if the contact moved it; nodes j-1, j, j+1 of a sharpened angle at j
        verdict, grow = cell_step.check(starts[i], proposed[i], templates[i], MAX_TURN,
                                        channel, moved=bool(pairs))
        if verdict == cell_step.BAD_CELL:
            faults[i] = True
        elif verdict == cell_step.BAD_NODES:
            faults[i] = grow
    for i, k in pairs:
        if faults[i] is not True and faults[k] is not True and contacts.overlap(proposed[i],
                                                                                proposed[k]):
            faults[i] = faults[k] = True
    return proposed, new_corners, faults


def _back_off(levels, faults, starts, last) -> bool:
    """The failing nodes (all of a failing cell) to their next level; whether any moved."""
    changed = False
    for i, fault in enumerate(faults):
        if fault is None:
            continue
        lv = levels[i] if levels[i] is not None else np.zeros(len(starts[i]), int)
        whole = fault is True
        if whole and lv.min() == last:
            continue                       # already its previous polygon
        grow = np.ones(len(lv), bool) if whole else fault
        new = np.where(grow, np.minimum(lv + 1, last), lv)
        if not np.array_equal(new, lv):
            changed = True
        levels[i] = new
    return changed


def _keep_previous(levels, faults, starts, last) -> bool:
    """What is left is moved by hold_edges or the contact: the failing cells keep their
    previous polygons, the others adapt to them; whether any cell changed."""
    changed = False
    for i, fault in enumerate(faults):
        if fault is not None and levels[i].min() < last:
            levels[i] = np.full(len(starts[i]), last)
            changed = True
    return changed
