"""The production substrate solver (:class:`GridSubstrateSolver`): the step of Eq 7.2-7.3
after the operators of :mod:`.assembly`, with GMRES preconditioned by the factor of the
constant operator K0 (implicit scheme) or one triangular solve with that factor (lagged
scheme), and the compiled grid stencils of :mod:`.kernels` around the solve.

The GMRES is written out (not ``scipy.sparse.linalg.gmres``): right-preconditioned, so
that the stopping test is on the true residual ``||b - K v|| <= rtol ||b||`` of the free
DOFs; classical Gram-Schmidt with one reorthogonalisation, compiled
(:func:`_orthogonalise`, no BLAS threads: see :func:`_norm`); the small least-squares
problem by Givens rotations updated column by column.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse.linalg as spla

from ...support.jit import kernel
from ...support.errors import SolverError
from ..solvers import SolveClock
from .assembly import Operators
from .kernels import _GridKernels, _implicit_strain, _lagged_strain, _on_all_dofs
from .params import SolveStats

__all__ = ["GridSubstrateSolver"]


def _norm(x: np.ndarray) -> float:
    """2-norm of a vector without BLAS.

    numpy's ``norm``/``dot``/``@`` go to multithreaded OpenBLAS; on a loaded 2-core
    machine its worker threads turned these microsecond calls into milliseconds (they
    wait for descheduled threads).  ``einsum`` runs in the calling thread.
    """
    return math.sqrt(float(np.einsum("i,i->", x, x)))



class GridSubstrateSolver:
    """The production :class:`cellshape.fields.solvers.SubstrateSolver` on a GridMesh.

    Built from a :class:`cellshape.fields.substrate.Substrate` (its mesh, parameters, dt,
    scheme, convection and the solver options rtol, refactor_after, max_iterations,
    initial_guess).  Holds the :class:`.assembly.Operators` (``ops``), the compiled grid
    stencils (``grid``), the current preconditioner / factor (``factor``), the solve
    statistics (``stats``) and the clock of the triangular solves (``clock``).  The
    package docstring (:mod:`cellshape.fields.substrate`) states the step.
    """

    def __init__(self, sub) -> None:
        self.dt = float(sub.dt)
        self.scheme = sub.scheme
        self.convection = sub.convection
        self.rtol = sub.rtol
        self.refactor_after = sub.refactor_after
        self.max_iterations = sub.max_iterations
        self.initial_guess = sub.initial_guess
        self.ops = ops = Operators(sub.mesh, sub.params, self.dt)
        self.n_dofs = ops.n_dofs
        self._dt_area = self.dt / ops.area
        self._dt_area_max = float(self._dt_area.max())
        self.grid = _GridKernels(sub.mesh)
        self.stats = SolveStats()
        self.clock = SolveClock()
        self._factorise(np.zeros((3, ops.n_elements)))
        self.stats.refactorisations = 0

    def __getstate__(self) -> dict:
        """Picklable state: the factorisation is dropped (:meth:`restore` rebuilds it)."""
        state = self.__dict__.copy()
        state.pop("factor", None)
        state.pop("_krylov", None)
        return state

    def restore(self, e: np.ndarray) -> None:
        """Refactorise after unpickling, at strain components e (implicit scheme)."""
        refactorisations = self.stats.refactorisations
        self._factorise(e if self.scheme == "implicit" else np.zeros_like(e))
        self.stats.refactorisations = refactorisations

    def fresh(self) -> "GridSubstrateSolver":
        """A solver sharing the operators, with new statistics, a new clock and K0's
        factor (the preconditioner at rest; a strained original's LU is not)."""
        new = object.__new__(type(self))      # not copy.copy: that pickles (refactorises)
        new.__dict__.update(self.__dict__)
        new.stats = SolveStats(refactorisations=0)
        new.clock = SolveClock()
        new.factor = self.ops.k0_factor()
        return new

    # -------------------------------------------------------------------- stepping
    def step(self, e, Lc, v, v_prev, moving, load):
        """One step (:class:`cellshape.fields.solvers.SubstrateSolver`): the transport,
        then the implicit or lagged solve and strain update."""
        if not moving and self._at_rest(e, Lc, v) and not load.any():
            return self._rest_step(e, Lc)
        ec = self.convect(e, v) if self.convection else e
        if self.scheme == "lagged":
            return self._lagged_step(load, ec, Lc, v)
        return self._implicit_step(load, ec, v, v_prev)

    def convect(self, ec: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Components (3, ne) of eps - dt (v . grad) eps: the upwind transport of
        :mod:`cellshape.fields.substrate.transport` (compiled grid stencil, sub-cycled)."""
        e, self.stats.substeps = self.grid.convect(ec, v, self._dt_area, self._dt_area_max)
        return e

    def _inertia(self, b: np.ndarray, v: np.ndarray) -> None:
        """b += the rho terms of the right-hand side (free DOFs), when rho > 0."""
        ops = self.ops
        if ops.mass is not None:
            rho = ops.rho
            b += ((rho / self.dt) * (ops.mass @ v.reshape(-1))
                  - rho * ops.inertia_load(v))[ops.free_idx]

    def _implicit_step(self, load, ec, v, v_prev):
        """The rest of an implicit step after the transport: K(eps*) v = b by GMRES, then
        eps^{n+1} = c (eps* + dt [skw(L) eps* - eps* skw(L) - tr(eps*) sym(L) + sym(L)])
        with L = L^{n+1}.

        The stress known before the solve is c C : eps*, and b = load - its load
        (:meth:`_GridKernels.strain_load`); L^{n+1} and eps^{n+1} by compiled passes
        (:func:`kernels._implicit_strain`).
        """
        ops = self.ops
        ec = np.ascontiguousarray(ec)
        b = self.grid.strain_load(ec, ops.c2mu, ops.clam,
                                  np.ascontiguousarray(load, dtype=float).reshape(-1),
                                  ops.free_idx)
        self._inertia(b, v)
        vf = self.solve_implicit(b, ec, v, v_prev)
        vflat = np.empty(self.n_dofs)
        _on_all_dofs(vf, ops.free_idx, vflat)
        Lc = self.grid.grad(vflat)
        e = np.empty_like(ec)
        _implicit_strain(ec, Lc, ops.c, self.dt, e)
        return vflat, Lc, e

    def _lagged_step(self, load, ec, Lc_old, v):
        """The rest of a lagged step after the transport: one solve with K0.

        With Lp = L^n and X = skw(Lp) eps* - eps* skw(Lp) - tr(eps*) sym(Lp) (components
        xx, xy, yy), the strain update is eps^{n+1} = c (Y + dt sym(L^{n+1})) with
        Y = eps* + dt X, and the part of sigma^{n+1} known before the solve is c C : Y;
        X is formed once and serves both.
        """
        ops = self.ops
        dt, c = self.dt, ops.c
        ec = np.ascontiguousarray(ec)
        Y, b = self.grid.known_load(ec, Lc_old, dt, ops.c2mu, ops.clam,
                                    np.ascontiguousarray(load, dtype=float).reshape(-1),
                                    ops.free_idx)
        self._inertia(b, v)
        vf = self.solve_constant(b)
        vflat = np.empty(self.n_dofs)
        _on_all_dofs(vf, ops.free_idx, vflat)
        Lc = self.grid.grad(vflat)
        _lagged_strain(Y, Lc, c, c * dt)
        return vflat, Lc, Y

    @staticmethod
    def _at_rest(e, Lc, v) -> bool:
        """v^n = 0, eps^n = 0 and L^n = 0 exactly: with no load the step changes nothing."""
        return not (v.any() or e.any() or Lc.any())

    def _rest_step(self, e, Lc):
        """The step of a substrate at rest under zero load, without the arithmetic.

        Every term of the step is then exactly zero (b = 0, so v^{n+1} = 0; eps and L stay
        0; u is unchanged), so this is the same step; the solver statistics count it as
        its scheme would (one solve for "lagged", none for "implicit").
        """
        st = self.stats
        st.iterations = 1 if self.scheme == "lagged" else 0
        st.residual = 0.0
        st.total_iterations += st.iterations
        st.substeps = 1
        return np.zeros(self.n_dofs), np.zeros_like(Lc), e

    # ---------------------------------------------------------------------- solves
    def _factorise(self, ec: np.ndarray) -> None:
        """Factorise K(eps), the preconditioner of the solves that follow.

        The free DOFs are already in a fill-reducing order, a vertex's two together
        (:func:`.assembly._fill_reducing_order`), which both factorisations keep.  Lagged
        scheme, and the implicit scheme at zero strain (where K(0) = K0): K0, symmetric
        positive definite, as L D L^T in the 2x2 blocks of the vertices
        (:class:`cellshape.fields.cholesky.BlockLDL`; :meth:`.assembly.Operators.k0_factor`,
        factorised once).  Implicit scheme at a nonzero strain: K(eps), not symmetric, by
        sparse LU."""
        if self.scheme == "lagged" or not ec.any():
            self.factor = self.ops.k0_factor()
        else:
            self.factor = spla.splu(self.ops.assemble(ec).tocsc(), permc_spec="NATURAL")
        self.stats.refactorisations += 1

    def apply(self, x: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """K(eps) x over the free DOFs, matrix-free: one compiled pass over the grid
        rectangles for the stress of the gradient of x (:meth:`_GridKernels.stress_load`),
        plus ``rho/dt M x`` when rho > 0."""
        ops = self.ops
        out = self.grid.stress_load(x, ops.free_idx, ec, ops.k2mu, ops.klam, ops.a0, ops.b0)
        if ops.mass_free is not None:
            out += ops.mass_free @ x
        return out

    def solve_constant(self, b: np.ndarray) -> np.ndarray:
        """K0 v = b with the stored factorisation of the constant operator (lagged scheme)."""
        st = self.stats
        x = self.clock.solve(self.factor, b)
        K0 = self.ops.K0

        def residual() -> float:
            nb = _norm(b)
            return _norm(b - K0 @ x) / nb if nb > 0 else 0.0

        st.iterations = 1
        st.defer_residual(residual)
        st.total_iterations += 1
        return x

    def solve_implicit(self, b: np.ndarray, ec: np.ndarray, v=None, v_prev=None) -> np.ndarray:
        """K(eps*) v = b by preconditioned GMRES (``initial_guess``: 0, or from v^n (nv, 2)
        and v^{n-1}); refactorises as needed.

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
            free = self.ops.free_idx
            x = v.reshape(-1)[free]
            if self.initial_guess == "extrapolate":
                x = 2.0 * x - v_prev.reshape(-1)[free]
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
        r = b if x0 is None else b - self.apply(x0, ec)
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
            Z[j] = self.clock.solve(self.factor, V[j])
            w = self.apply(Z[j], ec)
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
        return self.factor.solve(np.ones(self.ops.nf))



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
