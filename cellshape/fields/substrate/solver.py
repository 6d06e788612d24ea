"""The substrate's linear solves: GMRES preconditioned by the factor of the constant
operator K0 (implicit scheme), one triangular solve with that factor (lagged scheme).

The GMRES is written out (not ``scipy.sparse.linalg.gmres``): right-preconditioned, so
that the stopping test is on the true residual ``||b - K v|| <= rtol ||b||`` of the free
DOFs; classical Gram-Schmidt with one reorthogonalisation, compiled
(:func:`_orthogonalise`, no BLAS threads: see :func:`_norm`); the small least-squares
problem by Givens rotations updated column by column.
"""
from __future__ import annotations

import math

import numpy as np

from ...support.jit import kernel
from ...support.errors import SolverError

__all__: list[str] = []


def _norm(x: np.ndarray) -> float:
    """2-norm of a vector without BLAS.

    numpy's ``norm``/``dot``/``@`` go to multithreaded OpenBLAS; on a loaded 2-core
    machine its worker threads turned these microsecond calls into milliseconds (they
    wait for descheduled threads).  ``einsum`` runs in the calling thread.
    """
    return math.sqrt(float(np.einsum("i,i->", x, x)))



class _Solver:
    """The solve methods of :class:`cellshape.fields.substrate.Substrate`."""

    def _apply(self, x: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """K(eps) x over the free DOFs, matrix-free: one compiled pass over the grid
        rectangles for the stress of the gradient of x (:meth:`_GridKernels.stress_load`),
        plus ``rho/dt M x`` when rho > 0."""
        out = self._grid.stress_load(x, self._free_idx, ec, self._k2mu, self._klam,
                                     self._a0, self._b0)
        if self._mass_free is not None:
            out += self._mass_free @ x
        return out

    def _solve_constant(self, b: np.ndarray) -> np.ndarray:
        """K0 v = b with the stored factorisation of the constant operator (lagged scheme)."""
        st = self.stats
        x = self._factor.solve(b)
        K0 = self._K0

        def residual() -> float:
            nb = _norm(b)
            return _norm(b - K0 @ x) / nb if nb > 0 else 0.0

        st.iterations = 1
        st.defer_residual(residual)
        st.total_iterations += 1
        return x

    def _solve_fast(self, b: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """K(eps*) v = b by preconditioned GMRES (:attr:`initial_guess`); refactorises as needed.

        A cycle of at most ``max_iterations`` iterations; if it does not converge the
        operator is refactorised at the current strain and one more cycle runs from the
        last iterate (then `SolverError`).  A solve that needed ``refactor_after`` or more
        iterations refactorises for the steps that follow.
        """
        st = self.stats
        nb = _norm(b)
        if nb == 0.0:
            st.iterations, st.residual = 0, 0.0
            return np.zeros_like(b)
        if not math.isfinite(nb):     # NaN/inf loads: v is NaN (`finite` tells the caller)
            st.iterations, st.residual = 0, math.nan
            return np.full_like(b, math.nan)
        tol = self.rtol * nb
        if self.initial_guess == "zero":
            x = None                  # r = b: the initial residual costs no operator product
        else:
            x = self.v.reshape(-1)[self._free_idx]
            if self.initial_guess == "extrapolate":
                x = 2.0 * x - self._v_prev.reshape(-1)[self._free_idx]
        total = 0
        refreshed = False
        while True:
            x, res, it = self._gmres(b, x, ec, tol)
            total += it
            if res <= tol:
                break
            if refreshed:
                raise SolverError(
                    f"Substrate solve did not converge: residual {res / nb:.3e} > rtol "
                    f"{self.rtol:.1e} after {total} iterations, the last "
                    f"{self.max_iterations} with a fresh factorisation; reduce dt or the "
                    "forces, or loosen rtol")
            self._factorise(ec)
            refreshed = True
        st.iterations = total
        st.residual = res / nb
        st.total_iterations += total
        if total >= self.refactor_after and not refreshed:
            self._factorise(ec)  # the next steps start from an up-to-date preconditioner
        return x

    def _krylov_space(self, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The GMRES basis arrays V (m + 1, n) and Z (m, n), allocated once and shared
        with `fresh` copies (one solve at a time per process, as the grid kernels'
        scratch): a new 3.4 MB pair a solve cost ~0.25 ms of page faults on the
        migration mesh."""
        space = self.__dict__.get("_krylov")
        if space is None or space[1].shape != (m, n):
            space = self._krylov = (np.empty((m + 1, n)), np.empty((m, n)))
        return space

    def _gmres(self, b: np.ndarray, x0, ec: np.ndarray, tol: float):
        """One cycle of right-preconditioned GMRES (preconditioner: the stored factor).

        Minimises the true residual ``||b - K x||`` over ``x0 + P^{-1} Krylov`` (x0 None:
        zero); returns (x, residual norm, iterations).  Classical Gram-Schmidt with one
        reorthogonalisation; the small Hessenberg least-squares problem by Givens
        rotations, updated column by column (its residual is |g_{j+1}|).
        """
        m = self.max_iterations
        r = b if x0 is None else b - self._apply(x0, ec)
        beta = _norm(r)
        if beta <= tol:
            return (np.zeros_like(b) if x0 is None else x0), beta, 0
        V, Z = self._krylov_space(m, b.size)
        R = np.zeros((m, m))                 # the rotated Hessenberg matrix (upper triangular)
        h = np.empty(m + 1)
        cs, sn, g = [], [], [beta]
        _scaled(r, 1.0 / beta, V[0])
        res, j = beta, 0
        for j in range(m):  # Krylov iterations
            Z[j] = self._factor.solve(V[j])
            w = self._apply(Z[j], ec)
            hn = _orthogonalise(V, j, w, h)   # w -> V[j + 1] unless it vanishes
            col = h[: j + 1].tolist()
            for i in range(j):                # the rotations of the earlier columns
                a, c = col[i], col[i + 1]
                col[i], col[i + 1] = cs[i] * a + sn[i] * c, cs[i] * c - sn[i] * a
            a = col[j]
            rr = math.hypot(a, hn)
            cs.append(a / rr)
            sn.append(hn / rr)
            col[j] = rr
            R[: j + 1, j] = col
            g.append(-sn[j] * g[j])
            g[j] = cs[j] * g[j]
            res = abs(g[j + 1])
            if res <= tol or hn <= 1e-14 * beta:
                break
        k = j + 1
        y = np.empty(k)                       # back substitution R y = g
        for i in range(k - 1, -1, -1):
            acc = g[i]
            for q in range(i + 1, k):
                acc -= R[i, q] * y[q]
            y[i] = acc / R[i, i]
        x = np.array(x0) if x0 is not None else np.zeros_like(b)
        _add_combination(x, y, Z)
        return x, res, k

    def solve_floor(self) -> np.ndarray:
        """One triangular solve with the stored factorisation (benchmark 'floor'), free DOFs."""
        if not self.fast:
            raise RuntimeError("Substrate.solve_floor needs the fast path (fast=True)")
        return self._factor.solve(np.ones(self._nf))



@kernel(inline=True)
def _dot(a, b, n):
    """sum_k a[k] b[k] over k < n in four interleaved partial sums (a float sum in one
    accumulator waits on the latency of every add; numba does not reorder it)."""
    s0 = s1 = s2 = s3 = 0.0
    m = n - n % 4
    for k in range(0, m, 4):
        s0 += a[k] * b[k]
        s1 += a[k + 1] * b[k + 1]
        s2 += a[k + 2] * b[k + 2]
        s3 += a[k + 3] * b[k + 3]
    for k in range(m, n):
        s0 += a[k] * b[k]
    return (s0 + s1) + (s2 + s3)


@kernel
def _orthogonalise(V, j, w, h):
    """Classical Gram-Schmidt of w against the rows V[:j+1], twice (h[:j+1] = the sum of
    the two passes' coefficients); returns ||w|| and, unless it is 0, stores w / ||w||
    in V[j+1].  Compiled: with einsum calls instead, the GMRES of a migration step spent
    ~0.5 ms (CPU) outside its solves and operator products, compiled ~0.3 ms."""
    n = w.size
    for i in range(j + 1):
        h[i] = 0.0
    c = np.empty(j + 1)
    for _ in range(2):
        for i in range(j + 1):
            c[i] = _dot(V[i], w, n)
        for i in range(j + 1):
            ci = c[i]
            Vi = V[i]
            for k in range(n):
                w[k] -= ci * Vi[k]
            h[i] += ci
    hn = np.sqrt(_dot(w, w, n))
    if hn > 0.0:
        inv = 1.0 / hn
        Vn = V[j + 1]
        for k in range(n):
            Vn[k] = w[k] * inv
    return hn


@kernel
def _scaled(x, a, out):
    """out = a x."""
    for k in range(x.size):
        out[k] = a * x[k]


@kernel
def _add_combination(x, y, Z):
    """x += sum_i y[i] Z[i] over the first y.size rows of Z, in place."""
    for i in range(y.size):
        yi = y[i]
        for k in range(x.size):
            x[k] += yi * Z[i, k]
