"""Tests of cellshape.fields.coupling: point location, interpolation, point loads, gradients."""
import math

import numpy as np
import pytest
from scipy.special import erf
from skfem import Basis, ElementTriP1

from cellshape.fields.coupling import (GradientRecovery, gaussian_load, interpolate,
                                       interpolation_matrix, locate, point_load)
from cellshape.fields.mesh import graded_grid, uniform_grid

MESHES = {
    "uniform": lambda: uniform_grid(12.0, 7.0, 1.1, origin=(-3.0, 2.0)),
    "graded": lambda: graded_grid(100.0, 80.0, 0.8, 12.0, x_band=(30, 60), y_band=(35, 45),
                                  origin=(5.0, -10.0)),
}


def bary_in(mesh, elements, pts):
    """Brute-force barycentric coordinates of pts (n,2) in the given triangles (n,)."""
    X = mesh.p[:, mesh.t[:, elements]]  # (2, 3, n)
    T = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]], axis=1)  # (2, 2, n)
    rhs = pts.T - X[:, 0]
    l12 = np.linalg.solve(np.moveaxis(T, -1, 0), rhs.T[:, :, None])[:, :, 0]
    return np.column_stack([1 - l12.sum(axis=1), l12])


def check_located(mesh, pts, located, tol=1e-12):
    """Weights valid, reproduce the point, and agree with a brute-force computation."""
    assert located.elements.shape == (len(pts),)
    assert located.bary.shape == (len(pts), 3)
    assert np.all(located.elements >= 0) and np.all(located.elements < mesh.n_elements)
    assert np.all(located.bary >= -tol) and np.all(located.bary <= 1 + tol)
    np.testing.assert_allclose(located.bary.sum(axis=1), 1.0, atol=tol)
    verts = mesh.p[:, mesh.t[:, located.elements]]  # (2, 3, n)
    recon = np.einsum("dkn,nk->nd", verts, located.bary)
    scale = max(np.ptp(mesh.xs), np.ptp(mesh.ys))
    np.testing.assert_allclose(recon, pts, atol=tol * scale)
    np.testing.assert_allclose(located.bary, bary_in(mesh, located.elements, pts), atol=1e-9)


def brute_force_containing(mesh, pts, tol=1e-12):
    """Boolean (n, ne): which triangles contain each point (all of them, by brute force)."""
    out = np.zeros((len(pts), mesh.n_elements), dtype=bool)
    allel = np.arange(mesh.n_elements)
    for k, q in enumerate(pts):  # test-only loop over a few points
        lam = bary_in(mesh, allel, np.repeat(q[None], mesh.n_elements, axis=0))
        out[k] = np.all(lam >= -tol, axis=1)
    return out


@pytest.mark.parametrize("name", MESHES)
def test_locate_random_points_against_brute_force(name):
    mesh = MESHES[name]()
    rng = np.random.default_rng(0)
    x0, x1, y0, y1 = mesh.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 2000), rng.uniform(y0, y1, 2000)])
    loc = locate(mesh, pts)
    check_located(mesh, pts, loc)
    some = pts[:40]
    contains = brute_force_containing(mesh, some)
    assert np.all(contains[np.arange(40), loc.elements[:40]])
    # agrees with scikit-fem's own point location where skfem can answer
    finder = mesh.skfem.element_finder()
    sk = finder(some[:, 0], some[:, 1])
    np.testing.assert_array_equal(sk, loc.elements[:40])


@pytest.mark.parametrize("name", MESHES)
def test_locate_vertices_edges_and_boundary(name):
    mesh = MESHES[name]()
    p, t = mesh.p, mesh.t
    verts = p.T
    # midpoints and quarter points of every edge: horizontal, vertical, diagonal
    edges = np.hstack([t[[0, 1]], t[[1, 2]], t[[2, 0]]])
    a, b = p[:, edges[0]].T, p[:, edges[1]].T
    on_edges = np.vstack([0.5 * (a + b), 0.75 * a + 0.25 * b])
    x0, x1, y0, y1 = mesh.bounds
    rng = np.random.default_rng(1)
    s = rng.uniform(0, 1, 50)
    boundary = np.vstack([
        np.column_stack([x0 + s * (x1 - x0), np.full(50, y0)]),
        np.column_stack([x0 + s * (x1 - x0), np.full(50, y1)]),
        np.column_stack([np.full(50, x0), y0 + s * (y1 - y0)]),
        np.column_stack([np.full(50, x1), y0 + s * (y1 - y0)]),
        [[x0, y0], [x1, y0], [x0, y1], [x1, y1]],
    ])
    for pts in (verts, on_edges, boundary):
        loc = locate(mesh, pts)
        check_located(mesh, pts, loc)
    # a vertex gets weight exactly one on itself
    loc = locate(mesh, verts)
    own = mesh.t[:, loc.elements].T == np.arange(mesh.n_vertices)[:, None]
    assert np.all(own.sum(axis=1) == 1)
    np.testing.assert_allclose(loc.bary[own], 1.0, atol=1e-12)


@pytest.mark.parametrize("name", MESHES)
@pytest.mark.parametrize("distance", [1e-14, 1e-9, 1.0, 1e4])
def test_locate_points_outside_are_clamped_to_nearest_boundary_point(name, distance):
    mesh = MESHES[name]()
    x0, x1, y0, y1 = mesh.bounds
    rng = np.random.default_rng(2)
    xm = rng.uniform(x0, x1, 20)
    ym = rng.uniform(y0, y1, 20)
    inside_pts = np.vstack([
        np.column_stack([xm, np.full(20, y0)]), np.column_stack([xm, np.full(20, y1)]),
        np.column_stack([np.full(20, x0), ym]), np.column_stack([np.full(20, x1), ym]),
        [[x0, y0], [x1, y1]],
    ])
    push = np.vstack([np.tile([0, -1], (20, 1)), np.tile([0, 1], (20, 1)),
                      np.tile([-1, 0], (20, 1)), np.tile([1, 0], (20, 1)), [[-1, -1], [1, 1]]])
    outside = inside_pts + distance * push
    loc = locate(mesh, outside)
    check_located(mesh, inside_pts, loc)  # the weights describe the clamped point


def test_locate_rejects_nan():
    mesh = uniform_grid(1.0, 1.0, 0.25)
    with pytest.raises(ValueError, match="NaN"):
        locate(mesh, np.array([[0.5, 0.5], [np.nan, 0.2]]))
    with pytest.raises(ValueError):
        locate(mesh, np.zeros((3, 3)))


@pytest.mark.parametrize("name", MESHES)
def test_interpolate_reproduces_linear_fields(name):
    mesh = MESHES[name]()
    x, y = mesh.p
    rng = np.random.default_rng(4)
    x0, x1, y0, y1 = mesh.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 500), rng.uniform(y0, y1, 500)])
    loc = locate(mesh, pts)
    f = 2.0 - 0.3 * x + 0.7 * y
    g = np.column_stack([f, x * y * 0 + 1.5 * x])
    np.testing.assert_allclose(interpolate(mesh, f, loc), 2.0 - 0.3 * pts[:, 0] + 0.7 * pts[:, 1],
                               rtol=1e-12, atol=1e-10)
    vec = interpolate(mesh, g, loc)
    assert vec.shape == (500, 2)
    np.testing.assert_allclose(vec[:, 1], 1.5 * pts[:, 0], rtol=1e-12)
    P = interpolation_matrix(mesh, loc)
    np.testing.assert_allclose(P @ f, interpolate(mesh, f, loc), rtol=1e-13)
    # the same as scikit-fem's probes
    probes = Basis(mesh.skfem, ElementTriP1()).probes(pts.T)
    h = np.sin(x / 7.0) * np.cos(y / 5.0)
    np.testing.assert_allclose(probes @ h, interpolate(mesh, h, loc), atol=1e-13)


@pytest.mark.parametrize("name", MESHES)
def test_point_load_resultant_and_moment(name):
    mesh = MESHES[name]()
    rng = np.random.default_rng(5)
    x0, x1, y0, y1 = mesh.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 300), rng.uniform(y0, y1, 300)])
    F = rng.normal(size=(300, 2))
    loc = locate(mesh, pts)
    b = point_load(mesh, loc, F)
    assert b.shape == (mesh.n_vertices, 2)
    np.testing.assert_allclose(b.sum(axis=0), F.sum(axis=0), rtol=1e-12, atol=1e-12)
    # P1 reproduces linear functions, so the torque (first moment) is exact too
    torque = lambda X, G: np.sum(X[:, 0] * G[:, 1] - X[:, 1] * G[:, 0])
    assert torque(mesh.p.T, b) == pytest.approx(torque(pts, F), rel=1e-10, abs=1e-9)
    scalar = point_load(mesh, loc, F[:, 0])
    np.testing.assert_allclose(scalar, b[:, 0], rtol=1e-13, atol=1e-15)
    # = Dirac delta tested against skfem's basis; interleaved ravel = skfem vector DOFs
    probes = Basis(mesh.skfem, ElementTriP1()).probes(pts.T)
    np.testing.assert_allclose(b, probes.T @ F, atol=1e-12)


@pytest.mark.parametrize("name", MESHES)
def test_point_load_continuous_across_edges(name):
    mesh = MESHES[name]()
    p, t = mesh.p, mesh.t
    rng = np.random.default_rng(6)
    e = rng.integers(0, mesh.n_elements, 30)
    # a point on each kind of edge of random triangles, moved across it by +-delta
    a, b = p[:, t[0, e]].T, p[:, t[2, e]].T  # diagonal (lower half) / vertical (upper)
    c, d = p[:, t[0, e]].T, p[:, t[1, e]].T
    base = np.vstack([0.3 * a + 0.7 * b, 0.6 * c + 0.4 * d])
    F = rng.normal(size=(base.shape[0], 2))
    for direction in ([1.0, 0.0], [0.0, 1.0], [1.0, -1.0]):
        for delta in (1e-3, 1e-6):
            shift = delta * np.asarray(direction)
            b_minus = point_load(mesh, locate(mesh, base - shift), F)
            b_plus = point_load(mesh, locate(mesh, base + shift), F)
            # Lipschitz: the change is O(delta |F| / h), never a jump of order |F|
            bound = 4 * delta * np.abs(F).sum() * np.sqrt(2) / mesh.h_min
            assert np.abs(b_plus - b_minus).sum() <= bound


def test_gaussian_load_mass_moment_and_boundary_loss():
    mesh = uniform_grid(40.0, 30.0, 1.0)
    rng = np.random.default_rng(7)
    width = 1.3
    pts = np.column_stack([rng.uniform(10, 30, 50), rng.uniform(10, 20, 50)])
    F = rng.normal(size=(50, 2))
    b = gaussian_load(mesh, pts, F, width)
    # the Gaussian integrates to one (cut-off at 4 widths loses ~1e-4)
    np.testing.assert_allclose(b.sum(axis=0), F.sum(axis=0), rtol=3e-4, atol=3e-4 * np.abs(F).sum())
    # symmetric kernel: the first moment of each force is at its point
    for k in range(2):
        assert np.dot(mesh.p[0], b[:, k]) == pytest.approx(np.dot(pts[:, 0], F[:, k]),
                                                           rel=1e-3, abs=1e-3 * np.abs(F).sum())
    # near a straight boundary the mass inside is (1 + erf(d / (sqrt 2 eps))) / 2
    for d in (0.0, 0.5, 1.0, 2.0):
        q = np.array([[20.0, d]])
        mass = gaussian_load(mesh, q, np.array([1.0]), width).sum()
        assert mass == pytest.approx(0.5 * (1 + erf(d / (math.sqrt(2) * width))), abs=3e-4)


@pytest.mark.parametrize("h", [0.5, 2.0, 4.0])
def test_gaussian_load_quadrature_resolves_coarse_elements(h):
    """Tested against a smooth quadratic-free field, the smoothed load equals the exact
    Gaussian average, independent of how coarse the elements are (h/eps up to 4)."""
    mesh = uniform_grid(60.0, 60.0, h, origin=(-30.0, -30.0))
    width = 1.0
    x, y = mesh.p
    pts = np.array([[0.3, -0.7], [5.1, 4.4]])
    # linear test function: int delta_eps phi_i f_i = f(x_j) exactly (P1 interpolant of f
    # is f)
    f = 1.0 + 0.2 * x - 0.1 * y
    b = gaussian_load(mesh, pts, np.array([1.0, 2.0]), width)
    assert b @ f == pytest.approx(1.0 * (1 + 0.06 + 0.07) + 2.0 * (1 + 1.02 - 0.44), rel=2e-4)


def test_gaussian_load_tends_to_point_load():
    mesh = uniform_grid(20.0, 20.0, 0.5)
    x, y = mesh.p
    g = np.sin(x / 3.0) * np.cos(y / 4.0)
    pts = np.array([[7.3, 9.1], [12.2, 5.55]])
    F = np.array([1.0, -0.5])
    ref = point_load(mesh, locate(mesh, pts), F) @ g
    errs = [abs(gaussian_load(mesh, pts, F, w) @ g - ref) for w in (0.4, 0.2, 0.1, 0.05)]
    assert errs[-1] < 0.05 * errs[0]
    assert errs[-1] < 2e-3


@pytest.mark.parametrize("name", MESHES)
def test_gradient_recovery_exact_for_linear_fields(name):
    mesh = MESHES[name]()
    x, y = mesh.p
    rec = GradientRecovery(mesh)
    f = 3.0 + 0.25 * x - 1.5 * y
    np.testing.assert_allclose(rec.recover(f), np.tile([0.25, -1.5], (mesh.n_vertices, 1)),
                               atol=1e-11)
    np.testing.assert_allclose(rec.element_gradient(f),
                               np.tile([0.25, -1.5], (mesh.n_elements, 1)), atol=1e-11)
    np.testing.assert_allclose((rec.G @ f).reshape(-1, 2), rec.recover(f))


def test_gradient_recovery_converges_for_smooth_field():
    def field(x, y):
        return np.sin(1.3 * x + 0.4) * np.exp(0.5 * y), np.column_stack([
            1.3 * np.cos(1.3 * x + 0.4) * np.exp(0.5 * y), 0.5 * np.sin(1.3 * x + 0.4) * np.exp(0.5 * y)])

    errs, errs_p0, hs = [], [], []
    rng = np.random.default_rng(8)
    pts = rng.uniform(0.0, 2.0, size=(400, 2))
    for n in (8, 16, 32, 64):
        mesh = uniform_grid(2.0, 2.0, 2.0 / n)
        f, _ = field(*mesh.p)
        rec = GradientRecovery(mesh)
        loc = locate(mesh, pts)
        g = interpolate(mesh, rec.recover(f), loc)
        _, exact = field(pts[:, 0], pts[:, 1])
        errs.append(np.sqrt(np.mean(np.sum((g - exact) ** 2, axis=1))))
        gp0 = rec.element_gradient(f)[loc.elements]
        errs_p0.append(np.sqrt(np.mean(np.sum((gp0 - exact) ** 2, axis=1))))
        hs.append(2.0 / n)
    rates = np.diff(np.log(errs)) / np.diff(np.log(hs))
    rates_p0 = np.diff(np.log(errs_p0)) / np.diff(np.log(hs))
    assert np.all(rates > 1.4), rates  # recovered gradient: better than first order
    assert np.all(np.abs(rates_p0 - 1.0) < 0.15), rates_p0  # raw P0 gradient: first order
    assert errs[-1] < 0.2 * errs_p0[-1]


@pytest.mark.parametrize("name", MESHES)
def test_local_gradient_recovery_equals_the_global_one(name):
    """GradientRecovery.at (rows of G at the points' vertices only) == interpolate(recover)."""
    mesh = MESHES[name]()
    rng = np.random.default_rng(3)
    x0, x1, y0, y1 = mesh.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 300), rng.uniform(y0, y1, 300)])
    pts[:4] = [[x0, y0], [x1, y1], [x0, y1], mesh.p[:, mesh.n_vertices // 2]]  # corners, a vertex
    loc = locate(mesh, pts)
    rec = GradientRecovery(mesh)
    f = rng.standard_normal(mesh.n_vertices)
    F = rng.standard_normal((mesh.n_vertices, 2))
    g = interpolate(mesh, rec.recover(f), loc)
    np.testing.assert_allclose(rec.at(f, loc), g, rtol=0, atol=1e-13 * np.abs(g).max())
    G = np.stack([interpolate(mesh, rec.recover(F[:, k]), loc) for k in range(2)], axis=1)
    np.testing.assert_allclose(rec.at(F, loc), G, rtol=0, atol=1e-13 * np.abs(G).max())
    # and it is exact for a linear vector field: [:, i, j] = d F_i / d x_j
    x, y = mesh.p
    lin = np.column_stack([1.0 + 0.5 * x - 2.0 * y, 0.25 * x + 3.0 * y])
    np.testing.assert_allclose(rec.at(lin, loc), np.tile([[0.5, -2.0], [0.25, 3.0]], (300, 1, 1)),
                               atol=1e-11)


def test_located_points_slice_like_arrays():
    mesh = MESHES["graded"]()
    pts = np.random.default_rng(4).uniform(10.0, 60.0, size=(20, 2))
    loc = locate(mesh, pts)
    part = loc[5:9]
    again = locate(mesh, pts[5:9])
    assert len(part) == 4
    np.testing.assert_array_equal(part.elements, again.elements)
    np.testing.assert_array_equal(part.bary, again.bary)
