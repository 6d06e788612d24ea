"""The simple-polygon test of a cell's boundary (:func:`cellshape.geometry.polygon.is_simple`):
compiled kernels, a port of GEOS's ``IsSimpleOp`` for one ring.

:func:`_ring_simple` tests a ring x (N, 2) (1 simple, 0 not, -1 a non-finite node),
:func:`_rings_simple` a stack of rings; the segment pairs whose bounding boxes overlap are
tested with GEOS's orientation predicate (a floating-point filter, then double-double
arithmetic).  Units: um.
"""
from __future__ import annotations

import numpy as np

from ..support.jit import kernel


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
