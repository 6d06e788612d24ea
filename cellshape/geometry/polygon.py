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


# ---------------------------------------------------------------- is_simple kernels
# A port of GEOS's IsSimpleOp for one LinearRing (RepeatedPointRemover, LineIntersector,
# CGAlgorithmsDD::orientationIndex with its filter and DD arithmetic), operation by
# operation so that rounding is the same: no fused multiply-adds (numba does not contract
# without fastmath), no reassociation.

_DD_SPLIT = 134217729.0   # 2^27 + 1 (Dekker's split, as GEOS's DD)


@kernel
def _sign(v: float) -> int:
    if v < 0.0:
        return -1
    if v > 0.0:
        return 1
    return 0


@kernel
def _dd_add(hi, lo, yhi, ylo):
    """GEOS DD::selfAdd(yhi, ylo): (hi, lo) + (yhi, ylo) in double-double."""
    S = hi + yhi
    T = lo + ylo
    e = S - hi
    f = T - lo
    s = S - e
    t = T - f
    s = (yhi - e) + (hi - s)
    t = (ylo - f) + (lo - t)
    e = s + T
    H = S + e
    h = e + (S - H)
    e = t + h
    zhi = H + e
    zlo = e + (H - zhi)
    return zhi, zlo


@kernel
def _dd_mul(hi, lo, yhi, ylo):
    """GEOS DD::selfMultiply(yhi, ylo): (hi, lo) * (yhi, ylo) in double-double."""
    C = _DD_SPLIT * hi
    hx = C - hi
    c = _DD_SPLIT * yhi
    hx = C - hx
    tx = hi - hx
    hy = c - yhi
    C = hi * yhi
    hy = c - hy
    ty = yhi - hy
    c = ((((hx * hy - C) + hx * ty) + tx * hy) + tx * ty) + (hi * ylo + lo * yhi)
    zhi = C + c
    hx = C - zhi
    zlo = c + hx
    return zhi, zlo


@kernel
def _orientation(p1x, p1y, p2x, p2y, qx, qy) -> int:
    """GEOS Orientation::index(p1, p2, q): +1 left of p1->p2, -1 right, 0 collinear."""
    # CGAlgorithmsDD::orientationIndexFilter (Shewchuk's error bound)
    detleft = (p1x - qx) * (p2y - qy)
    detright = (p1y - qy) * (p2x - qx)
    det = detleft - detright
    if detleft > 0.0:
        if detright <= 0.0:
            return _sign(det)
        detsum = detleft + detright
    elif detleft < 0.0:
        if detright >= 0.0:
            return _sign(det)
        detsum = -detleft - detright
    else:
        return _sign(det)
    errbound = 1e-15 * detsum
    if det >= errbound or -det >= errbound:
        return _sign(det)
    # double-double determinant of (p2 - p1, q - p2)
    dx1h, dx1l = _dd_add(p2x, 0.0, -p1x, 0.0)
    dy1h, dy1l = _dd_add(p2y, 0.0, -p1y, 0.0)
    dx2h, dx2l = _dd_add(qx, 0.0, -p2x, 0.0)
    dy2h, dy2l = _dd_add(qy, 0.0, -p2y, 0.0)
    ah, al = _dd_mul(dx1h, dx1l, dy2h, dy2l)
    bh, bl = _dd_mul(dy1h, dy1l, dx2h, dx2l)
    dh, dl = _dd_add(ah, al, -bh, -bl)
    if dh < 0.0 or (dh == 0.0 and dl < 0.0):
        return -1
    if dh > 0.0 or (dh == 0.0 and dl > 0.0):
        return 1
    return 0


@kernel
def _in_box(ax, ay, bx, by, qx, qy) -> bool:
    """q in the closed bounding box of a-b (GEOS Envelope::intersects(p1, p2, q))."""
    return (min(ax, bx) <= qx <= max(ax, bx)) and (min(ay, by) <= qy <= max(ay, by))


@kernel
def _pair_breaks(px, py, i, j, m) -> bool:
    """True if segments i and j of the ring (px, py) of m segments make it non-simple.

    GEOS's NonSimpleIntersectionFinder::findIntersection with LineIntersector: an
    intersection in the interior of either segment, a collinear overlap, or a shared
    node of non-neighbours other than the ring's closing point.
    """
    p1x, p1y, p2x, p2y = px[i], py[i], px[i + 1], py[i + 1]
    q1x, q1y, q2x, q2y = px[j], py[j], px[j + 1], py[j + 1]
    pq2 = _orientation(p1x, p1y, p2x, p2y, q2x, q2y)
    if j == i + 1 and pq2 != 0:
        return False        # neighbours at a turn: they share only their node (q1 = p2)
    pq1 = _orientation(p1x, p1y, p2x, p2y, q1x, q1y)
    if (pq1 > 0 and pq2 > 0) or (pq1 < 0 and pq2 < 0):
        return False
    qp1 = _orientation(q1x, q1y, q2x, q2y, p1x, p1y)
    qp2 = _orientation(q1x, q1y, q2x, q2y, p2x, p2y)
    if (qp1 > 0 and qp2 > 0) or (qp1 < 0 and qp2 < 0):
        return False
    if pq1 == 0 and pq2 == 0 and qp1 == 0 and qp2 == 0:
        # LineIntersector::computeCollinearIntersection
        q1p = _in_box(p1x, p1y, p2x, p2y, q1x, q1y)
        q2p = _in_box(p1x, p1y, p2x, p2y, q2x, q2y)
        p1q = _in_box(q1x, q1y, q2x, q2y, p1x, p1y)
        p2q = _in_box(q1x, q1y, q2x, q2y, p2x, p2y)
        if (q1p and q2p) or (p1q and p2q):
            return True                                   # overlap: two points
        if q1p and p1q:
            ix, iy = q1x, q1y
            point = q1x == p1x and q1y == p1y and not q2p and not p2q
        elif q1p and p2q:
            ix, iy = q1x, q1y
            point = q1x == p2x and q1y == p2y and not q2p and not p1q
        elif q2p and p1q:
            ix, iy = q2x, q2y
            point = q2x == p1x and q2y == p1y and not q1p and not p2q
        elif q2p and p2q:
            ix, iy = q2x, q2y
            point = q2x == p2x and q2y == p2y and not q1p and not p1q
        else:
            return False
        if not point:
            return True
    elif pq1 == 0 or pq2 == 0 or qp1 == 0 or qp2 == 0:
        # an endpoint of one segment lies on the other: it is the intersection point
        if (p1x == q1x and p1y == q1y) or (p1x == q2x and p1y == q2y):
            ix, iy = p1x, p1y
        elif (p2x == q1x and p2y == q1y) or (p2x == q2x and p2y == q2y):
            ix, iy = p2x, p2y
        elif pq1 == 0:
            ix, iy = q1x, q1y
        elif pq2 == 0:
            ix, iy = q2x, q2y
        elif qp1 == 0:
            ix, iy = p1x, p1y
        else:
            ix, iy = p2x, p2y
    else:
        return True                                       # a proper crossing
    at_p1 = ix == p1x and iy == p1y
    at_q1 = ix == q1x and iy == q1y
    on_p = at_p1 or (ix == p2x and iy == p2y)
    on_q = at_q1 or (ix == q2x and iy == q2y)
    if not (on_p and on_q):
        return True                                       # in a segment's interior
    if j - i <= 1:
        return False                                      # neighbours at their node
    # a node shared by non-neighbours: simple only at the ring's closing point
    end_i = (i == 0) if at_p1 else (i == m - 1)
    end_j = (j == 0) if at_q1 else (j == m - 1)
    return not (end_i and end_j)


@kernel
def _boxes_meet(box, i, j) -> bool:
    """The closed bounding boxes of segments i and j (rows of box) intersect."""
    return not (box[i, 0] > box[j, 1] or box[i, 1] < box[j, 0]
                or box[i, 2] > box[j, 3] or box[i, 3] < box[j, 2])


#: Below this many segments every pair is tried (bounding boxes first); above it the
#: segments are swept in order of their smallest x (the sort pays off from ~50 on).
_SWEEP_FROM = 48


@kernel
def _ring_simple(x) -> int:
    """One ring x (N, 2): 1 simple, 0 self-intersecting, -1 a non-finite node.

    The pairs tried are those whose bounding boxes overlap: all pairs for small rings,
    for larger ones a sweep over the segments sorted by smallest x (O(N log N) for a
    cell-like ring).
    """
    n = x.shape[0]
    for a in range(n):
        if not (np.isfinite(x[a, 0]) and np.isfinite(x[a, 1])):
            return -1
    # the closed ring x_0 .. x_{N-1}, x_0 without repeated consecutive points
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    px[0] = x[0, 0]
    py[0] = x[0, 1]
    cnt = 1
    for a in range(1, n + 1):
        b = a if a < n else 0
        vx, vy = x[b, 0], x[b, 1]
        if vx != px[cnt - 1] or vy != py[cnt - 1]:
            px[cnt] = vx
            py[cnt] = vy
            cnt += 1
    m = cnt - 1                                           # segments
    box = np.empty((m, 4))                                # x min, x max, y min, y max
    for s in range(m):
        box[s, 0] = min(px[s], px[s + 1])
        box[s, 1] = max(px[s], px[s + 1])
        box[s, 2] = min(py[s], py[s + 1])
        box[s, 3] = max(py[s], py[s + 1])
    if m <= _SWEEP_FROM:
        for i in range(m):
            for j in range(i + 1, m):
                if _boxes_meet(box, i, j) and _pair_breaks(px, py, i, j, m):
                    return 0
        return 1
    order = np.argsort(box[:, 0])
    for a in range(m):
        i = order[a]
        for b in range(a + 1, m):
            j = order[b]
            if box[j, 0] > box[i, 1]:
                break                                     # no later segment reaches i in x
            if _boxes_meet(box, i, j) and _pair_breaks(px, py, min(i, j), max(i, j), m):
                return 0
    return 1


@kernel
def _rings_simple(x):
    """`_ring_simple` of each ring of a stack x (K, N, 2), as int8 (K,)."""
    out = np.empty(x.shape[0], dtype=np.int8)
    for r in range(x.shape[0]):
        out[r] = _ring_simple(x[r])
    return out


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

