"""Tests of cellshape.fields.mesh: the tensor-product triangular grid and graded grid lines."""
import numpy as np
import pytest
from skfem import Basis, ElementTriP1, Functional

from cellshape.fields.mesh import GridMesh, graded_grid, graded_lines, uniform_grid


def signed_areas(mesh):
    x, y = mesh.p[0, mesh.t], mesh.p[1, mesh.t]
    return 0.5 * ((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))


MESHES = {
    "uniform": lambda: uniform_grid(12.0, 7.0, 1.1, origin=(-3.0, 2.0)),
    "graded": lambda: graded_grid(400.0, 400.0, 1.5, 40.0, x_band=(130, 260), y_band=(185, 215)),
}


@pytest.mark.parametrize("name", MESHES)
def test_topology_orientation_and_areas(name):
    mesh = MESHES[name]()
    nx, ny = mesh.xs.size - 1, mesh.ys.size - 1
    assert mesh.n_vertices == (nx + 1) * (ny + 1) == mesh.p.shape[1]
    assert mesh.n_elements == 2 * nx * ny == mesh.t.shape[1]
    # vertex numbering k = i + (nx+1) j
    k = np.arange(mesh.n_vertices)
    np.testing.assert_array_equal(mesh.p[0], mesh.xs[k % (nx + 1)])
    np.testing.assert_array_equal(mesh.p[1], mesh.ys[k // (nx + 1)])
    # counter-clockwise and the tabulated areas are the true ones, tiling the rectangle
    a = signed_areas(mesh)
    assert np.all(a > 0)
    np.testing.assert_allclose(mesh.element_areas, a, rtol=1e-12)
    x0, x1, y0, y1 = mesh.bounds
    assert a.sum() == pytest.approx((x1 - x0) * (y1 - y0), rel=1e-12)
    # every vertex used, every element has three distinct vertices
    assert np.unique(mesh.t).size == mesh.n_vertices
    assert np.all(np.diff(np.sort(mesh.t, axis=0), axis=0) > 0)


@pytest.mark.parametrize("name", MESHES)
def test_element_index_layout(name):
    mesh = MESHES[name]()
    rng = np.random.default_rng(3)
    i = rng.integers(0, mesh.nx, 50)
    j = rng.integers(0, mesh.ny, 50)
    v00 = i + (mesh.nx + 1) * j
    lower = mesh.t[:, mesh.element_index(i, j, 0)]
    upper = mesh.t[:, mesh.element_index(i, j, 1)]
    np.testing.assert_array_equal(lower, np.stack([v00, v00 + 1, v00 + mesh.nx + 2]))
    np.testing.assert_array_equal(upper, np.stack([v00, v00 + mesh.nx + 2, v00 + mesh.nx + 1]))


@pytest.mark.parametrize("name", MESHES)
def test_skfem_mesh_is_the_same_mesh(name):
    mesh = MESHES[name]()
    sk = mesh.skfem
    np.testing.assert_array_equal(sk.p, mesh.p)
    np.testing.assert_array_equal(sk.t, mesh.t)
    np.testing.assert_array_equal(np.sort(sk.boundary_nodes()), mesh.boundary_vertices)
    basis = Basis(sk, ElementTriP1())

    @Functional
    def x_moment(w):
        return w.x[0]

    # int x over the rectangle, a check that skfem sees positive Jacobians
    x0, x1, y0, y1 = mesh.bounds
    exact = 0.5 * (x1**2 - x0**2) * (y1 - y0)
    assert x_moment.assemble(basis) == pytest.approx(exact, rel=1e-12)


def test_boundary_vertices_are_exactly_those_on_the_rectangle():
    mesh = uniform_grid(5.0, 3.0, 1.0)
    x0, x1, y0, y1 = mesh.bounds
    x, y = mesh.p
    on = (x == x0) | (x == x1) | (y == y0) | (y == y1)
    np.testing.assert_array_equal(mesh.boundary_vertices, np.flatnonzero(on))
    assert mesh.boundary_vertices.size == 2 * (mesh.nx + mesh.ny)


@pytest.mark.parametrize("width,height,h", [(120.0, 120.0, 2.0), (10.0, 3.0, 0.7), (1.0, 1.0, 1.0)])
def test_uniform_grid_spacing_bounded_by_h(width, height, h):
    mesh = uniform_grid(width, height, h, origin=(1.0, -2.0))
    assert mesh.bounds == pytest.approx((1.0, 1.0 + width, -2.0, -2.0 + height))
    for lines, length in ((mesh.xs, width), (mesh.ys, height)):
        d = np.diff(lines)
        assert d.max() <= h * (1 + 1e-12)
        # and the smallest such count: one fewer cell would exceed h
        assert d.size == 1 or length / (d.size - 1) > h
        np.testing.assert_allclose(d, d.mean(), rtol=1e-9)


@pytest.mark.parametrize(
    "a,b,band",
    [(0.0, 400.0, (185.0, 215.0)), (0.0, 400.0, (0.0, 30.0)), (-50.0, 50.0, (20.0, 50.0)),
     (0.0, 100.0, (-10.0, 200.0)), (0.0, 100.0, (40.0, 40.0)), (0.0, 7.3, (3.0, 4.0))],
)
def test_graded_lines(a, b, band):
    h_fine, h_coarse, ratio = 1.5, 40.0, 1.25
    xs = graded_lines(a, b, h_fine, h_coarse, band=band, ratio=ratio)
    assert xs[0] == a and xs[-1] == b
    d = np.diff(xs)
    assert np.all(d > 0)
    assert d.max() <= h_coarse * (1 + 1e-12)
    lo, hi = np.clip(band, a, b)
    inside = (xs[:-1] >= lo - 1e-9) & (xs[1:] <= hi + 1e-9)
    if hi > lo:
        assert inside.any()
        assert d[inside].max() <= h_fine * (1 + 1e-12)
        np.testing.assert_allclose(d[inside], d[inside].mean(), rtol=1e-9)
    # the band's end points are grid lines
    for end in (lo, hi):
        assert np.min(np.abs(xs - end)) < 1e-9
    # mesh quality: neighbouring spacings never jump by more than ~1.4 ratio
    q = d[1:] / d[:-1]
    assert max(q.max(), 1.0 / q.min()) <= 1.4 * ratio
    # grading actually coarsens: far from the band the spacing is much bigger than h_fine
    if b - hi > 100 or lo - a > 100:
        assert d.max() > 10 * h_fine


def test_graded_lines_geometric_growth_away_from_band():
    xs = graded_lines(0.0, 1000.0, 1.0, 50.0, band=(0.0, 10.0), ratio=1.2)
    d = np.diff(xs)[10:]
    q = d[1:] / d[:-1]
    growing = d[1:] < 0.999 * d.max()  # before the cap is reached
    np.testing.assert_allclose(q[growing], 1.2, rtol=1e-9)
    assert np.all(np.diff(d) >= -1e-9)  # monotone away from the band
    # coarse part uses few elements: close to the count of an ideal geometric mesh
    assert d.size < 1000 / 50 + np.log(50) / np.log(1.2) + 2


def test_graded_grid_fine_only_in_the_band_cross():
    mesh = graded_grid(400.0, 400.0, 1.5, 40.0, x_band=(130, 260), y_band=(185, 215))
    assert mesh.bounds == (0.0, 400.0, 0.0, 400.0)
    hx, hy = np.diff(mesh.xs), np.diff(mesh.ys)
    cx = 0.5 * (mesh.xs[1:] + mesh.xs[:-1])
    cy = 0.5 * (mesh.ys[1:] + mesh.ys[:-1])
    assert hx[(cx > 130) & (cx < 260)].max() <= 1.5
    assert hy[(cy > 185) & (cy < 215)].max() <= 1.5
    assert mesh.h_max > 20
    # far fewer vertices than a uniform 1.5 um grid (267^2 ~ 71 000)
    assert mesh.n_vertices < 10_000


def test_invalid_grid_lines_raise():
    with pytest.raises(ValueError):
        GridMesh(np.array([0.0, 1.0, 1.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError):
        GridMesh(np.array([0.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError):
        GridMesh(np.array([0.0, np.nan]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError):
        graded_lines(0.0, 1.0, 2.0, 1.0, band=(0.2, 0.3))
