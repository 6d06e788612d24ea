"""Tests of cellshape.fields.substrate: the morphoelastic substrate (thesis Eq 7.2-7.3)."""
import numpy as np
import pytest
import skfem
from skfem.models.elasticity import lame_parameters, linear_elasticity

from cellshape.fields.coupling import locate, point_load
from cellshape.fields.mesh import graded_grid, uniform_grid
from oracle_fields import ReferenceSubstrateSolver, SubstrateReference, strain_update
from cellshape.fields.substrate import Substrate, SubstrateParams
from cellshape.fields.substrate.assembly import _components


def ring(centre, R=4.0, P=20.0, N=40):
    """Segment midpoints and pulling traction forces P n dGamma of a circular cell (Eq 7.4)."""
    th = 2 * np.pi * np.arange(N) / N
    x = np.asarray(centre, float) + R * np.stack([np.cos(th), np.sin(th)], axis=1)
    d = np.roll(x, -1, axis=0) - x
    length = np.linalg.norm(d, axis=1)
    inward = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]
    return x + 0.5 * d, P * inward * length[:, None]


def ring_load(mesh, centre, **kw):
    pts, frc = ring(centre, **kw)
    return point_load(mesh, locate(mesh, pts), frc)


@pytest.fixture(scope="module")
def small():
    return uniform_grid(20.0, 20.0, 1.0)


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


# ----------------------------------------------------------------------- parameters
def test_params_defaults_and_validation():
    p = SubstrateParams()
    assert (p.E, p.nu, p.mu_1, p.mu_2, p.rho, p.alpha) == (100.0, 0.49, 33.783, 22.523, 0.0, 0.1)
    lam, mu = p.lame
    assert np.isclose(2 * mu, p.E / (1 + p.nu))
    assert np.isclose(lam, p.E / (1 + p.nu) * p.nu / (1 - 2 * p.nu))
    for bad in (dict(E=0.0), dict(nu=0.5), dict(nu=-1.0), dict(mu_1=-1.0), dict(alpha=-0.1),
                dict(rho=float("nan"))):
        with pytest.raises(ValueError):
            SubstrateParams(**bad)


def test_substrate_argument_validation(small):
    with pytest.raises(ValueError):
        Substrate(small, dt=0.0)
    with pytest.raises(ValueError):
        Substrate(small, scheme="explicit")
    s = Substrate(small)
    with pytest.raises(ValueError, match="nodal_force"):
        s.step(np.zeros((3, 2)))


# -------------------------------------------------------------------- strain update
def test_strain_rotates_with_a_rigid_rotation():
    """L skew (rigid rotation at rate w): D eps/Dt = W eps - eps W, eps(t) = R eps0 R^T."""
    w, dt, n = 0.7, 1e-3, 1000
    eps0 = np.array([[0.1, 0.03], [0.03, -0.02]])
    L = np.array([[0.0, -w], [w, 0.0]])
    e = eps0.copy()
    for _ in range(n):
        e = strain_update(e, L, dt, alpha=0.0)
    c, s = np.cos(w * n * dt), np.sin(w * n * dt)
    R = np.array([[c, -s], [s, c]])
    assert np.abs(e - R @ eps0 @ R.T).max() < 2e-4
    assert np.allclose(np.linalg.eigvalsh(e), np.linalg.eigvalsh(eps0), atol=2e-4)


def test_strain_follows_eulerian_strain_of_a_stretch():
    """Uniaxial stretch at rate a: d e/dt = (1 - e) a, so e = 1 - exp(-a t) (Eulerian)."""
    a, dt, n = 0.5, 1e-3, 2000
    L = np.diag([a, 0.0])
    e = np.zeros((2, 2))
    for _ in range(n):
        e = strain_update(e, L, dt, alpha=0.0)
    assert abs(e[0, 0] - (1 - np.exp(-a * n * dt))) < 1e-3
    assert abs(e[1, 1]) < 1e-15 and abs(e[0, 1]) < 1e-15
    # alpha relaxes the strain: with L = 0, eps decays as (1 + alpha dt)^-n
    e2 = strain_update(np.eye(2), np.zeros((2, 2)), 0.1, alpha=0.5)
    assert np.allclose(e2, np.eye(2) / 1.05)


# ------------------------------------------------------- production vs the oracle
@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
@pytest.mark.parametrize("rho", [0.0, 2.0])
def test_production_solver_equals_the_oracle(small, scheme, rho):
    """Moving pulling cell, alpha > 0, convection on: production == the skfem/spsolve oracle."""
    par = SubstrateParams(alpha=0.1, rho=rho)
    fast = Substrate(small, par, 0.1, scheme=scheme, rtol=1e-12)
    ref = Substrate(small, par, 0.1, solver=ReferenceSubstrateSolver, scheme=scheme)
    for k in range(10):
        F = ring_load(small, (8.0 + 0.3 * k, 10.3))
        fast.step(F)
        ref.step(F)
        assert fast.stats.residual <= 1e-12
    assert rel(fast.v, ref.v) < 1e-9
    assert rel(fast.u, ref.u) < 1e-9
    assert rel(fast.eps, ref.eps) < 1e-9
    assert rel(fast.stress(), ref.stress()) < 1e-9
    assert np.abs(fast.eps).max() > 1e-3  # a real strain was exercised
    bnd = small.boundary_vertices
    assert np.all(fast.v[bnd] == 0) and np.all(ref.v[bnd] == 0)


def test_refactorisation_keeps_the_solution(small):
    """A large strain with a stale preconditioner forces refactorisations; still == reference."""
    par = SubstrateParams(alpha=0.1)
    fast = Substrate(small, par, 0.1, refactor_after=2, scheme="implicit")
    ref = Substrate(small, par, 0.1, solver=ReferenceSubstrateSolver, scheme="implicit")
    rng = np.random.default_rng(3)
    e0 = 0.3 * rng.standard_normal((small.n_elements, 2, 2))
    fast.eps = e0
    ref.eps = e0
    for k in range(5):
        F = ring_load(small, (9.0 + 0.5 * k, 10.0))
        fast.step(F)
        ref.step(F)
    assert fast.stats.refactorisations >= 1
    assert rel(fast.v, ref.v) < 1e-8
    assert rel(fast.eps, ref.eps) < 1e-8


def test_operator_matches_skfem_assembly(small):
    """The vectorised fixed-pattern assembly equals the skfem form of the same operator."""
    from skfem.helpers import ddot, eye, grad, mul, sym_grad, trace, transpose

    s = Substrate(small, SubstrateParams(alpha=0.2), 0.1)
    rng = np.random.default_rng(0)
    e = rng.standard_normal((small.n_elements, 2, 2))
    e = 0.1 * (e + np.swapaxes(e, 1, 2))
    K = s.operator(e).toarray()
    lam, mu = s.params.lame
    k = 0.1 / (1 + 0.2 * 0.1)

    @skfem.BilinearForm
    def form(v, w, p):
        L, D = grad(v), sym_grad(v)
        W = 0.5 * (L - transpose(L))
        X = mul(W, p.e) - mul(p.e, W) + (1 - trace(p.e)) * D
        sig = k * (2 * mu * X + lam * eye(trace(X), 2)) + s.params.mu_1 * D + s.params.mu_2 * eye(trace(D), 2)
        return ddot(sig, grad(w))

    basis = skfem.Basis(small.skfem, skfem.ElementVector(skfem.ElementTriP1()), intorder=2)
    Kref = form.assemble(basis, e=np.transpose(e, (1, 2, 0))[..., None]).toarray()
    free = np.setdiff1d(np.arange(2 * small.n_vertices),
                        np.concatenate([2 * small.boundary_vertices, 2 * small.boundary_vertices + 1]))
    Kref = Kref[np.ix_(free, free)]
    assert np.abs(K - Kref).max() < 1e-10 * np.abs(Kref).max()
    assert np.abs(K - K.T).max() > 1e-6 * np.abs(K).max()  # not symmetric (skw(L) coupling)


# ------------------------------------------------------------------- physics checks
def linear_elastic_displacement(mesh, params, load):
    basis = skfem.Basis(mesh.skfem, skfem.ElementVector(skfem.ElementTriP1()))
    K = linear_elasticity(*lame_parameters(params.E, params.nu)).assemble(basis)
    u = skfem.solve(*skfem.condense(K, load.ravel(), D=basis.get_dofs().all()))
    return u.reshape(-1, 2)


@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_long_time_displacement_is_the_linear_elastic_solution(scheme):
    """alpha = 0, constant forces: u(t -> inf) solves linear elasticity on the same mesh."""
    mesh = uniform_grid(40.0, 40.0, 1.0)
    par = SubstrateParams(alpha=0.0)
    load = ring_load(mesh, (20.3, 19.6), R=6.0, P=2.0)
    s = Substrate(mesh, par, 0.1, scheme=scheme)
    for _ in range(150):
        s.step(load)
    u_el = linear_elastic_displacement(mesh, par, load)
    basis = skfem.Basis(mesh.skfem, skfem.ElementTriP1())
    M = skfem.BilinearForm(lambda a, b, _: a * b).assemble(basis)
    l2 = lambda f: np.sqrt(sum(f[:, i] @ (M @ f[:, i]) for i in range(2)))  # noqa: E731
    err = l2(s.u - u_el) / l2(u_el)
    assert err < 0.01, err
    assert np.abs(s.v).max() < 1e-6 * np.abs(s.u).max() / 0.1  # steady: v ~ 0
    # and the strain is the symmetric gradient of u (to the same accuracy)
    Lu = np.einsum("aei,eaj->eij", s.u[mesh.t], s.solver.ops.G)
    assert np.abs(s.eps - 0.5 * (Lu + np.swapaxes(Lu, 1, 2))).max() < 0.01 * np.abs(s.eps).max()


def residual_after_release(mesh, alpha, P=2.0, on=30, off=200):
    """Largest |u| and |eps| 20 min after 3 min of pulling, relative to their peaks."""
    s = Substrate(mesh, SubstrateParams(alpha=alpha), 0.1)
    load = ring_load(mesh, (10.2, 9.9), R=4.0, P=P)
    zero = np.zeros_like(load)
    peak_u = peak_eps = 0.0
    for k in range(on + off):
        s.step(load if k < on else zero)
        peak_u = max(peak_u, np.abs(s.u).max())
        peak_eps = max(peak_eps, np.abs(s.eps).max())
    return np.abs(s.u).max() / peak_u, np.abs(s.eps).max() / peak_eps, peak_eps


def test_tissue_recovers_without_plasticity_and_keeps_part_with_it(small):
    """alpha = 0: u, eps -> 0 after the forces stop; alpha > 0: a residual that grows with alpha.

    Without plasticity what remains is second order in the strain (the P0 strain's
    nonlinear and convective terms leave a self-equilibrated part, and u = int v dt is
    taken at fixed points): relative to the peak it is proportional to P.
    """
    u0, e0, peak = residual_after_release(small, 0.0)
    assert peak < 1e-3
    assert u0 < 0.01 and e0 < 0.01
    u0_double = residual_after_release(small, 0.0, P=4.0)[0]
    assert 1.6 < u0_double / u0 < 2.4  # second order: relative residual ~ strain
    residual = [residual_after_release(small, a)[0] for a in (0.05, 0.1, 0.5)]
    assert residual[0] > 10 * u0
    assert residual[0] < residual[1] < residual[2]
    assert residual[2] > 0.1  # a visible permanent deformation
    for a in (0.05, 0.5):  # the strain relaxes in every case
        assert residual_after_release(small, a)[1] < 0.05


def test_lagged_scheme_is_as_accurate_as_the_implicit_one(small):
    """Both schemes converge to the same dt -> 0 limit (first order); the lagged one, which
    needs one triangular solve per step, is no less accurate (1 min pulling, 1 min free)."""
    load = ring_load(small, (10.2, 9.9), R=4.0, P=20.0)

    def run(scheme, dt):
        s = Substrate(small, SubstrateParams(alpha=0.1), dt, scheme=scheme)
        n = round(1.0 / dt)
        for k in range(2 * n):
            s.step(load if k < n else 0 * load)
        return s.u

    ref = run("implicit", 0.002)
    err = {(sch, dt): rel(run(sch, dt), ref) for sch in ("implicit", "lagged") for dt in (0.1, 0.025)}
    for sch in ("implicit", "lagged"):
        assert err[sch, 0.025] < 0.6 * err[sch, 0.1]
    for dt in (0.1, 0.025):
        assert err["lagged", dt] < 1.5 * err["implicit", dt]
    assert err["implicit", 0.025] < 0.05


def test_point_force_moving_across_an_edge_changes_the_solution_continuously(small):
    """The Dirac load goes through the P1 basis, so v is Lipschitz in the force position."""
    def v_for(x):
        s = Substrate(small, SubstrateParams(), 0.1)
        load = point_load(small, locate(small, np.array([x])), np.array([[3.0, -2.0]]))
        for _ in range(3):
            s.step(load)
        return s.v

    for edge_point, direction in (((10.0, 10.37), (1.0, 0.0)),   # vertical grid line
                                  ((10.4, 10.4), (1.0, -1.0))):   # element diagonal
        p, d = np.array(edge_point), np.array(direction) / np.linalg.norm(direction)
        scale = np.abs(v_for(p)).max()
        jumps = [np.abs(v_for(p + delta * d) - v_for(p - delta * d)).max() / scale
                 for delta in (1e-3, 1e-6)]
        assert jumps[1] < 1e-5
        assert 0.3e3 < jumps[0] / jumps[1] < 3e3  # linear in the displacement


# ------------------------------------------------------------------------- convection
def test_convection_of_the_strain(small):
    s = Substrate(small, SubstrateParams(), 0.1)
    rng = np.random.default_rng(7)
    v = rng.standard_normal((small.n_vertices, 2))
    # a constant strain is not changed by transport
    const = np.tile(np.array([0.1, -0.02, 0.05])[:, None], (1, small.n_elements))
    assert np.allclose(s.solver.convect(const, v), const, rtol=0, atol=1e-15)
    # the production (grid stencil) and reference (edge-by-edge) upwind operators agree
    e = 0.01 * rng.standard_normal((small.n_elements, 2, 2))
    e = e + np.swapaxes(e, 1, 2)
    fast = s.solver.convect(_components(e), 0.3 * v)
    ref, _ = SubstrateReference(small).convect(e, 0.3 * v, 0.1)
    assert np.allclose(fast, _components(ref), rtol=0, atol=1e-14)
    # uniform flow over a linear strain eps_xx = g . x: eps_xx changes by -dt (v . g).
    # First-order upwind on triangles is exact only on average over the two triangles of a
    # grid rectangle (the lower/upper halves get 2/3 and 4/3 of the rate for flow along x).
    cent = small.p[:, small.t].mean(axis=1)
    inner = np.all((cent > 2) & (cent < 18), axis=0)
    for vel, grad in (((2.0, 0.0), (0.01, 0.0)), ((0.5, -1.5), (0.004, 0.007))):
        lin = np.zeros((3, small.n_elements))
        lin[0] = np.asarray(grad) @ cent
        out = s.solver.convect(lin, np.tile(vel, (small.n_vertices, 1)))
        change = (out[0] - lin[0]).reshape(-1, 2)  # rows: grid rectangles (lower, upper half)
        expect = -0.1 * float(np.dot(vel, grad))
        pair = change.mean(axis=1)[inner.reshape(-1, 2).all(axis=1)]
        assert np.allclose(pair, expect, rtol=1e-10)
        assert np.all(np.sign(change[inner.reshape(-1, 2)]) == np.sign(expect))
        assert np.allclose(out[1:], 0.0)


# ----------------------------------------------------------------------------- outputs
def test_sampling_velocity_gradient_and_stress():
    mesh = graded_grid(30.0, 20.0, 0.8, 3.0, x_band=(10, 20), y_band=(8, 12))
    s = Substrate(mesh, SubstrateParams(), 0.1)
    A = np.array([[0.2, -0.5], [0.3, 0.1]])
    x = mesh.p.T
    s.v = x @ A.T + [0.4, -0.1]  # a linear field (boundary values ignored here)
    pts = np.array([[5.0, 5.0], [15.3, 10.1], [22.0, 17.0]])
    loc = locate(mesh, pts)
    assert np.allclose(s.velocity_at(loc), pts @ A.T + [0.4, -0.1])
    assert np.allclose(s.velocity_gradient_at(loc), A)
    eps = np.tile(np.array([[0.01, 0.002], [0.002, -0.004]]), (mesh.n_elements, 1, 1))
    s.eps = eps
    lam, mu = s.params.lame
    expect = 2 * mu * eps[0] + lam * np.trace(eps[0]) * np.eye(2)
    assert np.allclose(s.stress(), expect)  # L = 0 before any step
    assert np.allclose(s.strain(), eps)


@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_pickle_round_trip_continues_identically(small, scheme):
    import pickle

    s = Substrate(small, SubstrateParams(), 0.1, scheme=scheme)
    load = ring_load(small, (10.0, 10.0))
    for _ in range(3):
        s.step(load)
    t = pickle.loads(pickle.dumps(s))
    for _ in range(3):
        s.step(load)
        t.step(load)
    assert rel(t.v, s.v) < 1e-9 and rel(t.u, s.u) < 1e-12


# ------------------------------------------------------------------ fast-step kernels
def test_grid_kernels_equal_the_reference_operators():
    """The tensor-grid stencils (gradient, upwind transport with sub-cycling, loads of P0
    stresses) == the reference operators (element by element, scikit-fem's mesh) and the
    sparse P1 gradient B, on a graded grid with random fields."""
    from cellshape.fields.substrate.assembly import _gradient_tensor, _to_tensor
    from cellshape.fields.substrate.kernels import _lagged_known

    mesh = graded_grid(60.0, 40.0, 1.0, 8.0, x_band=(20, 35), y_band=(15, 25))
    s = Substrate(mesh, SubstrateParams(), 0.1, scheme="lagged")
    ref = SubstrateReference(mesh)
    rng = np.random.default_rng(5)
    v = rng.standard_normal((mesh.n_vertices, 2))
    v[mesh.boundary_vertices] = 0.0
    L = (s.solver.ops.B @ v.ravel()).reshape(4, -1)
    assert rel(s.solver.grid.grad(v.ravel()), L) < 1e-14
    assert rel(_gradient_tensor(s.solver.grid.grad(v.ravel())), ref.gradient(v.ravel())) < 1e-14
    e = 1e-2 * rng.standard_normal((3, mesh.n_elements))
    for scale in (1e-2, 40.0):          # Courant bound met (1 sub-step) and failed (several)
        want, n_ref = ref.convect(_to_tensor(e), scale * v, 0.1)
        stencil = s.solver.convect(e, scale * v)
        assert s.stats.substeps == n_ref
        assert rel(stencil - e, _components(want) - e) < 1e-12
    assert n_ref > 1
    # the lagged step's known parts and the load of their stress in one grid pass ==
    # the element kernel and the sparse load B^T (|e| S)
    Lc = 1e-2 * rng.standard_normal((4, mesh.n_elements))
    load = rng.standard_normal(2 * mesh.n_vertices)
    Y, S = np.empty_like(e), np.empty_like(e)
    ops = s.solver.ops
    _lagged_known(e, Lc, 0.1, ops.c2mu, ops.clam, Y, S)
    S4 = np.stack([S[0], S[1], S[1], S[2]])
    sparse = load[ops.free_idx] - ops.load_of_stress(S4)[ops.free_idx]
    Yg, b = s.solver.grid.known_load(e, Lc, 0.1, ops.c2mu, ops.clam, load, ops.free_idx)
    assert np.array_equal(Yg, Y)
    assert rel(b, sparse) < 1e-13
    # Y = eps* + dt X(L^n): the oracle's strain update with products of L^n and no source
    lagged = strain_update(_to_tensor(e), np.zeros((mesh.n_elements, 2, 2)), 0.1, 0.0,
                           _gradient_tensor(Lc))
    assert rel(_to_tensor(Y), lagged) < 1e-13
    # the eps-dependent part of the implicit operator applied to free-DOF vectors ==
    # the element matrices it stands for (K(eps) - K0, assembled)
    K_eps = s.solver.ops.assemble(e) - s.solver.ops.K0
    for x in (v.ravel()[s.solver.ops.free_idx], rng.standard_normal(s.solver.ops.free_idx.size)):
        grid = s.solver.grid.eps_load(x, s.solver.ops.free_idx, e, s.solver.ops.k2mu, s.solver.ops.klam)
        assert rel(grid, K_eps @ x) < 1e-12
    # a uniform strain is not changed by its transport (every upwind jump is zero)
    uniform = np.repeat([[1e-2], [-3e-3], [5e-3]], mesh.n_elements, axis=1)
    assert np.array_equal(s.solver.convect(uniform, 40.0 * v), uniform)


def test_fill_reducing_order_shrinks_the_factorisation():
    """The vertex-block minimum-degree order of the free DOFs: fewer L+U nonzeros than
    SuperLU's own MMD on the DOF matrix (K0, which pruned of its exact-zero entries MMD
    orders worse), and the same solution (the LU the implicit scheme uses after a slow
    solve; at rest its preconditioner is K0's L D L^T, which keeps this order)."""
    import scipy.sparse.linalg as spla

    mesh = graded_grid(120.0, 120.0, 2.0, 20.0, x_band=(40, 80), y_band=(50, 70))
    s = Substrate(mesh, SubstrateParams(), 0.1, scheme="implicit")
    lu = spla.splu(s.solver.ops.assemble(s._e).tocsc(), permc_spec="NATURAL")   # as `_factorise`'s LU
    K = s.operator()                               # increasing DOF order
    own = spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A")
    assert lu.L.nnz + lu.U.nnz < 0.95 * (own.L.nnz + own.U.nnz)
    b = np.random.default_rng(6).standard_normal(K.shape[0])
    natural = np.argsort(s.solver.ops.free_idx)       # internal position of each DOF in increasing order
    b_internal = np.empty_like(b)
    b_internal[natural] = b
    x = lu.solve(b_internal)[natural]
    assert rel(x, own.solve(b)) < 1e-10
    assert rel(s.solver.factor.solve(b_internal)[natural], x) < 1e-10     # K0's L D L^T


@pytest.mark.parametrize("scheme", ["implicit", "lagged"])
def test_rest_step_is_the_full_step(small, scheme):
    """A substrate at rest under zero load takes the short cut; it is exactly the step the
    arithmetic would take, and the steps after it are unchanged."""
    a = Substrate(small, SubstrateParams(), 0.1, scheme=scheme)
    b = Substrate(small, SubstrateParams(), 0.1, scheme=scheme)
    b.solver._at_rest = lambda *a: False                    # b always does the arithmetic
    zero = np.zeros((small.n_vertices, 2))
    for _ in range(3):
        a.step(zero)
        b.step(zero)
        assert np.array_equal(a.v, b.v) and np.array_equal(a.u, b.u)
        assert np.array_equal(a.eps, b.eps) and a.time == b.time
    assert not a.v.any() and not a._e.any()
    assert a.stats.total_iterations == (3 if scheme == "lagged" else 0)
    F = ring_load(small, (10.0, 10.0))
    for _ in range(4):
        a.step(F)
        b.step(F)
    assert np.array_equal(a.v, b.v) and np.array_equal(a.eps, b.eps)
    assert np.abs(a.v).max() > 0


def test_lazy_residual_and_pickling(small):
    """The lagged scheme's residual is evaluated when read (the same number as computed
    directly); a pickled substrate (factorisation rebuilt) steps on identically."""
    import pickle

    s = Substrate(small, SubstrateParams(), 0.1, scheme="lagged")
    for k in range(3):
        s.step(ring_load(small, (9.0 + 0.5 * k, 10.0)))
    t = pickle.loads(pickle.dumps(s))
    assert 0.0 < s.stats.residual < 1e-12
    assert t.stats.residual == s.stats.residual
    F = ring_load(small, (11.0, 10.0))
    assert np.array_equal(s.step(F), t.step(F))


def test_implicit_preconditioner_is_the_factor_of_K0_and_fresh_copies_share_it(small):
    """At rest the implicit scheme preconditions with K0's L D L^T (K(0) = K0), the
    lagged scheme's factor; a slow solve refactorises a strained operator by LU; a
    `fresh` copy of a strained substrate starts again from K0's factor."""
    from cellshape.fields.cholesky import BlockLDL

    s = Substrate(small, SubstrateParams(), 0.1, refactor_after=2, scheme="implicit")
    assert isinstance(s.solver.factor, BlockLDL) and s.solver.factor is s.solver.ops.k0_factor()
    x = np.random.default_rng(2).standard_normal(s.solver.ops.nf)
    assert rel(s.solver.factor.solve(s.solver.ops.K0 @ x), x) < 1e-12
    s.eps = 0.3 * np.random.default_rng(3).standard_normal((small.n_elements, 2, 2))
    s.step(ring_load(small, (10.0, 10.0)))          # > 2 iterations: refactorises
    assert s.stats.refactorisations >= 1 and not isinstance(s.solver.factor, BlockLDL)
    new = s.fresh()
    assert new.solver.factor is s.solver.ops.k0_factor() and new.stats.refactorisations == 0


def test_matrix_free_operator_is_the_assembled_one(small):
    """K(eps) x by the one compiled pass (stress of K0 and the eps part together) equals
    the assembled K0 + K_eps, with and without the mass term."""
    rng = np.random.default_rng(8)
    for rho in (0.0, 2.0):
        s = Substrate(small, SubstrateParams(rho=rho), 0.1)
        ec = _components(0.02 * rng.standard_normal((small.n_elements, 2, 2)))
        x = rng.standard_normal(s.solver.ops.nf)
        assert rel(s.solver.apply(x, ec), s.solver.ops.assemble(ec) @ x) < 1e-13


@pytest.mark.parametrize("guess", ["previous", "extrapolate"])
def test_initial_guesses_give_the_same_solution(small, guess):
    """Every starting point of the iteration converges to the same v (within rtol)."""
    a = Substrate(small, SubstrateParams(), 0.1, scheme="implicit")
    b = Substrate(small, SubstrateParams(), 0.1, initial_guess=guess, scheme="implicit")
    for k in range(4):
        F = ring_load(small, (9.0 + 0.5 * k, 10.0))
        a.step(F)
        b.step(F)
        assert a.stats.residual <= 1e-10 and b.stats.residual <= 1e-10
    assert rel(a.v, b.v) < 1e-8 and rel(a.eps, b.eps) < 1e-8
    with pytest.raises(ValueError, match="initial_guess"):
        Substrate(small, SubstrateParams(), 0.1, initial_guess="last")
