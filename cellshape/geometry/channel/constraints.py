"""The walls on the nodes and on the edges: one constrained step (Eq 7.13-7.14),
edges held off the wall corners, the corner segments, the clear-of-walls test.

Units: um; forces per membrane length kg/min^2.
"""
from __future__ import annotations

import numpy as np

from ...support.tolerances import WALL_CLEAR_TOL, WALL_CONTACT_TOL
from .kernels import _constrain_kernel, _corner_scan, _edges_clear_kernel, _hold_edges_kernel
from .profile import Channel, _points


def constrain_step(channel: Channel, x, dx, forces_mag, mu_f,
                   tol: float = WALL_CONTACT_TOL, corner=None) -> np.ndarray:
    """Apply the microtube wall to one Euler-Maruyama step (Eq 7.13-7.14, docs/model.md s.2).

    For nodes in contact with a wall at the start of the step (:func:`in_contact`):

    1. Eq 7.13: remove the normal component of dx when it points into the wall,
       dx <- dx - (dx . n_ob) n_ob if dx . n_ob > 0 (motion away from the wall is kept);
    2. Eq 7.14: friction, dx <- dx - min(1, mu_f |f_j|) (dx . tau) tau, tau = e_x.

    Then every node whose end point x + dx lies in the channel is clamped to
    |y - y_axis| <= w(x_new)/2, the width at its *new* x: a node crossing into a narrower
    section, or from the reservoir into the mouth, is squeezed, never blocked in x.
    Nodes whose end point is in the reservoir or past the exit move freely.

    Parameters
    ----------
    channel : Channel
    x : (n, 2) array
        Node positions at the start of the step (um).
    dx : (n, 2) array
        Unconstrained displacements (um).
    forces_mag : (n,) array or float
        |f_j|, the node's repelling force on the wall per unit membrane length
        (kg/min^2, like the traction P): :attr:`WallLoad.node_force` (the module
        docstring says why the per-length force and not the lumped point force).
    mu_f : float or (n,) array
        Friction coefficient (thesis Table 7.1: 0.03).
    tol : float
        Contact tolerance (um).
    corner : (n,) bool array, optional
        Segments j (nodes j, j+1) resting on a wall corner at the start of the step
        (:func:`hold_edges`).  Their end nodes feel the friction of Eq 7.14 (the wall
        touches the membrane between them); Eq 7.13 is not applied to them (they are off
        the wall, the corner holds the edge, and :func:`hold_edges` keeps it so).

    Returns
    -------
    (n, 2) array
        The constrained displacement; x + result never lies inside a wall (its
        edges may still cut a corner: :func:`hold_edges` takes care of those).

    One compiled pass over the nodes (:func:`_constrain_kernel`), with the arithmetic of
    the numpy statement ``channel_constrain_step`` of tests/oracle_walls.py.
    """
    x = np.ascontiguousarray(_points(x))
    dx = np.array(dx, dtype=float, order="C")
    if dx.shape != x.shape:
        raise ValueError(f"dx shape {dx.shape} differs from x shape {x.shape}")
    n = x.shape[0]
    _constrain_kernel(x, dx, _per_node(forces_mag, n, "forces_mag"), _per_node(mu_f, n, "mu_f"),
                      float(channel.y_axis), float(tol), channel._edges, channel._half_pad,
                      channel._half_pad_end, _corner_mask(corner, n))
    return dx


def _per_node(a, n: int, name: str) -> np.ndarray:
    """``a`` (a scalar or an array broadcastable to (n,)) as a contiguous float array of
    length 1 or n, for a kernel that reads entry ``j`` or entry 0."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 0:
        return a.reshape(1)
    if a.ndim == 1 and (a.shape[0] == 1 or a.shape[0] == n):
        return np.ascontiguousarray(a)
    raise ValueError(f"{name} of shape {a.shape} does not broadcast to the {n} nodes")


def _corner_mask(corner, n: int) -> np.ndarray:
    """The corner-segment mask as a contiguous bool array of length n (False if None)."""
    if corner is None:
        return np.zeros(n, dtype=np.bool_)
    corner = np.ascontiguousarray(corner, dtype=np.bool_)
    if corner.shape != (n,):
        raise ValueError(f"corner mask of shape {corner.shape}, expected ({n},)")
    return corner


def hold_edges(channel: Channel, x, max_sweeps: int = 64,
               tol: float = WALL_CONTACT_TOL) -> tuple[np.ndarray, np.ndarray, bool]:
    """Keep a polygon's *edges*, not only its nodes, out of the wall solids (docs/model.md s.2).

    The free region at abscissa x is the interval |y - y_axis| <= w(x)/2, w piecewise
    constant between the section boundaries x_k (inf outside the channel).  With both
    end nodes of an edge (a, b) in it (:func:`clamp`), the edge lies in it unless it
    crosses a boundary x_k strictly between x_a and x_b farther than h_k =
    min(w_left, w_right)/2 from the axis: it cuts the wall corner there.  A cut by delta
    at parameter s along the edge (s = 0 at a) is removed exactly by moving the end node
    on the wider side of x_k towards the axis (along the wall normal -n_ob = -+e_y),

        d_b = delta / s   (a in the narrower section),   d_a = delta / (1 - s)   (b in it),

    which pivots the edge about the narrower-section node onto the corner
    ("corner-to-edge contact").  The node in the narrower section stays: that section's
    walls hold it, and moving it towards the axis (the least-norm lever rule d_a = delta
    (1 - s)/q, d_b = delta s/q, q = (1 - s)^2 + s^2, measured and rejected) pushes it
    across a gap a few um wide into the cell's own far side, so the polygon folds and
    the whole cell must sit the step out.  Each moved node is clamped into its own
    section's interval again, and the sweep over the edges is repeated until no edge
    cuts a corner.

    Parameters
    ----------
    x : (N, 2) array
        Polygon nodes (um), each in the free region.
    max_sweeps : int
        Sweeps over the edges before giving up.

    Returns
    -------
    (x_new (N, 2), corner (N,) bool, held)
        The moved nodes; the segments j (nodes j, j+1) that rest on a corner (within
        ``tol`` of it, or moved onto it), which count as wall contact for Eq 7.8/7.14;
        and whether every edge is clear of the walls (False only if ``max_sweeps`` did
        not suffice: the caller then must not accept x_new).
    """
    x = np.array(_points(x), dtype=float, order="C")
    corner = np.zeros(x.shape[0], dtype=np.bool_)
    held = _hold_edges_kernel(x, corner, float(channel.y_axis), float(tol), channel._edges,
                              channel._half_pad, channel._half_pad_end, int(max_sweeps))
    return x, corner, bool(held)


def corner_segments(channel: Channel, x, tol: float = WALL_CONTACT_TOL) -> np.ndarray:
    """Segments j (nodes j, j+1) of polygon x (N, 2) that cross a section boundary within
    ``tol`` (um) of its wall corner or beyond it: bool (N,)."""
    x = np.ascontiguousarray(_points(x), dtype=float)
    corner = np.zeros(x.shape[0], dtype=np.bool_)
    _corner_scan(x, corner, float(channel.y_axis), float(tol), channel._edges,
                 channel._half_pad, channel._half_pad_end)
    return corner


def edges_clear(channel: Channel, x, tol: float = WALL_CLEAR_TOL) -> bool:
    """True if every node and every edge of polygon x (N, 2) lies in the free region
    (up to ``tol`` um): no part of the polygon inside a wall solid."""
    x = np.ascontiguousarray(_points(x), dtype=float)
    return bool(_edges_clear_kernel(x, float(channel.y_axis), float(tol), channel._edges,
                                    channel._half_pad, channel._half_pad_end))
