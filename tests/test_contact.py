"""cellshape.contact.cellcell: the bounding-box pre-selection of nodes changes no result (issue 7)."""
import numpy as np

from cellshape.contact import cellcell as contact
from cellshape.support.tolerances import CELL_CONTACT_TOL


def circle(centre, R, n=40, phase=0.0):
    th = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(centre, float) + R * np.column_stack([np.cos(th), np.sin(th)])


def brute_contact_nodes(a, b, tol=CELL_CONTACT_TOL):
    _, dist = contact.nearest_on_polygon(a, b)
    return (dist <= tol) | contact.inside(a, b)


def test_box_preselection_equals_all_nodes():
    rng = np.random.default_rng(2)
    checked = touched = 0
    for _ in range(200):
        b = circle((0.0, 0.0), 5.0, phase=rng.uniform(0, 1))
        a = circle(rng.uniform(-10.5, 10.5, 2), rng.uniform(3.0, 6.0), phase=rng.uniform(0, 1))
        # put a few of a's nodes exactly on b's boundary (as contact leaves them)
        k = rng.integers(0, 40, 3)
        a[k], _ = contact.nearest_on_polygon(a[k], b)
        dx = rng.normal(0.0, 0.5, a.shape)
        np.testing.assert_array_equal(contact.contact_nodes(a, b), brute_contact_nodes(a, b))
        checked += 1
        touched += brute_contact_nodes(a, b).any()
    assert checked == 200 and touched > 50


def all_pairs_near(box, pad):
    """Every pair tested (the n^2 oracle of the sweep)."""
    lo, hi = box[:, 0], box[:, 1]
    meet = np.all(lo[:, None, :] - pad <= hi[None, :, :], axis=2)
    meet &= meet.T
    np.fill_diagonal(meet, False)
    return [np.flatnonzero(row).tolist() for row in meet]


def test_sweep_finds_the_pairs_of_all_pairs():
    rng = np.random.default_rng(5)
    found = 0
    for trial in range(300):
        n = int(rng.integers(1, 80))
        lo = rng.uniform(0.0, 100.0, (n, 2))
        size = rng.uniform(0.0, 15.0, (n, 2))
        if trial % 3 == 0:          # on a grid: equal x_min, boxes that exactly touch
            lo = np.round(lo / 10.0) * 10.0
            size = np.full((n, 2), 10.0)
        box = np.stack([lo, lo + size], axis=1)
        for pad in (0.0, CELL_CONTACT_TOL, 3.0):
            ref = all_pairs_near(box, pad)
            assert contact.near_pairs(box, pad) == ref
            assert contact.box_pairs(box, pad) == [(i, k) for i in range(n) for k in ref[i] if i < k]
            found += sum(map(len, ref))
    assert found > 1000


def test_boxes_are_the_cells_extremes():
    rng = np.random.default_rng(6)
    sizes = rng.integers(3, 30, 7)
    nodes = rng.normal(0.0, 10.0, (sizes.sum(), 2))
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    box = contact.boxes(nodes, offsets)
    for i in range(7):
        part = nodes[offsets[i]:offsets[i + 1]]
        np.testing.assert_array_equal(box[i], [part.min(0), part.max(0)])


def numpy_ray_extent(offsets, direction):
    u = direction / np.linalg.norm(direction)
    a, b = offsets, np.roll(offsets, -1, axis=0)
    e = b - a
    det = u[0] * (-e[:, 1]) - u[1] * (-e[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (a[:, 0] * (-e[:, 1]) - a[:, 1] * (-e[:, 0])) / det
        r = (u[0] * a[:, 1] - u[1] * a[:, 0]) / det
    ok = (np.abs(det) > 1e-15) & (s >= 0) & (r >= -1e-12) & (r <= 1 + 1e-12)
    return float(s[ok].max()) if ok.any() else 0.0


def test_ray_extent_equals_the_vectorised_solve():
    rng = np.random.default_rng(7)
    for _ in range(200):
        poly = circle((0.0, 0.0), 1.0, n=int(rng.integers(8, 60)), phase=rng.uniform(0, 1))
        poly *= rng.uniform(2.0, 8.0, (len(poly), 1))
        d = rng.normal(size=2)
        assert contact.ray_extent(poly, d) == numpy_ray_extent(poly, d)
    # along a segment (det 0 for it) and from outside the polygon
    square = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])
    for d in ([1.0, 0.0], [0.0, 1.0], [1.0, 1.0]):
        assert contact.ray_extent(square, np.array(d)) == numpy_ray_extent(square, np.array(d))
    far = square + 5.0
    assert contact.ray_extent(far, np.array([-1.0, 0.0])) == numpy_ray_extent(far, np.array([-1.0, 0.0]))


def numpy_penetration_depth(centre_i, equilibrium_i, centre_k, equilibrium_k):
    line = np.asarray(centre_k, float) - np.asarray(centre_i, float)
    distance = float(np.linalg.norm(line))
    if distance == 0.0:
        return float("inf")
    reach = numpy_ray_extent(equilibrium_i, line) + numpy_ray_extent(equilibrium_k, -line)
    return max(0.0, reach - distance)


def test_penetration_depth_equals_the_numpy_arithmetic():
    rng = np.random.default_rng(8)
    overlapping = 0
    for _ in range(500):
        ei = circle((0.0, 0.0), 1.0, phase=rng.uniform(0, 1)) * rng.uniform(3.0, 7.0, (40, 1))
        ek = circle((0.0, 0.0), 1.0, phase=rng.uniform(0, 1)) * rng.uniform(3.0, 7.0, (40, 1))
        ci = rng.uniform(0.0, 50.0, 2)
        ck = ci + rng.normal(0.0, 8.0, 2)
        d = contact.penetration_depth(ci, ei, ck, ek)
        assert d == numpy_penetration_depth(ci, ei, ck, ek)
        overlapping += d > 0
    assert 50 < overlapping < 500
    e = circle((0.0, 0.0), 5.0)
    assert contact.penetration_depth([1.0, 2.0], e, [1.0, 2.0], e) == np.inf
    assert contact.penetration_depth([0.0, 0.0], e, [30.0, 0.0], e) == 0.0
    assert np.isclose(contact.penetration_depth([0.0, 0.0], e, [9.0, 0.0], e), 1.0)


def numpy_bbox_overlap(a, b, pad):
    a_lo, a_hi = a.min(0), a.max(0)
    b_lo, b_hi = b.min(0), b.max(0)
    return bool(a_lo[0] - pad <= b_hi[0] and a_lo[1] - pad <= b_hi[1]
                and b_lo[0] - pad <= a_hi[0] and b_lo[1] - pad <= a_hi[1])


def oracle_resolve_contacts(polygons, compliances, pairs, sweeps=4, fixed=None):
    """Jacobi sweeps over the pairs, each pair's polygons built by resolve_pair itself."""
    polys = [np.array(p, dtype=float) for p in polygons]
    fixed = [False] * len(polys) if fixed is None else list(fixed)
    comp = [0.0 if fx else c for c, fx in zip(compliances, fixed)]
    for _ in range(sweeps):
        moves = [None] * len(polys)
        for i, k in pairs:
            if fixed[i] and fixed[k]:
                continue
            di, dk = contact.resolve_pair(polys[i], polys[k], comp[i], comp[k])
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


def test_resolve_contacts_equals_the_pair_by_pair_sweeps():
    rng = np.random.default_rng(9)
    moved = 0
    for _ in range(40):
        n = int(rng.integers(2, 7))
        polys = [circle(rng.uniform(0.0, 18.0, 2), rng.uniform(3.0, 6.0), phase=rng.uniform(0, 1))
                 for _ in range(n)]
        comp = list(rng.uniform(0.1, 1.0, n))
        fixed = list(rng.random(n) < 0.2)
        box = np.array([[p.min(0), p.max(0)] for p in polys])
        pairs = contact.box_pairs(box, 0.0)
        for a, b in pairs:
            assert contact._bbox_overlap(polys[a], polys[b], 0.3) == numpy_bbox_overlap(polys[a], polys[b], 0.3)
        got = contact.resolve_contacts(polys, comp, pairs, fixed=fixed)
        ref = oracle_resolve_contacts(polys, comp, pairs, fixed=fixed)
        for g, r in zip(got, ref):
            np.testing.assert_array_equal(g, r)
        moved += any(not np.array_equal(g, p) for g, p in zip(got, polys))
    assert moved > 20
