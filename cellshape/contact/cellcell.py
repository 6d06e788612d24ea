"""Cell-cell contact: non-intersection, contact segments and Hertz repulsion (Eq 7.5-7.7, 7.13).

Decisions (docs/model.md sections 2-3):
- Eq 7.13 for two cells, resolved for both together (`resolve_contacts`): every cell's
  move is proposed first; a pair whose proposed polygons intersect is put on a shared
  flat interface, the line L perpendicular to the line of centres at the weighted middle
  of the overlap along it (`interface`: the softer cell, larger (1-nu^2)/E_c, gives
  more), each cell's nodes beyond L projected onto L on its own side (`resolve_pair`).
  Each cell then lies in its own half-plane, so the pair cannot overlap, and the face is
  straight.  Where both cells push equally, L stays where it was and the interface nodes
  lose exactly their motion into the other cell, which is Eq 7.13 with n_ob = -u; where
  one pushes harder the interface moves.  Both cells are treated alike from the same
  input (Jacobi), so the result does not depend on the cells' order in the file.  The
  caller (`cells.membrane.move`) checks the result and backs off what still overlaps
  (the rule this replaced and its measurements: docs/decisions/model.md, "Contact").
- A boundary segment of cell i is *in contact* with cell k when one of its end nodes lies
  within `CELL_CONTACT_TOL` of cell k's polygon (the interface leaves the two cells'
  nodes 2 `INTERFACE_GAP` apart, far below it).
- The repelling force of cell i on those segments is Q n_j dGamma_j outward, with
  Q = (pi/4) d E* / |l_m| (Eq 7.7), |l_m| the total length of i's contact segments, d the
  penetration depth of the two equilibrium shapes placed at the current centres and
  orientations, measured along the line of centres, and 1/E* = (1-nu_i^2)/E_i +
  (1-nu_k^2)/E_k (Eq 7.6).  The total repelling force of cell i is then (pi/4) d E*.
  The law itself (E*, the compliances, Q) is :mod:`cellshape.contact.law`.
"""
from __future__ import annotations

import numpy as np
import shapely

from ..support.jit import kernel
from ..support.tolerances import CELL_CONTACT_TOL, OVERLAP_AREA_TOL


def _next(x: np.ndarray) -> np.ndarray:
    """Rows shifted by one, ``x[(j + 1) % M]`` (``np.roll(x, -1, axis=0)``, cheaper)."""
    return np.concatenate((x[1:], x[:1]))


def boxes(nodes: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Bounding boxes (n, 2, 2) of the cells whose nodes are rows offsets[i]:offsets[i+1]
    of `nodes` (um): [i, 0] = (x_min, y_min), [i, 1] = the maxima (one compiled pass)."""
    box = np.empty((len(offsets) - 1, 2, 2))
    _boxes(np.ascontiguousarray(nodes, dtype=float), np.asarray(offsets, dtype=np.int64), box)
    return box


@kernel
def _boxes(x, offsets, box):
    for i in range(offsets.shape[0] - 1):
        lo0 = hi0 = x[offsets[i], 0]
        lo1 = hi1 = x[offsets[i], 1]
        for j in range(offsets[i] + 1, offsets[i + 1]):
            lo0 = min(lo0, x[j, 0])
            hi0 = max(hi0, x[j, 0])
            lo1 = min(lo1, x[j, 1])
            hi1 = max(hi1, x[j, 1])
        box[i, 0, 0] = lo0
        box[i, 0, 1] = lo1
        box[i, 1, 0] = hi0
        box[i, 1, 1] = hi1


def box_neighbours(box: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray]:
    """For each cell i, the other cells k whose bounding box, grown by pad (um), meets its
    own, as compressed rows: k in ``index[start[i]:start[i+1]]``, ascending.

    box (n, 2, 2): [i, 0] = (x_min, y_min), [i, 1] = the maxima (um).  Found by a sweep
    over the boxes sorted by x_min (sort and prune): each box is compared only with the
    boxes that start before it ends in x, so n cells spread over a domain cost
    O(n log n + pairs), not n^2 tests.  The test of a pair is the same comparisons as
    ``lo_i - pad <= hi_k and lo_k - pad <= hi_i`` in x and y.
    """
    box = np.ascontiguousarray(box, dtype=float)
    n = len(box)
    order = np.argsort(box[:, 0, 0], kind="stable")
    start = np.zeros(n + 1, dtype=np.int64)
    pairs = _sweep(box, order.astype(np.int64), float(pad))
    index = _rows(pairs, n, start)
    return start, index


@kernel
def _sweep(box, order, pad):
    """The pairs (i, k) (each once, as rows of an (m, 2) array) whose padded boxes meet."""
    n = order.shape[0]
    cap = 4 * n + 4
    out = np.empty((cap, 2), dtype=np.int64)
    m = 0
    for a in range(n):
        i = order[a]
        for b in range(a + 1, n):
            k = order[b]
            if box[k, 0, 0] - pad > box[i, 1, 0]:
                break                     # every later box starts farther right in x
            if (box[i, 0, 0] - pad <= box[k, 1, 0] and box[i, 0, 1] - pad <= box[k, 1, 1]
                    and box[k, 0, 0] - pad <= box[i, 1, 0] and box[k, 0, 1] - pad <= box[i, 1, 1]):
                if m == cap:
                    cap *= 2
                    grown = np.empty((cap, 2), dtype=np.int64)
                    grown[:m] = out[:m]
                    out = grown
                out[m, 0] = i
                out[m, 1] = k
                m += 1
    return out[:m]


@kernel
def _rows(pairs, n, start):
    """Both directions of every pair as compressed rows (start (n + 1,) filled in place),
    each row's entries ascending."""
    count = np.zeros(n, dtype=np.int64)
    for p in range(pairs.shape[0]):
        count[pairs[p, 0]] += 1
        count[pairs[p, 1]] += 1
    for i in range(n):
        start[i + 1] = start[i] + count[i]
    index = np.empty(start[n], dtype=np.int64)
    fill = start[:n].copy()
    for p in range(pairs.shape[0]):
        i, k = pairs[p, 0], pairs[p, 1]
        index[fill[i]] = k
        fill[i] += 1
        index[fill[k]] = i
        fill[k] += 1
    for i in range(n):
        index[start[i]:start[i + 1]] = np.sort(index[start[i]:start[i + 1]])
    return index


def near_pairs(box: np.ndarray, pad: float) -> list[list[int]]:
    """For each cell, the other cells whose bounding box, grown by pad (um), meets its own
    (ascending; :func:`box_neighbours` as lists).

    box (n, 2, 2): [i, 0] = (x_min, y_min), [i, 1] = the maxima (um).  The contact
    functions make the same test first and do nothing for other pairs, so skipping those
    pairs changes nothing; it only saves their calls.
    """
    start, index = box_neighbours(box, pad)
    return [index[start[i]:start[i + 1]].tolist() for i in range(len(start) - 1)]


def box_pairs(box: np.ndarray, pad: float) -> list[tuple[int, int]]:
    """The pairs (i, k), i < k, whose boxes grown by pad (um) meet, in the order of i
    then k (:func:`box_neighbours`)."""
    start, index = box_neighbours(box, pad)
    return [(i, int(k)) for i in range(len(start) - 1)
            for k in index[start[i]:start[i + 1]] if i < k]


def nearest_on_polygon(points: np.ndarray, polygon: np.ndarray, with_segment: bool = False):
    """Nearest boundary point of a closed polygon (M, 2) to each of `points` (n, 2).

    Returns (nearest (n, 2), distance (n,)) and, with `with_segment`, the index of the
    polygon segment (joining vertices j, j+1) the nearest point lies on.
    """
    a = polygon
    b = _next(polygon)
    ab = b - a                                          # (M, 2)
    ap = points[:, None, :] - a[None, :, :]             # (n, M, 2)
    ab2 = np.einsum("mk,mk->m", ab, ab)
    s = np.clip(np.einsum("nmk,mk->nm", ap, ab) / np.where(ab2 > 0, ab2, 1.0), 0.0, 1.0)
    q = a[None] + s[..., None] * ab[None]               # (n, M, 2)
    d2 = np.einsum("nmk,nmk->nm", points[:, None, :] - q, points[:, None, :] - q)
    j = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    if with_segment:
        return q[rows, j], np.sqrt(d2[rows, j]), j
    return q[rows, j], np.sqrt(d2[rows, j])


def outward_normals(polygon: np.ndarray) -> np.ndarray:
    """Unit outward normals (M, 2) of the segments of a counter-clockwise polygon."""
    e = _next(polygon) - polygon
    n = np.c_[e[:, 1], -e[:, 0]]
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(length > 0, length, 1.0)


def inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """True for points strictly inside the polygon (points on its boundary are not)."""
    return shapely.contains_xy(shapely.polygons(polygon), points[:, 0], points[:, 1])


def _bbox_overlap(a: np.ndarray, b: np.ndarray, pad: float) -> bool:
    """Whether the bounding boxes of point sets a and b (n, 2), grown by pad (um), overlap:
    ``a_lo - pad <= b_hi and b_lo - pad <= a_hi`` in x and y (one compiled pass)."""
    return _boxes_meet(np.ascontiguousarray(a, dtype=float),
                       np.ascontiguousarray(b, dtype=float), float(pad))


@kernel
def _boxes_meet(a, b, pad):
    return _box_meets(a, b, pad)[0]


def _in_box(points: np.ndarray, polygon: np.ndarray, pad: float) -> np.ndarray:
    """Indices of the points inside the polygon's bounding box grown by pad (um): the only
    ones that can lie within pad of the polygon, or inside it."""
    lo, hi = polygon.min(0) - pad, polygon.max(0) + pad
    return np.flatnonzero((points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0])
                          & (points[:, 1] >= lo[1]) & (points[:, 1] <= hi[1]))


def contact_nodes(nodes_i: np.ndarray, nodes_k: np.ndarray, tol: float = CELL_CONTACT_TOL) -> np.ndarray:
    """Mask of cell i's nodes within `tol` of cell k's polygon (or inside it).

    One compiled pass (:func:`_contact_mask`): only the nodes inside k's bounding box
    grown by tol are tested (the others are neither within tol nor inside), each by its
    distance to k's nearest segment (the arithmetic of :func:`nearest_on_polygon`) and,
    if farther than tol, by the even-odd ray-crossing rule.  A node farther than tol
    (1e-3 um) from every segment of k is not near k's boundary on the scale of the
    rounding (1e-13 um), so that rule decides it as GEOS's ``contains`` (:func:`inside`)
    does for the simple polygons of cells (tests/test_contact.py compares them).
    """
    mask = np.zeros(len(nodes_i), dtype=np.bool_)
    _contact_mask(np.ascontiguousarray(nodes_i, dtype=float),
                  np.ascontiguousarray(nodes_k, dtype=float), float(tol), mask)
    return mask


@kernel(inline=True)
def _box_meets(a, b, pad):
    """Whether the bounding boxes of point sets a and b, grown by pad, meet (_bbox_overlap)."""
    alo0 = ahi0 = a[0, 0]
    alo1 = ahi1 = a[0, 1]
    for j in range(1, a.shape[0]):
        alo0 = min(alo0, a[j, 0])
        ahi0 = max(ahi0, a[j, 0])
        alo1 = min(alo1, a[j, 1])
        ahi1 = max(ahi1, a[j, 1])
    blo0 = bhi0 = b[0, 0]
    blo1 = bhi1 = b[0, 1]
    for j in range(1, b.shape[0]):
        blo0 = min(blo0, b[j, 0])
        bhi0 = max(bhi0, b[j, 0])
        blo1 = min(blo1, b[j, 1])
        bhi1 = max(bhi1, b[j, 1])
    return (alo0 - pad <= bhi0 and alo1 - pad <= bhi1
            and blo0 - pad <= ahi0 and blo1 - pad <= ahi1), blo0, blo1, bhi0, bhi1


@kernel
def _contact_mask(xi, xk, tol, mask):
    """mask[j] = node j of xi within tol of polygon xk or inside it (see contact_nodes)."""
    meets, lo0, lo1, hi0, hi1 = _box_meets(xi, xk, tol)
    if not meets:
        return
    lo0 -= tol
    lo1 -= tol
    hi0 += tol
    hi1 += tol
    m = xk.shape[0]
    for j in range(xi.shape[0]):
        px = xi[j, 0]
        py = xi[j, 1]
        if not (px >= lo0 and px <= hi0 and py >= lo1 and py <= hi1):
            continue
        best = np.inf
        for s in range(m):
            t = s + 1 if s + 1 < m else 0
            ax = xk[s, 0]
            ay = xk[s, 1]
            abx = xk[t, 0] - ax
            aby = xk[t, 1] - ay
            ab2 = abx * abx + aby * aby
            r = ((px - ax) * abx + (py - ay) * aby) / (ab2 if ab2 > 0 else 1.0)
            r = min(max(r, 0.0), 1.0)
            dx = px - (ax + r * abx)
            dy = py - (ay + r * aby)
            best = min(best, dx * dx + dy * dy)
        if np.sqrt(best) <= tol:
            mask[j] = True
            continue
        crossings = False                     # even-odd rule, a ray in +x from the node
        for s in range(m):
            t = s + 1 if s + 1 < m else 0
            ay = xk[s, 1]
            by = xk[t, 1]
            if (ay > py) != (by > py):
                ax = xk[s, 0]
                x_cross = ax + (py - ay) * (xk[t, 0] - ax) / (by - ay)
                if px < x_cross:
                    crossings = not crossings
        mask[j] = crossings


def contact_segments(node_mask: np.ndarray) -> np.ndarray:
    """Segments j (joining nodes j, j+1) with an end node in contact."""
    return node_mask | _next(node_mask)


def ray_extent(offsets: np.ndarray, direction: np.ndarray) -> float:
    """Distance from the origin to a star-shaped polygon `offsets` (M, 2) along `direction`."""
    u = direction / np.linalg.norm(direction)
    return _ray_extent(np.ascontiguousarray(offsets, dtype=float), float(u[0]), float(u[1]))


@kernel
def _ray_extent(a, ux, uy):
    """Largest s >= 0 with s u on a segment a_j + r (a_{j+1} - a_j), r in [0, 1] (each a
    2x2 system by Cramer's rule; segments parallel to u, |det| <= 1e-15, skipped); 0.0 if
    none."""
    m = a.shape[0]
    best = -np.inf
    for j in range(m):
        k = j + 1 if j + 1 < m else 0
        ex = a[k, 0] - a[j, 0]
        ey = a[k, 1] - a[j, 1]
        det = ux * (-ey) - uy * (-ex)
        if not abs(det) > 1e-15:
            continue
        s = (a[j, 0] * (-ey) - a[j, 1] * (-ex)) / det
        r = (ux * a[j, 1] - uy * a[j, 0]) / det
        if s >= 0 and r >= -1e-12 and r <= 1 + 1e-12:
            best = max(best, s)
    return best if best > -np.inf else 0.0


def penetration_depth(centre_i, equilibrium_i, centre_k, equilibrium_k) -> float:
    """Overlap d of two equilibrium shapes along the line of centres (um), >= 0.

    `equilibrium_*` are the rotated template offsets B(phi) xhat (M, 2) of each cell; for
    circles d = R_i + R_k - |x_ci - x_ck|.
    """
    ci = np.asarray(centre_i, dtype=float)
    ck = np.asarray(centre_k, dtype=float)
    return _depth(float(ci[0]), float(ci[1]), np.ascontiguousarray(equilibrium_i, dtype=float),
                  float(ck[0]), float(ck[1]), np.ascontiguousarray(equilibrium_k, dtype=float))


@kernel
def _depth(cix, ciy, ei, ckx, cky, ek):
    """penetration_depth in one compiled call: |l| = sqrt(l_x^2 + l_y^2) (what
    ``np.linalg.norm`` gives for a 2-vector), each shape's reach along +-l/|l|
    (:func:`_ray_extent`), their sum less |l|, or 0."""
    lx = ckx - cix
    ly = cky - ciy
    distance = np.sqrt(lx * lx + ly * ly)
    if distance == 0.0:
        return np.inf
    ux = lx / distance
    uy = ly / distance
    d = _ray_extent(ei, ux, uy) + _ray_extent(ek, -ux, -uy) - distance
    return d if d > 0.0 else 0.0


#: Half the gap (um) left between two cells' nodes on a shared interface: far below
#: CELL_CONTACT_TOL, so both sides count as touching (Eq 7.5-7.7, 7.13).
INTERFACE_GAP = 1.0e-5



def interface(nodes_i: np.ndarray, nodes_k: np.ndarray, c_i: float = 1.0, c_k: float = 1.0):
    """The flat shared interface of two overlapping proposed polygons.

    The line L perpendicular to the line of centres u = (x_ck - x_ci)/|...| (centres:
    node means), at p along u between i's deepest reach into k's side, a = max u.x over
    i's nodes, and k's, b = min u.x over k's nodes, weighted by the compliances c
    ((1-nu^2)/E_c): p = (a c_k + b c_i)/(c_i + c_k), so the softer cell gives more
    (equal cells: the middle of the overlap).  The formula is antisymmetric in (i, k)
    to the last bit (u and p change sign exactly), so swapping the cells gives the same L.

    Returns (u (2,), p (um)) or None when a <= b (the polygons are separated by a line
    perpendicular to u: they do not overlap).
    """
    u = nodes_k.sum(axis=0) / len(nodes_k) - nodes_i.sum(axis=0) / len(nodes_i)
    norm = float(np.hypot(u[0], u[1]))
    if norm == 0.0:
        return None
    u = u / norm
    a = float((nodes_i @ u).max())
    b = float((nodes_k @ u).min())
    if a <= b:
        return None
    return u, (a * c_k + b * c_i) / (c_i + c_k)


def resolve_pair(nodes_i: np.ndarray, nodes_k: np.ndarray, c_i: float = 1.0,
                 c_k: float = 1.0, shape=None) -> tuple[np.ndarray, np.ndarray]:
    """Corrections (dx_i, dx_k) (um) that put two overlapping proposed polygons on a shared
    flat interface (Eq 7.13 resolved for both cells together).

    If the polygons intersect, every node of i beyond the interface line L
    (:func:`interface`) is projected along u onto L, a hair (:data:`INTERFACE_GAP`) on
    i's side, and every node of k beyond L onto k's side: each cell then lies in its own
    half-plane, so the pair cannot overlap, and the contact face is straight (no
    interlocking notches).  Both cells are treated alike and from the same input
    polygons (Jacobi), so the result does not depend on which cell is i.

    `shape(which)`, if given, returns the shapely polygon of ``nodes_i`` (which = 0) or
    ``nodes_k`` (1), so that a caller testing many pairs builds each cell's polygon once.
    """
    di = np.zeros_like(nodes_i)
    dk = np.zeros_like(nodes_k)
    if not _bbox_overlap(nodes_i, nodes_k, 0.0):
        return di, dk
    line = interface(nodes_i, nodes_k, c_i, c_k)
    if line is None:
        return di, dk
    pi, pk = (shapely.polygons(nodes_i), shapely.polygons(nodes_k)) if shape is None else (
        shape(0), shape(1))
    if not shapely.intersects(pi, pk):
        return di, dk
    u, p = line
    si = nodes_i @ u
    sk = nodes_k @ u
    hit_i = si > p - INTERFACE_GAP
    hit_k = sk < p + INTERFACE_GAP
    di[hit_i] = ((p - INTERFACE_GAP) - si[hit_i])[:, None] * u
    dk[hit_k] = ((p + INTERFACE_GAP) - sk[hit_k])[:, None] * u
    return di, dk


def resolve_contacts(polygons: list[np.ndarray], compliances, pairs, sweeps: int = 4,
                     fixed=None) -> list[np.ndarray]:
    """Proposed polygons (one per cell) with every overlapping pair put on a shared
    interface (:func:`resolve_pair`), `sweeps` Jacobi sweeps over `pairs` ((i, k), i < k):
    each sweep computes all pairs' corrections from the same polygons, then adds them.
    Cells marked `fixed` (they keep their previous polygon this step) are obstacles:
    compliance 0, so the interface lies on them and only the other cell gives way.
    The caller checks the result (`overlap`) and backs off what still overlaps."""
    polys = [np.array(p, dtype=float) for p in polygons]
    fixed = [False] * len(polys) if fixed is None else list(fixed)
    comp = [0.0 if fx else c for c, fx in zip(compliances, fixed)]
    for _ in range(sweeps):
        moves = [None] * len(polys)
        shapes = {}                   # each cell's shapely polygon, built once a sweep

        def shape_of(c):
            if c not in shapes:
                shapes[c] = shapely.polygons(polys[c])
            return shapes[c]

        for i, k in pairs:
            if fixed[i] and fixed[k]:
                continue
            di, dk = resolve_pair(polys[i], polys[k], comp[i], comp[k],
                                  lambda which, i=i, k=k: shape_of(k if which else i))
            if fixed[i]:
                di[:] = 0.0
            if fixed[k]:
                dk[:] = 0.0
            if di.any():
                moves[i] = di if moves[i] is None else moves[i] + di
            if dk.any():
                moves[k] = dk if moves[k] is None else moves[k] + dk
        if all(m is None for m in moves):
            break
        polys = [p if m is None else p + m for p, m in zip(polys, moves)]
    return polys


def overlap(nodes_i: np.ndarray, nodes_k: np.ndarray, tol: float = OVERLAP_AREA_TOL) -> bool:
    """Whether two cell polygons share more than `tol` um^2 of area (shapely)."""
    if not _bbox_overlap(nodes_i, nodes_k, 0.0):
        return False
    return float(shapely.area(shapely.intersection(shapely.polygons(nodes_i),
                                                   shapely.polygons(nodes_k)))) > tol
