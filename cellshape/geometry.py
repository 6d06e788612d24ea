"""Polygon geometry of spring-boundary cells (thesis section 7.2.3; MODEL.md section 1).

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

import numpy as np
import shapely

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
    y = _next(x)
    a = 0.5 * np.sum(x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0], axis=-1)
    return a[()] if np.ndim(a) == 0 else a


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
    xhat = _polygon(xhat)
    x = _polygon(x)
    y = x - x.sum(axis=-2, keepdims=True) / x.shape[-2]
    d = np.sum(xhat[..., 0] * y[..., 0] + xhat[..., 1] * y[..., 1], axis=-1)
    c = np.sum(xhat[..., 0] * y[..., 1] - xhat[..., 1] * y[..., 0], axis=-1)
    phi = np.arctan2(c, d)
    return phi[()] if np.ndim(phi) == 0 else phi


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

    Parameters
    ----------
    x : array_like, shape (..., N, 2)
        Node positions (um).

    Returns
    -------
    bool or ndarray of bool, shape (...)
    """
    x = _polygon(x)
    rings = shapely.linearrings(x)
    out = shapely.is_simple(rings)
    return bool(out) if np.ndim(out) == 0 else out
