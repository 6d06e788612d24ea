"""Cell-cell contact: non-intersection, contact segments and Hertz repulsion (Eq 7.5-7.7, 7.13).

Decisions (MODEL.md section 1-2):
- Eq 7.13: a node on another cell's boundary at the start of a step loses the part of its
  displacement that points into that cell (`remove_normal_motion`).
- Cells then move one after the other, each against the others' current polygons
  (`move_against`): a node that would end inside another cell stops where its own path
  met that cell's boundary.  Stopping on the path, rather than jumping to the nearest
  boundary point, keeps neighbouring nodes in order when a step (beta dt ~ 1 um) is longer
  than the node spacing (~0.8 um).  Where the moving polygon would sweep over the other
  cell's nodes, the nearest moving segment keeps its start.  Each move keeps the pair
  free of overlap, so the whole step does.  The order alternates from step to step so
  that no cell is always first.
- A boundary segment of cell i is *in contact* with cell k when one of its end nodes lies
  within `CONTACT_TOL` of cell k's polygon (nodes put back on k's boundary lie on it).
- The repelling force of cell i on those segments is Q n_j dGamma_j outward, with
  Q = (pi/4) d E* / |l_m| (Eq 7.7), |l_m| the total length of i's contact segments, d the
  penetration depth of the two equilibrium shapes placed at the current centres and
  orientations, measured along the line of centres, and 1/E* = (1-nu_i^2)/E_i +
  (1-nu_k^2)/E_k (Eq 7.6).  The total repelling force of cell i is then (pi/4) d E*.
"""
from __future__ import annotations

import numpy as np
import shapely

CONTACT_TOL = 1e-3  # um


def _next(x: np.ndarray) -> np.ndarray:
    """Rows shifted by one, ``x[(j + 1) % M]`` (``np.roll(x, -1, axis=0)``, cheaper)."""
    return np.concatenate((x[1:], x[:1]))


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


def first_crossing(start: np.ndarray, end: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Smallest s in [0, 1] where start + s (end - start) meets the polygon's boundary.

    Paths that do not meet it get s = nan.  Vectorised over paths (n) x segments (M).
    """
    a = polygon
    e = _next(polygon) - a                # (M, 2)
    d = end - start                                     # (n, 2)
    det = d[:, None, 0] * (-e[None, :, 1]) - d[:, None, 1] * (-e[None, :, 0])
    w = a[None, :, :] - start[:, None, :]               # (n, M, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[..., 0] * (-e[None, :, 1]) - w[..., 1] * (-e[None, :, 0])) / det
        r = (d[:, None, 0] * w[..., 1] - d[:, None, 1] * w[..., 0]) / det
    scale = np.linalg.norm(d, axis=1)[:, None] * np.linalg.norm(e, axis=1)[None, :]
    tol = 1e-9     # a path starting on the boundary (where the last step stopped it) crosses at 0
    ok = (np.abs(det) > 1e-12 * scale) & (s >= -tol) & (s <= 1) & (r >= -tol) & (r <= 1 + tol)
    s = np.clip(np.where(ok, s, np.inf).min(axis=1), 0.0, None)
    return np.where(np.isfinite(s), s, np.nan)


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


def remove_normal_motion(nodes_i: np.ndarray, dx: np.ndarray, nodes_k: np.ndarray,
                         tol: float = CONTACT_TOL) -> np.ndarray:
    """Eq 7.13 for cell i against cell k: for i's nodes on k's boundary, drop the part
    of the displacement that points into k (n_ob: k's outward normal there)."""
    if not _bbox_overlap(nodes_i, nodes_k, tol):
        return dx
    near = _in_box(nodes_i, nodes_k, tol)   # the others are farther than tol from k
    if not len(near):
        return dx
    _, dist, seg = nearest_on_polygon(nodes_i[near], nodes_k, with_segment=True)
    hit = dist <= tol
    if not hit.any():
        return dx
    touching = near[hit]
    n_out = outward_normals(nodes_k)[seg[hit]]
    dn = np.einsum("ij,ij->i", dx[touching], n_out)
    dx = dx.copy()
    dx[touching] -= np.minimum(dn, 0.0)[:, None] * n_out
    return dx


def _stop_on_path(start: np.ndarray, end: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Nodes whose end lies inside `poly` stop where their path met its boundary (a hair
    before it), or go to the nearest boundary point if they started inside."""
    bad = np.flatnonzero(inside(end, poly))
    if not len(bad):
        return end
    end = end.copy()
    a, b = start[bad], end[bad]
    s = first_crossing(a, b, poly)
    from_outside = np.isfinite(s) & ~inside(a, poly)
    fixed, _ = nearest_on_polygon(b, poly)
    s_back = np.where(from_outside, s * (1 - 1e-9), 0.0)
    fixed[from_outside] = (a + s_back[:, None] * (b - a))[from_outside]
    # Rounding at a vertex can leave a stop point inside: such a node keeps its start.
    still = inside(fixed, poly) & from_outside
    fixed[still] = a[still]
    end[bad] = fixed
    return end


def move_against(start: np.ndarray, end: np.ndarray, obstacles: list[np.ndarray],
                 max_iterations: int = 8) -> np.ndarray:
    """End positions (n, 2) of a cell's nodes moving start -> end past fixed obstacle cells.

    1. A node that would end inside an obstacle stops where its own path met the obstacle's
       boundary (`_stop_on_path`).
    2. If the moved polygon swept over an obstacle's node, the two nodes of the segment
       nearest to it keep their start positions; repeated until nothing is swept (after
       `max_iterations`, the whole cell keeps its start).
    3. If the stops of step 1 fold the polygon (a sharp cusp pressed sideways), the stopped
       nodes keep their start positions instead; if the result still folds, the whole
       cell keeps its start (it sits this step out).
    If the start had no node inside an obstacle and no obstacle node inside the cell, the
    result has neither.
    """
    near = [p for p in obstacles if _bbox_overlap(np.vstack([start, end]), p, 0.0)]
    if not near:
        return end
    free = end
    for poly in near:
        end = _stop_on_path(start, end, poly)
    if not is_simple_polygon(end) and is_simple_polygon(start):
        end = np.where(np.any(end != free, axis=1)[:, None], start, end)
    for _ in range(max_iterations):
        swept = [p[inside(p, end)] for p in near]
        swept = np.concatenate(swept) if swept else np.zeros((0, 2))
        if not len(swept):
            break
        _, _, seg = nearest_on_polygon(swept, end, with_segment=True)
        keep = np.zeros(len(end), dtype=bool)
        keep[seg] = True
        keep[(seg + 1) % len(end)] = True
        end = np.where(keep[:, None], start, end)
    else:
        return start.copy()
    if not is_simple_polygon(end) and is_simple_polygon(start):
        return start.copy()       # contact would fold the cell: it sits this step out
    if any(inside(end, p).any() for p in near):
        return start.copy()       # a rounding corner case the stops above did not catch
    return end


def is_simple_polygon(x: np.ndarray) -> bool:
    return bool(shapely.polygons(x).is_valid)


def overlapping_pairs(nodes: list[np.ndarray]) -> list[tuple[int, int]]:
    """Pairs (i, k), i < k, where a node of one cell lies inside the other."""
    pairs = []
    for i in range(len(nodes)):
        for k in range(i + 1, len(nodes)):
            if _bbox_overlap(nodes[i], nodes[k], 0.0) and (
                    inside(nodes[i], nodes[k]).any() or inside(nodes[k], nodes[i]).any()):
                pairs.append((i, k))
    return pairs


def contact_nodes(nodes_i: np.ndarray, nodes_k: np.ndarray, tol: float = CONTACT_TOL) -> np.ndarray:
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
#: CONTACT_TOL, so both sides count as touching (Eq 7.5-7.7, 7.13).
INTERFACE_GAP = 1.0e-5

#: Overlap area (um^2) above which two proposed cell polygons are taken to overlap.
OVERLAP_AREA_TOL = 1.0e-9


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

    Nodes of i inside k's polygon and beyond L (:func:`interface`) are projected along u
    onto L, a hair (:data:`INTERFACE_GAP`) on i's side; k's nodes inside i's polygon and
    beyond L likewise onto k's side.  Both cells are treated alike and from the same
    input polygons (Jacobi), so the result does not depend on which cell is i.
    """
    di = np.zeros_like(nodes_i)
    dk = np.zeros_like(nodes_k)
    if not _bbox_overlap(nodes_i, nodes_k, 0.0):
        return di, dk
    line = interface(nodes_i, nodes_k, c_i, c_k)
    if line is None:
        return di, dk
    u, p = line
    si = nodes_i @ u
    sk = nodes_k @ u
    hit_i = (si > p - INTERFACE_GAP) & inside(nodes_i, nodes_k)
    hit_k = (sk < p + INTERFACE_GAP) & inside(nodes_k, nodes_i)
    di[hit_i] = ((p - INTERFACE_GAP) - si[hit_i])[:, None] * u
    dk[hit_k] = ((p + INTERFACE_GAP) - sk[hit_k])[:, None] * u
    return di, dk


def resolve_contacts(polygons: list[np.ndarray], compliances, pairs, sweeps: int = 4) -> list[np.ndarray]:
    """Proposed polygons (one per cell) with every overlapping pair put on a shared
    interface (:func:`resolve_pair`), `sweeps` Jacobi sweeps over `pairs` ((i, k), i < k):
    each sweep computes all pairs' corrections from the same polygons, then adds them.
    The caller checks the result (`overlap`) and backs off what still overlaps."""
    polys = [np.array(p, dtype=float) for p in polygons]
    for _ in range(sweeps):
        moves = [None] * len(polys)
        for i, k in pairs:
            di, dk = resolve_pair(polys[i], polys[k], compliances[i], compliances[k])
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
