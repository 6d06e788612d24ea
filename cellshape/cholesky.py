"""A sparse Cholesky factorisation of a constant symmetric positive definite operator.

The two constant operators of a step are symmetric positive definite: the signal's
``M / dt + D K + D kappa R`` (Eq 7.1, :mod:`cellshape.signal`) and the lagged substrate
operator K0 (Eq 7.2-7.3, :mod:`cellshape.substrate`).  Each is factorised once,
``P A P^T = L L^T`` (CHOLMOD, simplicial, nested-dissection P (METIS), through the
``cholespy`` package), and each step does one forward and one backward solve with L.

Why not SuperLU's ``splu`` (issue 19): an LU reads two factors, L and U, each step; the
Cholesky factor is one, in a nested-dissection order (CHOLMOD's, simplicial).  Measured
with ``benchmarks/factorisations.py`` on the SNB10 mesh (2-core machine, median of
back-to-back solves; LU -> Cholesky): mesh.h = 2 (3649 vertices) signal 0.19 -> 0.08 ms,
substrate (6786 free DOFs) 0.59 -> 0.32 ms; mesh.h = 1 0.58 -> 0.30 and 2.77 -> 1.16 ms.
The solutions agree to 1e-13 (relative).

Measured and not taken (issue 19, 2026-12-20, the SNB10 operators at mesh.h = 2 and
0.5, median of back-to-back solves): Intel PARDISO through pypardiso (2-4x slower:
0.77 against 0.22 ms for the substrate at h = 2), a supernodal solve of our own in numba
with the factor of SuperLU's symmetric-mode LU (2-3x slower: the supernodes of a
minimum-degree order are 2-4 columns wide), smoothed-aggregation multigrid (pyamg;
100-500 CG iterations to 1e-12 on the graded grid's anisotropic cells), and two
right-hand sides per CHOLMOD call for two Monte Carlo samples side by side (no gain
inside real steps, where the factor is out of cache either way).

The factor is of the symmetric part ``(A + A^T) / 2``: assembled element by element, A
is symmetric only up to round-off (max |A - A^T| ~ 1e-17 max |A| on SNB10), and so is
its symmetric part's difference from it.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["Cholesky"]


class Cholesky:
    """``solve(b) = A^{-1} b`` for a sparse SPD matrix A (n, n), factorised once.

    Picklable: the matrix is kept and the factorisation redone on load.
    """

    def __init__(self, A) -> None:
        import cholespy

        A = sp.csr_matrix(A, dtype=float)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"Cholesky needs a square matrix, got shape {A.shape}")
        lower = sp.tril(0.5 * (A + A.T), format="csr")   # CHOLMOD reads this triangle
        lower.sort_indices()
        self.shape = A.shape
        self._matrix = A
        self._factor = cholespy.CholeskySolverD(
            A.shape[0], lower.indptr.astype(np.int32), lower.indices.astype(np.int32),
            lower.data, cholespy.MatrixType.CSR)

    def solve(self, b) -> np.ndarray:
        """A new array x (n,) with A x = b (b (n,) float)."""
        b = np.ascontiguousarray(b, dtype=float)
        x = np.empty_like(b)
        self._factor.solve(b, x)
        return x

    def __getstate__(self) -> dict:
        return {"matrix": self._matrix}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["matrix"])
