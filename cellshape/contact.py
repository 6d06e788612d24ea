"""Cell-cell contact: non-intersection, contact segments and Hertz repulsion (Eq 7.5-7.7, 7.13).

Decisions (docs/model.md sections 2-3; issue 13):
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
  caller (`Simulation._move_cells`) checks the result and backs off what still overlaps.
  This replaces the earlier rule (Eq 7.13 normal removal against the other cell's
  current polygon, then the cells moved one after the other, each stopping where its
  nodes' paths met the other's boundary), which was order-dependent and left an
  interface of interlocking notches (turning angles -153..180 deg, issue 13).
- A boundary segment of cell i is *in contact* with cell k when one of its end nodes lies
  within `CELL_CONTACT_TOL` of cell k's polygon (the interface leaves the two cells'
  nodes 2 `INTERFACE_GAP` apart, far below it).
- The repelling force of cell i on those segments is Q n_j dGamma_j outward, with
  Q = (pi/4) d E* / |l_m| (Eq 7.7), |l_m| the total length of i's contact segments, d the
  penetration depth of the two equilibrium shapes placed at the current centres and
  orientations, measured along the line of centres, and 1/E* = (1-nu_i^2)/E_i +
  (1-nu_k^2)/E_k (Eq 7.6).  The total repelling force of cell i is then (pi/4) d E*.
"""
from __future__ import annotations

import numpy as np
import shapely

from .tolerances import CELL_CONTACT_TOL, OVERLAP_AREA_TOL


def _next(x: np.ndarray) -> np.ndarray:
    """Rows shifted by one, ``x[(j + 1) % M]`` (``np.roll(x, -1, axis=0)``, cheaper)."""
    return np.concatenate((x[1:], x[:1]))


def near_pairs(box: np.ndarray, pad: float) -> list[list[int]]:
    """For each cell, the other cells whose bounding box, grown by pad (um), meets its own.

    box (n, 2, 2): [i, 0] = (x_min, y_min), [i, 1] = the maxima (um).  The contact
    functions make the same test first and do nothing for other pairs, so skipping those
    pairs changes nothing; it only saves their calls.
    """
    lo, hi = box[:, 0], box[:, 1]
    meet = np.all(lo[:, None, :] - pad <= hi[None, :, :], axis=2)
    meet &= meet.T
    np.fill_diagonal(meet, False)
    return [np.flatnonzero(row).tolist() for row in meet]


def hertz_modulus(E_1: float, nu_1: float, E_2: float = np.inf, nu_2: float = 0.0) -> float:
    """E* of Eq 7.6 (kg/(um min^2)) of two bodies; E_2 = inf is a rigid obstacle.

    The same formula as the wall's (`channel.effective_modulus`), which it calls.
    """
    from .channel import effective_modulus

    return effective_modulus(E_1, nu_1, E_2, nu_2)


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
    """Whether the bounding boxes of point sets a and b, grown by pad (um), overlap."""
    a_lo, a_hi = a.min(0), a.max(0)
    b_lo, b_hi = b.min(0), b.max(0)
    return bool(a_lo[0] - pad <= b_hi[0] and a_lo[1] - pad <= b_hi[1]
                and b_lo[0] - pad <= a_hi[0] and b_lo[1] - pad <= a_hi[1])


def _in_box(points: np.ndarray, polygon: np.ndarray, pad: float) -> np.ndarray:
    """Indices of the points inside the polygon's bounding box grown by pad (um): the only
    ones that can lie within pad of the polygon, or inside it."""
    lo, hi = polygon.min(0) - pad, polygon.max(0) + pad
    return np.flatnonzero((points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0])
                          & (points[:, 1] >= lo[1]) & (points[:, 1] <= hi[1]))


def contact_nodes(nodes_i: np.ndarray, nodes_k: np.ndarray, tol: float = CELL_CONTACT_TOL) -> np.ndarray:
    """Mask of cell i's nodes within `tol` of cell k's polygon (or inside it)."""
    mask = np.zeros(len(nodes_i), dtype=bool)
    if not _bbox_overlap(nodes_i, nodes_k, tol):
        return mask
    near = _in_box(nodes_i, nodes_k, tol)   # the others are neither within tol nor inside
    if len(near):
        _, dist = nearest_on_polygon(nodes_i[near], nodes_k)
        mask[near] = (dist <= tol) | inside(nodes_i[near], nodes_k)
    return mask


def contact_segments(node_mask: np.ndarray) -> np.ndarray:
    """Segments j (joining nodes j, j+1) with an end node in contact."""
    return node_mask | _next(node_mask)


def ray_extent(offsets: np.ndarray, direction: np.ndarray) -> float:
    """Distance from the origin to a star-shaped polygon `offsets` (M, 2) along `direction`."""
    u = direction / np.linalg.norm(direction)
    a = offsets
    b = _next(offsets)
    # Solve s u = a + r (b - a) for s >= 0, r in [0, 1] (2x2 systems, vectorised).
    e = b - a
    det = u[0] * (-e[:, 1]) - u[1] * (-e[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (a[:, 0] * (-e[:, 1]) - a[:, 1] * (-e[:, 0])) / det
        r = (u[0] * a[:, 1] - u[1] * a[:, 0]) / det
    ok = (np.abs(det) > 1e-15) & (s >= 0) & (r >= -1e-12) & (r <= 1 + 1e-12)
    return float(s[ok].max()) if ok.any() else 0.0


def penetration_depth(centre_i, equilibrium_i, centre_k, equilibrium_k) -> float:
    """Overlap d of two equilibrium shapes along the line of centres (um), >= 0.

    `equilibrium_*` are the rotated template offsets B(phi) xhat (M, 2) of each cell; for
    circles d = R_i + R_k - |x_ci - x_ck|.
    """
    line = np.asarray(centre_k, float) - np.asarray(centre_i, float)
    distance = float(np.linalg.norm(line))
    if distance == 0.0:
        return float("inf")
    reach = ray_extent(equilibrium_i, line) + ray_extent(equilibrium_k, -line)
    return max(0.0, reach - distance)


#: Half the gap (um) left between two cells' nodes on a shared interface: far below
#: CELL_CONTACT_TOL, so both sides count as touching (Eq 7.5-7.7, 7.13).
INTERFACE_GAP = 1.0e-5



def compliance(E_c: float, nu_c: float) -> float:
    """(1 - nu^2) / E_c (um min^2/kg), a cell's share of 1/E* (Eq 7.6)."""
    return (1.0 - nu_c * nu_c) / E_c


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
                 c_k: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Corrections (dx_i, dx_k) (um) that put two overlapping proposed polygons on a shared
    flat interface (Eq 7.13 resolved for both cells together).

    If the polygons intersect, every node of i beyond the interface line L
    (:func:`interface`) is projected along u onto L, a hair (:data:`INTERFACE_GAP`) on
    i's side, and every node of k beyond L onto k's side: each cell then lies in its own
    half-plane, so the pair cannot overlap, and the contact face is straight (no
    interlocking notches).  Both cells are treated alike and from the same input
    polygons (Jacobi), so the result does not depend on which cell is i.
    """
    di = np.zeros_like(nodes_i)
    dk = np.zeros_like(nodes_k)
    if not _bbox_overlap(nodes_i, nodes_k, 0.0):
        return di, dk
    line = interface(nodes_i, nodes_k, c_i, c_k)
    if line is None or not shapely.intersects(shapely.polygons(nodes_i), shapely.polygons(nodes_k)):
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
        for i, k in pairs:
            if fixed[i] and fixed[k]:
                continue
            di, dk = resolve_pair(polys[i], polys[k], comp[i], comp[k])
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
