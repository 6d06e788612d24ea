"""Polygon geometry (cellshape.geometry.polygon): measures, normals, orientation fit, properties."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import ConvexHull

from cellshape.geometry import polygon as g
from cellshape.geometry import shapes

SQUARE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])  # CCW, side 2 um
ELLIPSE = shapes.ellipse(6.25, 4.0, 40)
ASTROID = shapes.hypocycloid(20 / math.sqrt(6), 5 / math.sqrt(6), 40)


# ------------------------------------------------------------------ basic measures


def test_square_measures():
    assert g.area(SQUARE) == 4.0
    assert g.perimeter(SQUARE) == 8.0
    assert g.csi(SQUARE) == pytest.approx(np.pi / 4, rel=1e-15)
    np.testing.assert_array_equal(g.centre(SQUARE), [1.0, 1.0])
    assert g.area(SQUARE[::-1]) == -4.0  # clockwise: negative signed area
    assert g.signed_area(SQUARE) == g.area(SQUARE)
    assert g.is_ccw(SQUARE) and not g.is_ccw(SQUARE[::-1])


def test_centre_is_node_mean_not_area_centroid():
    # nodes crowded on one side: node mean differs from the area centroid (1, 1)
    x = np.array([[0, 0], [2, 0], [2, 2], [1.9, 2], [1.8, 2], [0, 2]], dtype=float)
    np.testing.assert_allclose(g.centre(x), x.mean(axis=0))
    assert not np.allclose(g.centre(x), [1.0, 1.0])


def test_square_segments_and_inward_normals():
    m, length, n = g.segments(SQUARE)
    np.testing.assert_array_equal(m, [[1, 0], [2, 1], [1, 2], [0, 1]])
    np.testing.assert_array_equal(length, [2, 2, 2, 2])
    np.testing.assert_allclose(n, [[0, 1], [-1, 0], [0, -1], [1, 0]], atol=1e-15)


@pytest.mark.parametrize("x", [SQUARE, ELLIPSE, ASTROID], ids=["square", "ellipse", "astroid"])
def test_segment_identities(x):
    x = x + np.array([3.0, -7.0])
    m, length, n = g.segments(x)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, rtol=1e-15)
    assert np.sum(length) == pytest.approx(g.perimeter(x), rel=1e-14)
    # a closed polygon: sum_j n_j dGamma_j = 0 (the traction of a uniform P has no net force)
    np.testing.assert_allclose(np.sum(n * length[:, None], axis=0), 0.0, atol=1e-12)
    # divergence theorem with the outward normal -n: sum (m_j . -n_j) dGamma_j = 2 A
    # (exact for polygons: x . n is linear along a segment, the midpoint rule is exact)
    flux = -np.sum(np.einsum("ij,ij->i", m, n) * length)
    assert flux == pytest.approx(2 * g.area(x), rel=1e-12)
    # inward: the segment normal points to the node mean for star-shaped cells
    assert np.all(np.einsum("ij,ij->i", g.centre(x) - m, n) > 0)


def test_stacks_match_single_polygons():
    rng = np.random.default_rng(7)
    base = np.stack([ELLIPSE, ASTROID, shapes.circle(5, 40)])
    stack = base[None] * rng.uniform(0.5, 2, (2, 3, 1, 1)) + rng.normal(size=(2, 3, 1, 2))
    assert stack.shape == (2, 3, 40, 2)
    for func in (g.area, g.perimeter, g.csi, g.centre):
        out = func(stack)
        ref = np.array([[func(stack[i, j]) for j in range(3)] for i in range(2)])
        np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-14)
    m, length, n = g.segments(stack)
    m1, l1, n1 = g.segments(stack[1, 2])
    np.testing.assert_allclose(m[1, 2], m1)
    np.testing.assert_allclose(length[1, 2], l1)
    np.testing.assert_allclose(n[1, 2], n1)
    assert np.all(g.is_simple(stack))


def test_is_simple_detects_self_intersection():
    bowtie = np.array([[0, 0], [1, 1], [1, 0], [0, 1]], dtype=float)
    assert not g.is_simple(bowtie)
    assert g.is_simple(SQUARE)
    folded = ELLIPSE.copy()
    folded[5] = [-7.0, 0.0]  # a node pulled across the cell
    assert not g.is_simple(folded)
    np.testing.assert_array_equal(g.is_simple(np.stack([SQUARE, bowtie])), [True, False])


def _shapely_simple(x) -> bool:
    import shapely
    return bool(shapely.is_simple(shapely.linearrings(x)))


# hand-made rings of every degenerate kind, with shapely's answer checked below
DEGENERATE = {
    "vertex touches vertex": [[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 1]],
    "vertex on a segment": [[0, 0], [4, 0], [4, 2], [2, 0.0], [0, 2]],
    "collinear overlap": [[0, 0], [3, 0], [3, 1], [2, 1], [2, 0], [1, 0], [1, -1], [0, -1]],
    "spike doubling back": [[0, 0], [2, 0], [1, 0], [1, 2]],
    "straight node": [[0, 0], [1, 0], [2, 0], [2, 2]],
    "repeated node": [[0, 0], [2, 0], [2, 0], [0, 2]],
    "repeated nodes, turn": [[0, 0], [2, 0], [2, 0], [2, 0], [1, 2], [0, 2]],
    "closing node repeated": [[0, 0], [2, 0], [1, 2], [0, 0]],
    "first node repeated": [[0, 0], [0, 0], [2, 0], [1, 2], [0, 2]],
    "ring through its start": [[0, 0], [2, 0], [0, 0], [-1, 1], [-1, -1]],
    "A-B-A": [[0, 0], [1, 0], [0, 0]],
    "A-B-B": [[0, 0], [1, 0], [1, 0]],
    "one point": [[3, 3], [3, 3], [3, 3], [3, 3]],
    "flat triangle": [[0, 0], [1, 0], [2, 0]],
    "triangle": [[0, 0], [1, 0], [0, 1]],
}


@pytest.mark.parametrize("name", sorted(DEGENERATE))
def test_is_simple_degenerate_rings_as_shapely(name):
    x = np.asarray(DEGENERATE[name], dtype=float)
    assert g.is_simple(x) == _shapely_simple(x)
    # the answer does not depend on where the ring starts, its direction or a translation
    for y in (np.roll(x, 2, axis=0), x[::-1], x + [1e3, -7.25]):
        assert g.is_simple(y) == _shapely_simple(y)


def _random_ring(rng):
    """Random rings, many of them degenerate or nearly so (see the kinds)."""
    kind = int(rng.integers(9))
    n = int(rng.integers(3, 14))
    if kind == 0:                         # a coarse grid: repeated nodes, overlaps, touches
        return rng.integers(0, 4, size=(n, 2)).astype(float)
    if kind == 1:                         # star-shaped (mostly simple)
        th = np.sort(rng.uniform(0, 2 * np.pi, n))
        return rng.uniform(0.2, 1, n)[:, None] * np.c_[np.cos(th), np.sin(th)]
    if kind == 2:                         # random nodes (mostly self-intersecting)
        return rng.normal(size=(n, 2))
    if kind in (3, 4):                    # a node put on a segment by rounded interpolation,
        x = (rng.integers(0, 6, size=(n, 2)).astype(float) if kind == 3 else
             rng.normal(size=(n, 2)) * rng.choice([1e-3, 1.0, 100.0, 1e5]))
        a, c = rng.integers(n, size=2)    # so that the orientations fall to double-double
        x[c] = x[a] + rng.uniform() * (x[(a + 1) % n] - x[a])
        for _ in range(int(rng.integers(0, 4))):     # and a few ulps off it
            d = int(rng.integers(2))
            x[c, d] = np.nextafter(x[c, d], rng.choice([-np.inf, np.inf]))
        return x
    if kind == 5:                         # repeated nodes and an explicit closing node
        x = rng.integers(0, 5, size=(n, 2)).astype(float)
        for _ in range(int(rng.integers(1, 3))):
            i = int(rng.integers(len(x)))
            x = np.insert(x, i, x[i], axis=0)
        return np.vstack([x, x[:1]]) if rng.uniform() < 0.5 else x
    if kind == 6:                         # nodes on one line (overlaps, spikes)
        s = rng.integers(0, 5, n).astype(float)
        return s[:, None] * rng.normal(size=2) + rng.integers(0, 2, size=(n, 2)) * (rng.uniform() < 0.5)
    # a cell outline pinched: two nodes brought together (touching) or nearly (kinds 7, 8;
    # > 48 nodes take the kernel's sweep)
    m = int(rng.integers(6, 40)) if kind == 7 else int(rng.integers(49, 160))
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    x = 100.0 + 9.0 * np.c_[np.cos(th), np.sin(th)] + rng.normal(size=(m, 2)) * rng.choice([0, 1e-3])
    j = int(rng.integers(2, m - 1))
    mid = 0.5 * (x[0] + x[j])
    x[0] = mid
    x[j] = mid + rng.normal(size=2) * rng.choice([0.0, 1e-14, 1e-12, 1e-2])
    return x


def test_is_simple_matches_shapely_on_random_rings():
    rng = np.random.default_rng(20240607)
    answers = {True: 0, False: 0}
    for _ in range(30000):
        x = _random_ring(rng)
        expected = _shapely_simple(x)
        assert g.is_simple(x) == expected, repr(x)
        answers[expected] += 1
    assert min(answers.values()) > 5000       # both answers are well represented


def test_is_simple_stacks_and_input_checks():
    rng = np.random.default_rng(3)
    rings = np.stack([rng.integers(0, 4, size=(7, 2)).astype(float) for _ in range(60)])
    stack = rings.reshape(3, 20, 7, 2)
    out = g.is_simple(stack)
    assert out.shape == (3, 20) and out.dtype == bool
    np.testing.assert_array_equal(out.ravel(), [_shapely_simple(r) for r in rings])
    assert 0 < out.sum() < out.size
    assert isinstance(g.is_simple(SQUARE), bool)
    assert g.is_simple(np.zeros((0, 5, 2))).shape == (0,)
    for bad in (np.nan, np.inf):
        x = SQUARE.copy()
        x[2, 1] = bad
        with pytest.raises(ValueError, match="finite"):
            g.is_simple(x)
        with pytest.raises(ValueError, match="finite"):
            g.is_simple(np.stack([SQUARE, x]))
    with pytest.raises(ValueError, match="polygon"):
        g.is_simple(np.zeros((2, 2)))                 # N < 3 nodes


@pytest.mark.parametrize("bad", [np.zeros((2, 2)), np.zeros((5, 3)), np.zeros(4)])
def test_bad_polygon_shapes(bad):
    with pytest.raises(ValueError, match="polygon"):
        g.area(bad)


# ------------------------------------------------------------------ rotation, orientation


def test_rotation_matrix():
    b = g.rotation(0.7)
    np.testing.assert_allclose(b @ b.T, np.eye(2), atol=1e-15)
    assert np.linalg.det(b) == pytest.approx(1.0)
    np.testing.assert_allclose(g.rotation(0.3) @ g.rotation(-1.1), g.rotation(-0.8), atol=1e-15)
    np.testing.assert_allclose(b @ [1.0, 0.0], [np.cos(0.7), np.sin(0.7)])
    phis = np.array([0.1, 2.0, -3.0])
    np.testing.assert_allclose(g.rotation(phis)[1], g.rotation(2.0))
    np.testing.assert_allclose(g.rotate(ELLIPSE, 0.7), ELLIPSE @ b.T, atol=1e-14)


ANGLES = [0.0, 0.3, np.pi / 2, 3.0, np.pi, 3.5, 2 * np.pi - 1e-9, 5.9, 7.5, 13.0, -0.7, -2.9, -4.0, -10.0]


@pytest.mark.parametrize("xhat", [ELLIPSE, ASTROID], ids=["ellipse", "astroid"])
@pytest.mark.parametrize("phi0", ANGLES)
def test_orientation_recovers_rotation_and_translation(xhat, phi0):
    x = g.rotate(xhat, phi0) + np.array([123.4, -56.7])
    err = g.wrap_angle(g.orientation(xhat, x) - phi0)
    assert abs(err) < 1e-12


def test_orientation_stack_vectorised():
    phis = np.array(ANGLES)
    x = g.rotate(ELLIPSE[None], phis) + np.arange(len(phis))[:, None, None]
    err = g.wrap_angle(g.orientation(ELLIPSE, x) - phis)
    assert np.max(np.abs(err)) < 1e-12


def test_orientation_is_the_least_squares_argmin():
    rng = np.random.default_rng(11)
    x = g.rotate(ASTROID, 2.2) + rng.normal(scale=0.8, size=ASTROID.shape) + 5.0
    y = x - x.mean(axis=0)
    grid = np.linspace(-np.pi, np.pi, 20001)
    cost = np.sum((g.rotate(ASTROID[None], grid) - y) ** 2, axis=(-1, -2))
    phi = g.orientation(ASTROID, x)
    best = np.sum((g.rotate(ASTROID, phi) - y) ** 2)
    assert best <= cost.min() + 1e-9
    assert abs(g.wrap_angle(phi - grid[np.argmin(cost)])) < 2 * np.pi / 20000


@pytest.mark.parametrize("xhat", [ELLIPSE, ASTROID], ids=["ellipse", "astroid"])
def test_orientation_unbiased_under_isotropic_noise(xhat):
    """Over many seeds the fit error has zero mean (within 4 standard errors)."""
    n_seeds, sigma, phi0 = 2000, 0.5, 2.4
    seeds = np.random.SeedSequence(20240601).spawn(n_seeds)
    noise = np.stack([np.random.default_rng(s).normal(scale=sigma, size=xhat.shape) for s in seeds])
    x = g.rotate(xhat, phi0) + noise + np.array([10.0, 20.0])
    err = g.wrap_angle(g.orientation(xhat, x) - phi0)
    mean, sd = err.mean(), err.std(ddof=1)
    assert abs(mean) < 4 * sd / math.sqrt(n_seeds), (mean, sd)
    # linearised spread: err ~ (sum xhat x noise) / sum |xhat|^2, sd = sigma / sqrt(sum |xhat|^2)
    sd_lin = sigma / math.sqrt(np.sum(xhat**2))
    assert sd == pytest.approx(sd_lin, rel=0.05)


def test_wrap_angle():
    np.testing.assert_allclose(g.wrap_angle([0, np.pi / 2, 3 * np.pi / 2, -7.0]), [0, np.pi / 2, -np.pi / 2, -7.0 + 2 * np.pi])
    assert -np.pi <= g.wrap_angle(np.pi) < np.pi


# ------------------------------------------------------------------ hypothesis properties

coords = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


@st.composite
def convex_polygons(draw):
    """A random convex CCW polygon: the hull of 3..30 random points (um)."""
    k = draw(st.integers(3, 30))
    pts = draw(arrays(float, (k, 2), elements=coords))
    try:
        hull = ConvexHull(pts)
    except Exception:  # degenerate (collinear/duplicate) point sets
        assume(False)
    x = pts[hull.vertices]  # scipy orders 2-D hull vertices counter-clockwise
    assume(g.perimeter(x) > 1e-3 and g.csi(x) > 1e-3)
    return x


@st.composite
def star_polygons(draw):
    """A random star-shaped (generally non-convex) CCW polygon about a random centre.

    Consecutive nodes are less than pi apart in angle about the centre (jitter <= 0.2 of
    the 2 pi / k spacing for a triangle, 0.4 otherwise), so every triangle (centre, x_j,
    x_{j+1}) is counter-clockwise and the polygon is star-shaped about the centre."""
    k = draw(st.integers(3, 40))
    radii = np.array(draw(st.lists(st.floats(0.5, 20), min_size=k, max_size=k)))
    bound = 0.2 if k == 3 else 0.4
    jitter = np.array(draw(st.lists(st.floats(-bound, bound), min_size=k, max_size=k)))
    t = 2 * np.pi * (np.arange(k) + jitter) / k
    c = np.array([draw(coords), draw(coords)])
    return c + radii[:, None] * np.column_stack([np.cos(t), np.sin(t)])


polygons = st.one_of(convex_polygons(), star_polygons())
angles = st.floats(-20, 20, allow_nan=False)
shifts = arrays(float, (2,), elements=coords)
PROPS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


@PROPS
@given(polygons, angles, shifts)
def test_area_perimeter_csi_invariant_under_rigid_motion(x, phi, shift):
    y = g.rotate(x, phi) + shift
    scale = np.max(np.abs(x)) ** 2 + 1.0
    assert g.area(y) == pytest.approx(g.area(x), rel=1e-9, abs=1e-11 * scale)
    assert g.perimeter(y) == pytest.approx(g.perimeter(x), rel=1e-9)
    assert g.csi(y) == pytest.approx(g.csi(x), rel=1e-8, abs=1e-12)
    np.testing.assert_allclose(g.centre(y), g.rotate(g.centre(x)[None], phi)[0] + shift, atol=1e-9)


@PROPS
@given(polygons, st.floats(0.01, 100))
def test_scaling(x, s):
    assert g.area(s * x) == pytest.approx(s**2 * g.area(x), rel=1e-9)
    assert g.perimeter(s * x) == pytest.approx(s * g.perimeter(x), rel=1e-9)
    assert g.csi(s * x) == pytest.approx(g.csi(x), rel=1e-9)


@PROPS
@given(polygons)
def test_csi_bounded_by_regular_polygon(x):
    """Discrete isoperimetric inequality: CSI <= (pi/N)/tan(pi/N) < 1 for any N-gon."""
    n = len(x)
    bound = (np.pi / n) / np.tan(np.pi / n)
    c = g.csi(x)
    assert 0 < c <= bound * (1 + 1e-12) and bound < 1


@PROPS
@given(convex_polygons())
def test_convex_polygons_ccw_simple_and_normals_inward(x):
    assert g.area(x) > 0 and g.is_simple(x)
    m, _, n = g.segments(x)
    # every node lies on the inner side of every edge of a convex polygon
    side = np.einsum("jk,ijk->ij", n, x[:, None, :] - m[None, :, :])
    assert np.all(side >= -1e-9 * (1 + np.max(np.abs(x))))


@PROPS
@given(star_polygons())
def test_star_polygons_ccw_and_simple(x):
    assert g.area(x) > 0 and g.is_simple(x)


@PROPS
@given(polygons, st.integers(0, 50))
def test_node_relabelling(x, k):
    scale = np.max(np.abs(x)) ** 2 + 1.0
    assert g.area(np.roll(x, k, axis=0)) == pytest.approx(g.area(x), rel=1e-9, abs=1e-11 * scale)
    assert g.area(x[::-1]) == pytest.approx(-g.area(x), rel=1e-9, abs=1e-11 * scale)
    assert g.perimeter(x[::-1]) == pytest.approx(g.perimeter(x), rel=1e-12)


@PROPS
@given(polygons, shifts)
def test_divergence_theorem(x, shift):
    x = x + shift
    m, length, n = g.segments(x)
    flux = -np.sum(np.einsum("ij,ij->i", m, n) * length)
    scale = np.max(np.abs(x)) * g.perimeter(x)
    assert flux == pytest.approx(2 * g.area(x), rel=1e-9, abs=1e-12 * scale)


@PROPS
@given(polygons, angles, shifts)
def test_orientation_recovered_for_random_shapes(x, phi, shift):
    xhat = x - x.mean(axis=0)
    y = g.rotate(xhat, phi) + shift
    assert abs(g.wrap_angle(g.orientation(xhat, y) - phi)) < 1e-9
