"""The L D L^T factorisation of the constant SPD operators, solved in 2x2 blocks (cellshape.fields.cholesky)."""
import pickle

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cellshape.fields.cholesky import BlockLDL
from cellshape.fields.mesh import graded_grid
from cellshape.fields.signal import Signal
from cellshape.fields.substrate import Substrate, SubstrateParams


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.fixture(scope="module")
def mesh():
    return graded_grid(120.0, 120.0, 2.0, 20.0, x_band=(40, 80), y_band=(50, 70))


def test_solves_the_signal_and_substrate_operators(mesh):
    """Both constant operators: the solution of the LU to round-off, residual at round-off."""
    sig = Signal(mesh, 200.0, 100.0, 0.07)
    sub = Substrate(mesh, SubstrateParams(), 0.07, scheme="lagged")
    rng = np.random.default_rng(3)
    for A, factor in ((sig.solver.A, sig.solver.factor), (sub.solver.ops.K0, sub.solver.factor)):
        assert isinstance(factor, BlockLDL)
        b = rng.standard_normal(A.shape[0])
        x = factor.solve(b)
        assert rel(x, spla.splu(A.tocsc()).solve(b)) < 1e-11
        assert np.abs(A @ x - b).max() < 1e-10 * np.abs(b).max() * np.abs(A).max()


def test_uses_the_symmetric_part_and_pickles():
    """A nearly symmetric A is factorised as (A + A^T)/2, not as one of its triangles; a
    pickled factor solves the same."""
    rng = np.random.default_rng(4)
    n = 40
    B = sp.random(n, n, density=0.1, random_state=5)
    S = (B @ B.T + n * sp.identity(n)).tocsr()
    skew = sp.triu(sp.random(n, n, density=0.05, random_state=6), 1) * 1e-3
    A = (S + skew - skew.T).tocsr()          # symmetric part S, skew part +-1e-3
    b = rng.standard_normal(n)
    f = BlockLDL(A)
    assert rel(f.solve(b), spla.spsolve(S.tocsc(), b)) < 1e-12
    g = pickle.loads(pickle.dumps(f))
    assert np.array_equal(g.solve(b), f.solve(b))


def test_rejects_a_non_square_matrix():
    with pytest.raises(ValueError, match="square"):
        BlockLDL(sp.random(3, 4, density=0.5))


@pytest.mark.parametrize("n", [1, 2, 7, 40, 41])
@pytest.mark.parametrize("ordered", [False, True])
def test_solves_odd_and_even_sizes_in_either_order(n, ordered):
    """Every size (an odd n pads its last block) and both orders: SuperLU's minimum degree
    paired as it comes, or the given order's pairs kept; the solution to round-off."""
    B = sp.random(n, n, density=0.2, random_state=n)
    S = (B @ B.T + n * sp.identity(n)).tocsr()
    b = np.random.default_rng(n).standard_normal(n)
    x = BlockLDL(S, ordered=ordered).solve(b)
    assert rel(x, np.linalg.solve(S.toarray(), b)) < 1e-13


def test_keeps_a_given_order_and_its_pairs():
    """ordered=True: no permutation, and each block is a pair (2J, 2J+1) of the given order,
    so a block-diagonal matrix of 2x2 blocks has no off-diagonal block at all."""
    rng = np.random.default_rng(7)
    blocks = []
    for _ in range(5):
        Q = rng.standard_normal((2, 2))
        blocks.append(Q @ Q.T + 2 * np.eye(2))
    A = sp.block_diag(blocks).tocsr()
    f = BlockLDL(A, ordered=True)
    assert f._order.size == 0 and f._idx.size == 0
    b = rng.standard_normal(10)
    assert rel(f.solve(b), np.linalg.solve(A.toarray(), b)) < 1e-14


def test_rejects_an_indefinite_matrix_and_a_wrong_right_hand_side():
    A = sp.diags([2.0, -1.0, 3.0]).tocsr()
    with pytest.raises(ValueError, match="positive"):
        BlockLDL(A)
    f = BlockLDL(sp.identity(3).tocsr())
    with pytest.raises(ValueError, match="shape"):
        f.solve(np.ones(4))
