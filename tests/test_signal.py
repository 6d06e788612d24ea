"""Verification of cellshape.fields.signal (Eq 7.1): manufactured solution with convection, Robin
data and time dependence; the steady point source; conservation; production solver == the oracle."""
import math

import numpy as np
import pytest
from skfem import Basis, ElementTriP1, FacetBasis, Functional, LinearForm
from skfem.helpers import dot

from cellshape.fields.coupling import locate
from cellshape.fields.mesh import graded_grid, uniform_grid
from cellshape.fields.signal import Signal, assemble_matrices, convection_load
from oracle_fields import ReferenceSignalSolver

# ---------------------------------------------------------------------------------
# Manufactured solution on the unit square (dimensionless):
#   c(x, t) = T(t) phi(x),  phi = 1 + sin(a x + 0.5) cos(b y - 0.2)
#   v(x) = V0 sin(pi x) sin(pi y) (1, -0.6)     (zero on the boundary, div v != 0)
# forcing f = c_t + div(v c) - D lap c and Robin data g = dc/dn + kappa c.
A_X, B_Y, V0, D, KAPPA = 1.7, 1.3, 0.8, 0.05, 2.0


def phi(x, y):
    return 1.0 + np.sin(A_X * x + 0.5) * np.cos(B_Y * y - 0.2)


def grad_phi(x, y):
    return (A_X * np.cos(A_X * x + 0.5) * np.cos(B_Y * y - 0.2),
            -B_Y * np.sin(A_X * x + 0.5) * np.sin(B_Y * y - 0.2))


def lap_phi(x, y):
    return -(A_X**2 + B_Y**2) * np.sin(A_X * x + 0.5) * np.cos(B_Y * y - 0.2)


def velocity(x, y):
    s = V0 * np.sin(np.pi * x) * np.sin(np.pi * y)
    return s, -0.6 * s


def div_velocity(x, y):
    return V0 * np.pi * (np.cos(np.pi * x) * np.sin(np.pi * y)
                         - 0.6 * np.sin(np.pi * x) * np.cos(np.pi * y))


def convective(x, y):
    """div(v phi) = v . grad phi + phi div v."""
    vx, vy = velocity(x, y)
    px, py = grad_phi(x, y)
    return vx * px + vy * py + phi(x, y) * div_velocity(x, y)


@LinearForm
def volume_load(w, p):
    x, y = p.x
    f = (p["dT"] * phi(x, y) + p["T_conv"] * convective(x, y)
         - D * p["T_new"] * lap_phi(x, y))
    return f * w


@LinearForm
def robin_load(w, p):
    x, y = p.x
    px, py = grad_phi(x, y)
    g = p["T_new"] * (px * p.n[0] + py * p.n[1] + KAPPA * phi(x, y))
    return D * g * w  # D dc/dn = D (g - kappa c)


def run_manufactured(n, dt, t_end, T, dT, convection_at_old_time):
    mesh = uniform_grid(1.0, 1.0, 1.0 / n)
    basis = Basis(mesh.skfem, ElementTriP1(), intorder=6)
    fbasis = FacetBasis(mesh.skfem, ElementTriP1(), intorder=6)
    x, y = mesh.p
    v = np.column_stack(velocity(x, y))
    v[mesh.boundary_vertices] = 0.0  # exactly zero on the outer boundary
    sig = Signal(mesh, D, KAPPA, dt)
    steps = int(round(t_end / dt))
    for k in range(steps):
        t_old, t_new = k * dt, (k + 1) * dt
        prm = dict(dT=dT(t_new), T_new=T(t_new),
                   T_conv=T(t_old) if convection_at_old_time else T(t_new))
        load = volume_load.assemble(basis, **prm) + robin_load.assemble(fbasis, T_new=T(t_new))
        sig.step(velocity=v, extra_load=load)

    @Functional
    def err2(w):
        return (w["ch"] - T(t_end) * phi(*w.x)) ** 2

    return math.sqrt(err2.assemble(basis, ch=basis.interpolate(sig.c)))


def test_manufactured_solution_space_convergence():
    """c = t phi(x): backward Euler is exact for linear-in-time c when the (explicit)
    convective forcing is taken at the old time level, so the error is purely spatial."""
    hs, errs = [], []
    for n in (8, 16, 32, 64):
        errs.append(run_manufactured(n, dt=0.1, t_end=0.5, T=lambda t: t,
                                     dT=lambda t: 1.0, convection_at_old_time=True))
        hs.append(1.0 / n)
    rates = np.diff(np.log(errs)) / np.diff(np.log(hs))
    assert np.all(rates >= 1.9), (errs, rates)


def test_manufactured_solution_time_convergence():
    """c = sin(2t) phi(x), all forcing at the new time: first order in time on a fine mesh."""
    dts, errs = [0.2, 0.1, 0.05], []
    for dt in dts:
        errs.append(run_manufactured(64, dt=dt, t_end=1.0, T=lambda t: np.sin(2 * t),
                                     dT=lambda t: 2 * np.cos(2 * t), convection_at_old_time=False))
    rates = np.diff(np.log(errs)) / np.diff(np.log(dts))
    assert np.all(np.abs(rates - 1.0) < 0.15), (errs, rates)


# ---------------------------------------------------------------------------------
def ring_means(sig_c, mesh, centre, radii, n_angles=720):
    theta = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    out = []
    from cellshape.fields.coupling import interpolate

    for r in radii:
        pts = centre + r * np.column_stack([np.cos(theta), np.sin(theta)])
        out.append(interpolate(mesh, sig_c, locate(mesh, pts)).mean())
    return np.array(out)


def test_steady_point_source_log_profile():
    """Steady 2-D point source: by the mean-value property the ring mean of c around the
    source is exactly -(k / (2 pi D)) log r + const on any domain.  The transient run
    (migration-scenario parameters) settles onto the direct steady solve."""
    k, Dc, kappa = 2.5, 200.0, 100.0
    mesh = uniform_grid(120.0, 120.0, 2.0)
    src = np.array([[60.3, 59.6]])  # off the grid vertices on purpose
    sig = Signal(mesh, Dc, kappa, dt=0.1)
    steady = sig.solve_steady(src, [k])
    radii = np.array([10.0, 20.0, 30.0, 40.0])
    means = ring_means(steady, mesh, src[0], radii)
    slopes = -np.diff(means) / np.diff(np.log(radii))
    np.testing.assert_allclose(slopes, k / (2 * np.pi * Dc), rtol=0.02)
    # recovered gradient at r = 20: magnitude k / (2 pi D r), pointing to the source
    theta = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    pts = src[0] + 20.0 * np.column_stack([np.cos(theta), np.sin(theta)])
    sig.c = steady
    g = sig.gradient(locate(mesh, pts))
    radial = -np.sum(g * np.column_stack([np.cos(theta), np.sin(theta)]), axis=1)
    # the boundary's harmonic correction is small here but not zero, so 5% on each point
    np.testing.assert_allclose(radial, k / (2 * np.pi * Dc * 20.0), rtol=0.05)
    # long-time transient -> steady state
    sig.c = np.zeros(mesh.n_vertices)
    for _ in range(300):
        sig.step(src, [k])
    assert np.abs(sig.c - steady).max() < 1e-3 * np.abs(steady).max()


def test_mass_balance_with_neumann_boundary_and_convection():
    """kappa = 0 and v = 0 on the boundary: int c grows by dt * sum k_s per step exactly
    (the explicit convection term is conservative)."""
    mesh = graded_grid(50.0, 40.0, 1.0, 6.0, x_band=(20, 30), y_band=(15, 25))
    x, y = mesh.p
    bump = np.sin(np.pi * x / 50.0) * np.sin(np.pi * y / 40.0)
    v = np.column_stack([3.0 * bump, -2.0 * bump])
    sig = Signal(mesh, 20.0, 0.0, dt=0.05)
    src = np.array([[24.1, 19.7], [31.0, 22.2], [10.0, 10.0]])
    rates = np.array([1.5, 0.7, 0.0])  # the third source is off
    ones_mass = sig.solver.M.sum(axis=0).A1
    for step in range(1, 11):
        sig.step(src, rates, v)
        assert ones_mass @ sig.c == pytest.approx(step * 0.05 * 2.2, rel=1e-10)
    # the convection load itself sums to zero
    assert abs(convection_load(mesh, sig.c, v).sum()) < 1e-12 * np.abs(sig.c).max() * 2000


def test_source_with_zero_rate_is_off():
    mesh = uniform_grid(20.0, 20.0, 2.0)
    sig = Signal(mesh, 10.0, 1.0, dt=0.1)
    for _ in range(3):
        sig.step(np.array([[10.0, 10.0]]), np.array([0.0]))
    assert np.all(sig.c == 0.0)
    # switching a source off lets the field decay (Robin loss) and flatten
    sig.step(np.array([[10.0, 10.0]]), np.array([5.0]))
    peak = sig.c.max()
    spread = np.ptp(sig.c)
    for _ in range(50):
        sig.step(np.array([[10.0, 10.0]]), np.array([0.0]))
    assert sig.c.max() < peak and np.ptp(sig.c) < 0.1 * spread


@pytest.mark.parametrize("make_mesh", [
    lambda: uniform_grid(30.0, 24.0, 1.5),
    lambda: graded_grid(60.0, 60.0, 1.0, 8.0, x_band=(20, 40), y_band=(27, 33)),
])
def test_production_solver_equals_the_oracle(make_mesh):
    mesh = make_mesh()
    x0, x1, y0, y1 = mesh.bounds
    x, y = mesh.p
    bump = np.sin(np.pi * (x - x0) / (x1 - x0)) * np.sin(np.pi * (y - y0) / (y1 - y0))
    fast = Signal(mesh, 50.0, 2.0, dt=0.1)
    ref = Signal(mesh, 50.0, 2.0, dt=0.1, solver=ReferenceSignalSolver)
    rng = np.random.default_rng(11)
    for step in range(5):
        src = np.column_stack([rng.uniform(x0 + 1, x1 - 1, 3), rng.uniform(y0 + 1, y1 - 1, 3)])
        rates = np.array([2.5, 1.0, 0.0 if step % 2 else 0.4])
        v = np.column_stack([2.0 * bump * np.cos(step), -1.5 * bump])
        fast.step(src, rates, v)
        ref.step(src, rates, v)
        np.testing.assert_allclose(fast.c, ref.c, rtol=0, atol=1e-10 * np.abs(ref.c).max())
    loc = locate(mesh, src)
    np.testing.assert_allclose(fast.gradient(loc), ref.gradient(loc),
                               atol=1e-9 * np.abs(ref.gradient(loc)).max())


def test_grid_convection_is_the_exact_integral():
    """The tensor-grid stencil of int c v . grad phi_i == the reference form
    (oracle_fields.convection) integrated exactly for linear c and v (order 3)."""
    from oracle_fields import convection
    from cellshape.fields.signal import _GridConvection

    mesh = graded_grid(50.0, 40.0, 1.0, 6.0, x_band=(15, 30), y_band=(18, 24))
    rng = np.random.default_rng(12)
    c = rng.random(mesh.n_vertices)
    v = rng.standard_normal((mesh.n_vertices, 2))
    grid = _GridConvection(mesh)(c, v)
    basis = Basis(mesh.skfem, ElementTriP1(), intorder=3)
    exact = convection.assemble(basis, c=basis.interpolate(c), vx=basis.interpolate(v[:, 0]),
                                vy=basis.interpolate(v[:, 1]))
    np.testing.assert_allclose(grid, exact, rtol=0, atol=1e-12 * np.abs(exact).max())
    np.testing.assert_allclose(convection_load(mesh, c, v), exact, rtol=0,
                               atol=1e-12 * np.abs(exact).max())


def test_source_load_is_cached_per_sources_and_rates():
    mesh = uniform_grid(20.0, 20.0, 2.0)
    sig = Signal(mesh, 10.0, 1.0, dt=0.1)
    src = np.array([[5.0, 5.0], [13.3, 7.1]])
    a = sig.source_load(src, [1.0, 2.0])
    assert a.flags.writeable and np.isclose(a.sum(), 3.0)   # partition of unity
    a[:] = 0.0                                                # a copy: the cache is intact
    np.testing.assert_array_equal(sig.source_load(src, [1.0, 2.0]).sum(), 3.0)
    assert np.isclose(sig.source_load(src, [1.0, 0.0]).sum(), 1.0)   # rates changed: new load
    moved = sig.source_load(src + 1.0, [1.0, 0.0])
    assert not np.array_equal(moved, sig.source_load(src, [1.0, 0.0]))


def test_grid_step_load_is_mass_source_and_convection():
    """The fused grid right-hand side == M c / dt + base + the convection load (reference form)."""
    from oracle_fields import convection
    from cellshape.fields.signal import _GridConvection

    mesh = graded_grid(50.0, 40.0, 1.0, 6.0, x_band=(15, 30), y_band=(18, 24))
    M, _, _ = assemble_matrices(mesh)
    rng = np.random.default_rng(13)
    c = rng.random(mesh.n_vertices)
    v = rng.standard_normal((mesh.n_vertices, 2))
    base = rng.standard_normal(mesh.n_vertices)
    dt = 0.07
    grid = _GridConvection(mesh)
    still = grid.step_load(c, None, 1.0 / dt, base)
    want = M @ c / dt + base
    np.testing.assert_allclose(still, want, rtol=0, atol=1e-13 * np.abs(want).max())
    moving = grid.step_load(c, v, 1.0 / dt, base)
    basis = Basis(mesh.skfem, ElementTriP1(), intorder=3)
    want = want + convection.assemble(basis, c=basis.interpolate(c),
                                      vx=basis.interpolate(v[:, 0]), vy=basis.interpolate(v[:, 1]))
    np.testing.assert_allclose(moving, want, rtol=0, atol=1e-13 * np.abs(want).max())
