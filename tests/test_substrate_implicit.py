"""The implicit substrate scheme's fast solve: the matrix-free operator K(eps), GMRES
preconditioned by K0's L D L^T, its compiled Arnoldi step and the compiled passes around
the solve, each against a direct or numpy computation (a migration run against the
reference path, under both schemes: tests/test_fast_path.py)."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from cellshape.fields.mesh import graded_grid
from oracle_fields import strain_update
from cellshape.fields.substrate import Substrate, SubstrateParams
from cellshape.fields.substrate.assembly import _components, _elastic_flat, _gradient_tensor, _to_tensor
from cellshape.fields.substrate.kernels import _implicit_strain
from cellshape.fields.substrate.solver import _add_combination, _orthogonalise


@pytest.fixture(scope="module")
def graded():
    """A graded grid (spacings 1.5 to 6 um): unequal hx, hy in the stencils."""
    return graded_grid(48.0, 36.0, 1.5, 6.0, x_band=(16, 32), y_band=(12, 24))


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def strain(mesh, size, seed):
    """Strain components (3, ne) of a random symmetric strain of entries ~ size."""
    e = size * np.random.default_rng(seed).standard_normal((mesh.n_elements, 2, 2))
    return _components(e)


@pytest.mark.parametrize("rho", [0.0, 2.0])
def test_fused_operator_is_the_assembled_one_on_a_graded_grid(graded, rho):
    """K(eps) x in one compiled pass equals the assembled K0 + K_eps (to rounding), and
    with a0 = b0 = 0 the pass is the eps-dependent part alone (K(eps) - K0)."""
    s = Substrate(graded, SubstrateParams(rho=rho), 0.1)
    ec = strain(graded, 0.02, 1)
    x = np.random.default_rng(2).standard_normal(s.solver.ops.nf)
    K = s.solver.ops.assemble(ec)
    assert rel(s.solver.apply(x, ec), K @ x) < 1e-13
    eps_part = s.solver.grid.eps_load(x, s.solver.ops.free_idx, ec, s.solver.ops.k2mu, s.solver.ops.klam)
    assert rel(eps_part, K @ x - s.solver.ops.K0 @ x) < 1e-11
    assert np.abs(eps_part).max() > 1e-3 * np.abs(K @ x).max()     # the strain part is there


@pytest.mark.parametrize("peak, bound", [(0.0, 1), (3e-3, 4), (9e-3, 5), (3e-2, 6)])
def test_preconditioned_gmres_equals_a_direct_solve(graded, peak, bound):
    """K(eps) v = b by GMRES with K0's factor: residual <= rtol ||b||, the solution of a
    sparse direct solve to that accuracy, and few iterations for the peak strain max|eps|:
    1 at eps = 0 (the preconditioner is then exact), 4 at 3e-3, 5 at 9e-3 (the migration
    scenario's peak, where its smoother strains take 4), 6 at 3e-2 (each iteration
    gains a factor ~0.2 max|eps|).  A random strain per element: the hardest case."""
    s = Substrate(graded, SubstrateParams(), 0.1)
    ec = strain(graded, 1.0, 3)
    ec *= peak / np.abs(ec).max()
    b = np.random.default_rng(4).standard_normal(s.solver.ops.nf)
    x = s.solver.solve_implicit(b, ec)
    K = s.solver.ops.assemble(ec).tocsc()
    direct = spla.spsolve(K, b)
    assert np.linalg.norm(b - K @ x) <= s.rtol * np.linalg.norm(b)
    assert rel(x, direct) < 1e-8
    assert 1 <= s.stats.iterations <= bound


def test_arnoldi_step_orthogonalises_against_the_basis():
    """`_orthogonalise`: h = V[:j+1] w (two passes summed), V[j+1] = the rest of w
    normalised, orthogonal to V[:j+1], and w = V[:j+1]^T h + ||rest|| V[j+1]."""
    rng = np.random.default_rng(5)
    n, j = 1001, 3
    Q = np.linalg.qr(rng.standard_normal((n, j + 1)))[0].T        # orthonormal rows
    V = np.zeros((j + 3, n))
    V[: j + 1] = Q
    w0 = Q.T @ rng.standard_normal(j + 1) + 1e-3 * rng.standard_normal(n)  # nearly in span
    w = w0.copy()
    h = np.empty(j + 3)
    hn = _orthogonalise(V, j, w, h)
    assert np.allclose(h[: j + 1], Q @ w0, rtol=0, atol=1e-14)
    assert abs(np.linalg.norm(V[j + 1]) - 1.0) < 1e-14
    assert np.abs(Q @ V[j + 1]).max() < 1e-14
    assert rel(Q.T @ h[: j + 1] + hn * V[j + 1], w0) < 1e-14
    x = np.ones(n)
    y = rng.standard_normal(2)
    _add_combination(x, y, V)
    assert rel(x, 1.0 + y @ V[:2]) < 1e-15


def test_compiled_passes_around_the_solve_are_the_reference_formulas(graded):
    """The implicit step's known load (b = f - int c C : eps* : grad w) and its strain
    update (:func:`oracle_fields.strain_update` with L = L^{n+1}) as compiled."""
    s = Substrate(graded, SubstrateParams(), 0.1)
    rng = np.random.default_rng(6)
    ec = strain(graded, 0.01, 7)
    load = rng.standard_normal(s.n_dofs)
    ops = s.solver.ops
    b = s.solver.grid.strain_load(ec, ops.c2mu, ops.clam, load, ops.free_idx)
    sparse = (load - ops.load_of_stress(ops.c * _elastic_flat(ec, *s.params.lame)))[ops.free_idx]
    assert rel(b, sparse) < 1e-12
    Lc = s.solver.grid.grad(rng.standard_normal(s.n_dofs))
    out = np.empty_like(ec)
    _implicit_strain(ec, Lc, s.solver.ops.c, s.dt, out)
    ref = strain_update(_to_tensor(ec), _gradient_tensor(Lc), s.dt, s.params.alpha)
    assert rel(_to_tensor(out), ref) < 1e-13
