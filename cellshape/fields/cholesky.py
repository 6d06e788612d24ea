"""A sparse LDL^T factorisation of a constant symmetric positive definite operator, solved in 2x2 blocks.

The two constant operators of a step are symmetric positive definite: the signal's
``M / dt + D K + D kappa R`` (Eq 7.1, :mod:`cellshape.fields.signal`) and the lagged substrate
operator K0 (Eq 7.2-7.3, :mod:`cellshape.fields.substrate`).  Each is factorised once,
``P A P^T = L D L^T``, and each step does one forward and one backward solve with L.

The factorisation is SuperLU's (``scipy.sparse.linalg.splu`` in symmetric mode: diagonal
pivots, the same permutation of rows and columns, in a fill-reducing order), whose L and
the diagonal of U are L and D.  The solve is ours (:func:`_block_solve`, numba): L is
stored in 2x2 blocks, one index a block.  The substrate's unknowns come in pairs (the two
velocity components of a vertex, kept together by its fill-reducing order), so its
blocks are those of the vertex graph.  The signal's unknowns are paired in the order of
elimination; the zeros that fill its blocks (~40% more values) cost less than the
indices they replace.

Why a solve of our own, with the measurements and the alternatives not taken:
docs/decisions/factorisation.md.

The factor is of the symmetric part ``(A + A^T) / 2``: assembled element by element, A
is symmetric only up to round-off (max |A - A^T| ~ 1e-17 max |A| on SNB10), and so is
its symmetric part's difference from it.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..support.jit import kernel

__all__ = ["BlockLDL"]


class BlockLDL:
    """``solve(b) = A^{-1} b`` for a sparse SPD matrix A (n, n), factorised once.

    Parameters
    ----------
    A : sparse matrix (n, n)
        Symmetric positive definite (its symmetric part is factorised).
    ordered : bool
        True: A's rows are already in a fill-reducing order whose consecutive pairs
        (0, 1), (2, 3), ... belong together (a vertex's two DOFs); they are kept.
        False: SuperLU's minimum degree order on A^T + A, paired as it comes.

    Picklable: the matrix is kept and the factorisation redone on load.
    """

    def __init__(self, A, ordered: bool = False) -> None:
        A = sp.csr_matrix(A, dtype=float)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"BlockLDL needs a square matrix, got shape {A.shape}")
        self.shape = A.shape
        self.ordered = bool(ordered)
        self._matrix = A
        S = (0.5 * (A + A.T)).tocsc()
        S.sort_indices()
        lu = spla.splu(S, permc_spec="NATURAL" if ordered else "MMD_AT_PLUS_A",
                       diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        n = A.shape[0]
        if not np.array_equal(lu.perm_r, lu.perm_c) or \
                (ordered and not np.array_equal(lu.perm_c, np.arange(n))):
            raise ValueError("BlockLDL: SuperLU permuted rows and columns differently "
                             "(the matrix is not symmetric positive definite)")
        d = lu.U.diagonal()
        if not np.all(d > 0.0):
            raise ValueError("BlockLDL: a pivot is not positive (the matrix is not "
                             "symmetric positive definite)")
        # internal position k holds unknown order[k] (L U = A[order][:, order])
        self._order = np.zeros(0, dtype=np.int64) if ordered else np.argsort(lu.perm_c)
        self._ptr, self._idx, self._val, self._dinv = _blocks(sp.tril(lu.L, -1).tocoo(), d)

    def solve(self, b) -> np.ndarray:
        """A new array x (n,) with A x = b (b (n,) float)."""
        b = np.ascontiguousarray(b, dtype=float)
        if b.shape != (self.shape[0],):
            raise ValueError(f"BlockLDL.solve needs b of shape ({self.shape[0]},), got {b.shape}")
        x = np.empty_like(b)
        _block_solve(self._ptr, self._idx, self._val, self._dinv, self._order, b, x)
        return x

    def __getstate__(self) -> dict:
        return {"matrix": self._matrix, "ordered": self.ordered}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["matrix"], state["ordered"])


def _blocks(L: sp.coo_matrix, d: np.ndarray):
    """The block form of ``L D L^T`` (L strictly lower, unit diagonal implied; D = diag d):
    ``L_b D_b L_b^T`` with 2x2 blocks, L_b unit block lower triangular.

    Unknown 2J + a is component a of block J (a padding unknown ends an odd n).  With
    l_J = L[2J+1, 2J] the diagonal block of L is ``E_J = [[1, 0], [l_J, 1]]``; then
    ``L_b[I, J] = L[I, J] E_J^{-1}`` and ``D_b[J] = E_J diag(d_2J, d_2J+1) E_J^T``.
    Returns (ptr, idx, val, dinv): block column J's blocks are ``val[ptr[J]:ptr[J+1]]``
    (row-major 2x2, rows ``idx``; uint32), dinv (m, 4) the row-major D_b[J]^{-1}.
    """
    n = d.size
    m = (n + 1) // 2
    dd = np.ones(2 * m)
    dd[:n] = d
    rb, cb = L.row // 2, L.col // 2
    inner = rb == cb                                  # the (2J+1, 2J) entries
    l = np.zeros(m)
    l[cb[inner]] = L.data[inner]
    rb, cb = rb[~inner], cb[~inner]
    pos = 2 * (L.row[~inner] % 2) + L.col[~inner] % 2
    data = L.data[~inner]
    key = cb.astype(np.int64) * m + rb               # block column major, rows ascending
    keys, which = np.unique(key, return_inverse=True)
    raw = np.zeros((keys.size, 4))
    raw[which, pos] = data
    col, row = keys // m, keys % m
    lc = l[col]
    raw[:, 0] -= lc * raw[:, 1]                       # column 0 of L E^{-1}: c0 - l c1
    raw[:, 2] -= lc * raw[:, 3]
    ptr = np.zeros(m + 1, dtype=np.int64)
    np.add.at(ptr, col + 1, 1)
    ptr = np.cumsum(ptr)
    d0, d1 = dd[0::2], dd[1::2]
    dinv = np.empty((m, 4))
    dinv[:, 0] = 1.0 / d0 + l * l / d1                # (E diag(d0, d1) E^T)^{-1}
    dinv[:, 1] = -l / d1
    dinv[:, 2] = -l / d1
    dinv[:, 3] = 1.0 / d1
    if ptr[-1] > np.iinfo(np.uint32).max:
        raise ValueError("BlockLDL: the factor has more than 2^32 blocks")
    return ptr.astype(np.uint32), row.astype(np.uint32), raw, dinv


@kernel
def _block_solve(ptr, idx, val, dinv, order, b, x):
    """x = A^{-1} b with ``A[order][:, order] = L_b D_b L_b^T`` (`_blocks`); order empty:
    the identity.  Unsigned indices: no negative-index wrap-around in the inner loops
    (0.21 against 0.26 ms for the SNB10 substrate)."""
    m = dinv.shape[0]
    n = b.shape[0]
    y = np.zeros(2 * m)
    if order.size == 0:
        for k in range(n):
            y[k] = b[k]
    else:
        for k in range(n):
            y[k] = b[order[k]]
    for J in range(m):                     # forward: L_b y = b, column by column
        y0 = y[2 * J]
        y1 = y[2 * J + 1]
        for p in range(ptr[J], ptr[J + 1]):
            i = 2 * idx[p]
            y[i] -= val[p, 0] * y0 + val[p, 1] * y1
            y[i + 1] -= val[p, 2] * y0 + val[p, 3] * y1
    for J in range(m - 1, -1, -1):         # D_b z = y, then L_b^T x = z, row by row
        y0 = y[2 * J]
        y1 = y[2 * J + 1]
        s0 = dinv[J, 0] * y0 + dinv[J, 1] * y1
        s1 = dinv[J, 2] * y0 + dinv[J, 3] * y1
        for p in range(ptr[J], ptr[J + 1]):
            i = 2 * idx[p]
            s0 -= val[p, 0] * y[i] + val[p, 2] * y[i + 1]
            s1 -= val[p, 1] * y[i] + val[p, 3] * y[i + 1]
        y[2 * J] = s0
        y[2 * J + 1] = s1
    if order.size == 0:
        for k in range(n):
            x[k] = y[k]
    else:
        for k in range(n):
            x[order[k]] = y[k]
