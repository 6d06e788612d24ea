"""Polygon geometry of spring-boundary cells (thesis section 7.2.3; docs/model.md section 1).

A cell boundary is a closed polygon of N nodes stored as a float array ``x`` of shape
``(N, 2)`` in micrometres (um), ordered counter-clockwise (CCW).  Segment ``j`` joins
``x[j]`` and ``x[(j + 1) % N]``.  Every function here is pure and vectorised; the
measures (``area``, ``perimeter``, ``csi``, ``centre``, ``segments``, ``orientation``)
also accept a stack of polygons of equal N, shape ``(..., N, 2)``, and return one value
per polygon.

Quantities (thesis notation):

- A, the cell area (um^2), by the shoelace formula, signed: positive for CCW;
- l, the perimeter (um);
- CSI = 4 pi A / l^2, the cell shape index (dimensionless, 1 for a circle; thesis
  text after Eq 7.9);
- x_c, the cell centre: the mean of the nodes (thesis 7.2, "the centre position of cell
  is determined by the mean of all the positions of the nodal points") -- not the area
  centroid;
- m_j, dGamma_j, n_j: segment midpoints, lengths and unit normals pointing into the
  cell, where the traction point forces of Eq 7.4 act;
- phi, the orientation: the least-squares rotation of Eq 7.11 mapping the template
  offsets onto the current offsets from the centre, B(phi) the rotation of Eq 7.10.
"""
from __future__ import annotations

import math

import numpy as np

from ..support.jit import kernel
from .intersections import _ring_simple, _rings_simple

__all__ = [
    "area",
    "area_perimeter",
    "signed_area",
    "perimeter",
    "csi",
    "centre",
    "segments",
    "orientation",
    "rotation",
    "rotate",
    "wrap_angle",
    "is_ccw",
    "is_simple",
]


def _polygon(x) -> np.ndarray:
    """Return ``x`` as a float array of shape (..., N, 2) with N >= 3, or raise."""
    x = np.asarray(x, dtype=float)
    if x.ndim < 2 or x.shape[-1] != 2 or x.shape[-2] < 3:
        raise ValueError(
            f"a polygon must have shape (..., N, 2) with N >= 3 nodes; got shape {x.shape}"
        )
    return x


def _next(x: np.ndarray) -> np.ndarray:
    """Nodes shifted by one along the node axis: ``x_{j+1 mod N}``.

    The same array as ``np.roll(x, -1, axis=-2)``, built by one concatenation (about a
    sixth of ``np.roll``'s cost on a 40-node cell; these helpers run several times a step).
    """
    return np.concatenate((x[..., 1:, :], x[..., :1, :]), axis=-2)


def _norm2(t: np.ndarray) -> np.ndarray:
    """|t| over the last axis of length 2: sqrt(t_x^2 + t_y^2), as ``np.linalg.norm(t, axis=-1)``."""
    return np.sqrt(t[..., 0] * t[..., 0] + t[..., 1] * t[..., 1])


def area(x) -> np.ndarray | float:
    """Signed area A of a polygon by the shoelace formula (um^2).

    A = 1/2 sum_j (x_j cross x_{j+1}), positive for a counter-clockwise polygon,
    negative for a clockwise one.

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um), in boundary order.

    Returns
    -------
    float or ndarray of shape (...)
        The signed area (um^2) of each polygon.
    """
    x = _polygon(x)
    if x.ndim == 2:                  # one polygon: one compiled pass
        return np.float64(_area_perimeter(np.ascontiguousarray(x))[0])
    y = _next(x)
    a = 0.5 * np.sum(x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0], axis=-1)
    return a[()] if np.ndim(a) == 0 else a


@kernel
def _area_perimeter(x):
    """(signed shoelace area, perimeter) of one polygon x (N, 2), one pass."""
    n = x.shape[0]
    a = 0.0
    p = 0.0
    for j in range(n):
        k = j + 1 if j + 1 < n else 0
        a += x[j, 0] * x[k, 1] - x[j, 1] * x[k, 0]
        dx = x[k, 0] - x[j, 0]
        dy = x[k, 1] - x[j, 1]
        p += math.sqrt(dx * dx + dy * dy)
    return 0.5 * a, p


signed_area = area
"""Alias of :func:`area` (the shoelace area is signed: positive for CCW)."""


def perimeter(x) -> np.ndarray | float:
    """Perimeter l of a closed polygon (um): the sum of its N segment lengths.

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um).

    Returns
    -------
    float or ndarray of shape (...)
        l(dOmega_C) in um.
    """
    x = _polygon(x)
    if x.ndim == 2:
        return np.float64(_area_perimeter(np.ascontiguousarray(x))[1])
    p = np.sum(_norm2(_next(x) - x), axis=-1)
    return p[()] if np.ndim(p) == 0 else p


def csi(x) -> np.ndarray | float:
    """Cell shape index CSI = 4 pi A / l^2 (dimensionless; thesis text after Eq 7.9).

    1 for a circle; a regular N-gon has (pi/N)/tan(pi/N) < 1, and by the discrete
    isoperimetric inequality no N-gon exceeds that value.  Signed like :func:`area`.

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um), counter-clockwise.

    Returns
    -------
    float or ndarray of shape (...)
    """
    a, p = area_perimeter(x)
    return 4.0 * np.pi * a / p ** 2


def area_perimeter(x) -> tuple:
    """(A, l): the signed area (um^2) and the perimeter (um) of ``x`` (..., N, 2) in one pass.

    The same values as :func:`area` and :func:`perimeter` (identical arithmetic), for
    callers that need both (the shape factor of Eq 7.12's mobility, the CSI).
    """
    x = _polygon(x)
    if x.ndim == 2:
        a, p = _area_perimeter(np.ascontiguousarray(x))
        return np.float64(a), np.float64(p)
    y = _next(x)
    a = 0.5 * np.sum(x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0], axis=-1)
    p = np.sum(_norm2(y - x), axis=-1)
    return (a[()] if np.ndim(a) == 0 else a), (p[()] if np.ndim(p) == 0 else p)


def centre(x) -> np.ndarray:
    """Cell centre x_c: the mean of the boundary nodes (um; thesis section 7.2).

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um).

    Returns
    -------
    ndarray of shape (..., 2)
    """
    x = _polygon(x)
    return x.sum(axis=-2) / x.shape[-2]  # (the same arithmetic as x.mean(axis=-2))


def segments(x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoints, lengths and inward unit normals of the polygon's segments (Eq 7.4).

    Segment j joins x_j and x_{j+1 mod N}.  For a counter-clockwise polygon the inward
    normal is the unit tangent turned by +90 degrees, n_j = (-t_y, t_x)/|t|, which points
    into the cell (towards its centre for a convex cell).  For a clockwise polygon the
    same formula points outwards.

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um), counter-clockwise.

    Returns
    -------
    midpoints : ndarray, shape (..., N, 2)
        m_j = (x_j + x_{j+1}) / 2 (um), where the traction forces act.
    lengths : ndarray, shape (..., N)
        dGamma_j = |x_{j+1} - x_j| (um).
    normals : ndarray, shape (..., N, 2)
        Unit inward normals n_j (dimensionless).  A zero-length segment (two coincident
        nodes) has no direction and gets the zero vector, so a force P n_j dGamma_j on it is
        zero rather than NaN.
    """
    x = _polygon(x)
    y = _next(x)
    t = y - x
    lengths = _norm2(t)
    safe = np.where(lengths > 0, lengths, 1.0)
    normals = np.empty_like(t)
    normals[..., 0] = -t[..., 1]
    normals[..., 1] = t[..., 0]
    normals /= safe[..., None]
    return 0.5 * (x + y), lengths, normals


def rotation(phi) -> np.ndarray:
    """Rotation matrix B(phi) of Eq 7.10, [[cos, -sin], [sin, cos]].

    Parameters
    ----------
    phi : float or array_like of shape (...)
        Angle (rad), counter-clockwise positive.

    Returns
    -------
    ndarray of shape (2, 2) or (..., 2, 2)
    """
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    b = np.empty(phi.shape + (2, 2))
    b[..., 0, 0], b[..., 0, 1], b[..., 1, 0], b[..., 1, 1] = c, -s, s, c
    return b


def rotate(points, phi) -> np.ndarray:
    """Rotate points (rows) about the origin by phi: returns B(phi) p for each row p.

    Parameters
    ----------
    points : array_like, shape (..., N, 2)
        Offsets (um).
    phi : float or array_like broadcastable to ``points.shape[:-2]``
        Angle (rad).
    """
    points = np.asarray(points, dtype=float)
    b = rotation(phi)
    return np.einsum("...ik,...nk->...ni", b, points)


def orientation(xhat, x) -> np.ndarray | float:
    """Least-squares orientation phi of a cell (Eq 7.11, closed form; rad).

    phi minimises sum_j |B(phi) xhat_j - y_j|^2 with y_j = x_j - x_c the current offsets
    from the centre.  Expanding, the minimiser maximises cos(phi) D + sin(phi) C with
    D = sum_j xhat_j . y_j and C = sum_j xhat_j cross y_j, hence

        phi = atan2(C, D)   in (-pi, pi].

    The thesis states the argmin over [0, 2 pi); the two agree modulo 2 pi.  No
    numerical minimiser is used.  Translation of ``x`` does not change phi.

    Parameters
    ----------
    xhat : array_like, shape (..., N, 2)
        Template offsets from the centre (um), in the cell's own frame; centred on 0.
    x : array_like, shape (..., N, 2)
        Current node positions (um), same N; stacks broadcast against ``xhat``.

    Returns
    -------
    float or ndarray of shape (...)
        The rotation angle (rad) taking the template into the current shape.
    """
    xhat, x = np.broadcast_arrays(_polygon(xhat), _polygon(x))
    shape = x.shape[:-2]
    n = x.shape[-2]
    phi = np.empty(shape)
    _orientations(np.ascontiguousarray(x.reshape(-1, n, 2)),
                  np.ascontiguousarray(xhat.reshape(-1, n, 2)), phi.reshape(-1))
    return phi[()] if np.ndim(phi) == 0 else phi


@kernel(inline=True)
def _rotate(cs, sn, px, py):
    """B(phi) p (Eq 7.10) of one point p = (px, py), cs = cos phi, sn = sin phi."""
    return cs * px - sn * py, sn * px + cs * py


@kernel
def _node_mean(x):
    """(x_c, y_c): the mean of the nodes x (N, 2)."""
    cx = 0.0
    cy = 0.0
    for j in range(x.shape[0]):
        cx += x[j, 0]
        cy += x[j, 1]
    return cx / x.shape[0], cy / x.shape[0]


@kernel
def _centre_orientation(x, xhat):
    """(x_c, y_c, phi): the node mean of x (N, 2) and the orientation of Eq 7.11 of the
    template xhat (N, 2) onto it (:func:`orientation`)."""
    cx, cy = _node_mean(x)
    d = 0.0
    c = 0.0
    for j in range(x.shape[0]):
        yx = x[j, 0] - cx
        yy = x[j, 1] - cy
        d += xhat[j, 0] * yx + xhat[j, 1] * yy
        c += xhat[j, 0] * yy - xhat[j, 1] * yx
    return cx, cy, math.atan2(c, d)


@kernel
def _orientations(x, xhat, out):
    """out[k] = phi of polygon k of the stacks x, xhat (K, N, 2) (Eq 7.11)."""
    for k in range(x.shape[0]):
        out[k] = _centre_orientation(x[k], xhat[k])[2]


def wrap_angle(phi) -> np.ndarray | float:
    """Map angles (rad) to the interval [-pi, pi); used to compare angles modulo 2 pi."""
    w = np.mod(np.asarray(phi, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return w[()] if np.ndim(w) == 0 else w


def is_ccw(x) -> np.ndarray | bool:
    """True where the polygon is counter-clockwise (positive signed area)."""
    return area(x) > 0.0


def is_simple(x) -> np.ndarray | bool:
    """True where the closed polygon has no self-intersection (shapely ``is_simple``).

    The boundary is tested as a closed ring: non-adjacent segments must not touch and
    adjacent ones meet only at their shared node.  Orientation is not checked; combine
    with :func:`is_ccw` for a valid cell boundary.

    The test is shapely's (GEOS 3.10+ ``IsSimpleOp`` on the ``LinearRing`` of ``x``)
    re-implemented in a compiled kernel, with the same answer in every case:

    * repeated consecutive nodes (zero-length segments, also x_{N-1} = x_0) are dropped
      first; a ring that collapses to one point is simple, one with two distinct points
      (A-B-A) is not (its two segments overlap);
    * two segments sharing a point are a self-intersection unless they are neighbours
      along the ring meeting only at their common node (a node of the ring touching
      another segment or another node, a collinear overlap, a spike doubling back);
    * orientations use GEOS's predicate (a floating-point filter, then double-double
      arithmetic), so nearly degenerate configurations get the same answer too.

    Every segment pair whose bounding boxes overlap is tested (a sweep in x for more
    than 48 segments): ~1 us for a 40-node cell and ~3 us for 100 nodes, against
    ~5-6 us for the call to shapely.

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um), N >= 3, finite (a non-finite node raises ValueError; shapely
        raises a GEOSException there).

    Returns
    -------
    bool or ndarray of bool, shape (...)
    """
    x = _polygon(x)
    if x.ndim == 2:
        code = _ring_simple(x)
        if code < 0:
            raise ValueError(_NOT_FINITE)
        return code > 0
    codes = _rings_simple(np.ascontiguousarray(x.reshape(-1, x.shape[-2], 2)))
    if codes.size and codes.min() < 0:
        raise ValueError(_NOT_FINITE)
    return (codes > 0).reshape(x.shape[:-2])


_NOT_FINITE = "is_simple: node positions must be finite (got NaN or inf)"


def extent(x) -> np.ndarray:
    """One pass over a polygon's nodes x (N, 2) (um): ``[x_min, y_min, x_max, y_max,
    signed area, centre x, centre y]`` (the values of min/max, :func:`area` and
    :func:`centre` up to rounding; NaN or inf in x reach the area and the bounds)."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty(7)
    _extent(x, out)
    return out


@kernel
def _extent(x, out):
    n = x.shape[0]
    x0 = x1 = x[0, 0]
    y0 = y1 = x[0, 1]
    a = 0.0
    sx = 0.0
    sy = 0.0
    for j in range(n):
        k = j + 1 if j + 1 < n else 0
        px, py = x[j, 0], x[j, 1]
        x0, x1 = min(x0, px), max(x1, px)
        y0, y1 = min(y0, py), max(y1, py)
        a += px * x[k, 1] - py * x[k, 0]
        sx += px
        sy += py
    out[0], out[1], out[2], out[3] = x0, y0, x1, y1
    out[4] = 0.5 * a
    out[5] = sx / n
    out[6] = sy / n



def turning_angles(x) -> np.ndarray:
    """Turning angle (rad) at each node of a polygon x (N, 2): the signed angle from edge
    (j-1, j) to edge (j, j+1), in (-pi, pi]; positive turns left (convex for a
    counter-clockwise polygon), near +-pi where the boundary doubles back."""
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty(x.shape[0])
    _turning(x, out)
    return out


def sharpened(before, after, max_turn_deg: float, template=None) -> np.ndarray:
    """Nodes where a move before -> after (both (N, 2), um) makes the turning angle
    sharper in magnitude than it was and than ``max_turn_deg`` (deg), or, with a
    ``template`` (N, 2) (the cell's equilibrium shape, whose cusps may be sharper: a
    hypocycloid), than the template's own angle at that node if that is larger: bool (N,)."""
    before = np.ascontiguousarray(before, dtype=float)
    after = np.ascontiguousarray(after, dtype=float)
    tmpl = before if template is None else np.ascontiguousarray(template, dtype=float)
    out = np.empty(before.shape[0], dtype=np.bool_)
    _sharpened(before, after, tmpl, math.radians(max_turn_deg), template is not None, out)
    return out


@kernel
def _turn_at(x, j):
    n = x.shape[0]
    h = j - 1 if j > 0 else n - 1
    k = j + 1 if j + 1 < n else 0
    ax = x[j, 0] - x[h, 0]
    ay = x[j, 1] - x[h, 1]
    bx = x[k, 0] - x[j, 0]
    by = x[k, 1] - x[j, 1]
    return math.atan2(ax * by - ay * bx, ax * bx + ay * by)


@kernel
def _sharpened(a, b, tmpl, limit, use_template, out):
    for j in range(a.shape[0]):
        tb = abs(_turn_at(b, j))
        lim = limit
        if use_template:
            lim = max(lim, abs(_turn_at(tmpl, j)))
        out[j] = tb > lim and tb > abs(_turn_at(a, j))


@kernel
def _turning(x, out):
    for j in range(x.shape[0]):
        out[j] = _turn_at(x, j)

