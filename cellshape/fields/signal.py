"""The signal (chemoattractant) concentration, thesis Eq 7.1 / docs/model.md section 5.

    dc/dt + div(v c) - div(D grad c) = sum_s k_s delta(x - x_s)    in Omega,
    D dc/dn = -D kappa c          (Robin: dc/dn + kappa c = 0)     on dOmega,
    c(x, 0) = 0,

discretised with continuous P1 elements on a fixed :class:`~cellshape.fields.mesh.GridMesh`
(Eulerian formulation, docs/model.md section 4) and backward Euler in time.  Testing with w
and integrating by parts, the Robin condition contributes ``D kappa int_dOmega c w``, and
the convection term is treated *explicitly*: with v = 0 on the outer boundary,

    int div(v c) w = - int c v . grad w      (v and c at the old step).

So one step solves

    (M / dt + D K + D kappa R) c^{n+1} = M c^n / dt + C(v^n, c^n) + sum_s k_s phi(x_s)

with M the mass, K the stiffness and R the boundary mass matrix, ``C_i = int c v .
grad phi_i`` and the point sources tested against the P1 basis (the Dirac delta).  The
matrix is constant and symmetric positive definite: :class:`GridSignalSolver` assembles it once
(scikit-fem), factorises it once (L D L^T, :class:`cellshape.fields.cholesky.BlockLDL`) and does one
forward and one backward solve per step.  Explicit
convection makes the scheme first order in time (as backward Euler is anyway); it is
stable roughly while ``dt |v|^2 / (2 D) <= 1`` (implicit-explicit Euler with Galerkin
convection), which substrate velocities of a few um/min satisfy by orders of magnitude
for D ~ 200 um^2/min.  Point sources are taken at their positions and rates of the new
time level (the caller passes them); a source outside the domain is clamped to the
nearest boundary point (:func:`cellshape.fields.coupling.locate`).

The step is done by a solver object (:class:`cellshape.fields.solvers.SignalSolver`); the
production one is :class:`GridSignalSolver`.  Cost: the convection load is a compiled
grid stencil (`_GridConvection`), skipped where v = 0 (it is exactly zero there), and the point-source load is cached while the sources and rates stay the
same; the recovered grad c is evaluated only at the vertices around the sampled points.

Units: lengths um, time min, D um^2/min, kappa 1/um, source rates k_s in
(concentration unit) um^2 / min (a delta has units 1/um^2).  ``c`` is in the
concentration unit of the caller (e.g. the thesis's dimensionless units).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from cellshape.fields.cholesky import BlockLDL
from cellshape.fields.coupling import GradientRecovery, Located, interpolate, locate, point_load
from cellshape.fields.mesh import GridMesh

from cellshape.fields.solvers import SolveClock

from ..support.jit import kernel

__all__ = ["GridSignalSolver", "Signal", "assemble_matrices", "convection_load"]


def assemble_matrices(mesh: GridMesh) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """P1 mass M, stiffness K and boundary mass R of ``mesh`` (scikit-fem assembly).

    ``M_ij = int phi_i phi_j``, ``K_ij = int grad phi_i . grad phi_j``,
    ``R_ij = int_dOmega phi_i phi_j`` over the whole outer rectangle.
    """
    from skfem import Basis, BilinearForm, ElementTriP1, FacetBasis
    from skfem.helpers import dot, grad

    @BilinearForm
    def mass(u, w, _):
        return u * w

    @BilinearForm
    def laplace(u, w, _):
        return dot(grad(u), grad(w))

    skmesh = mesh.skfem
    basis = Basis(skmesh, ElementTriP1())
    fbasis = FacetBasis(skmesh, ElementTriP1())  # all boundary facets
    M = mass.assemble(basis).tocsr()
    K = laplace.assemble(basis).tocsr()
    R = mass.assemble(fbasis).tocsr()
    return M, K, R


class _GridConvection:
    """``C_i(v, c) = int c v . grad phi_i`` for P1 c and v (exact), a compiled grid stencil.

    On a :class:`GridMesh` rectangle (i, j) of size hx x hy holds the lower-right triangle
    (v00, v10, v11) and the upper-left one (v00, v11, v01), both of area hx hy / 2, with
    ``24 |e| grad phi`` = ``(-hy, 0), (hy, -hx), (0, hx)`` and ``(0, -hx), (hy, 0),
    (-hy, hx)`` at their vertices in that order.  One pass over the rectangles forms the
    vertex sums of c, v and c v over each triangle and adds the two triangles' terms to
    their vertices (:func:`_grid_step_load`, with the mass term of a step).
    """

    def __init__(self, mesh: GridMesh) -> None:
        self.nx, self.ny = mesh.nx, mesh.ny
        self.hy24 = np.diff(mesh.ys) / 24.0   # (ny,)
        self.hx24 = np.diff(mesh.xs) / 24.0   # (nx,)
        # |e| / 12 of each rectangle's two triangles, (ny, nx): the P1 mass stencil
        self.area12 = np.outer(np.diff(mesh.ys), np.diff(mesh.xs)) / 24.0

    def step_load(self, c: np.ndarray, v: np.ndarray | None, inv_dt: float,
                  base: np.ndarray) -> np.ndarray:
        """The right-hand side ``M c / dt + base + int c v . grad phi`` (v None: no
        convection) in one pass over the rectangles (:func:`_grid_step_load`), with the
        consistent P1 mass ``int_e phi_a phi_b = |e| (1 + delta_ab) / 12``."""
        out = np.array(base, dtype=float)
        conv = v is not None
        _grid_step_load(np.ascontiguousarray(c, dtype=float),
                        np.ascontiguousarray(v, dtype=float).reshape(-1) if conv else c,
                        conv, self.nx, self.ny, self.hx24, self.hy24, self.area12 * inv_dt, out)
        return out

    def __call__(self, c: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The load vector (nv,); with ``out`` given it is added to ``out`` (returned)."""
        load = self.step_load(c, v, 0.0, np.zeros((self.ny + 1) * (self.nx + 1)))
        if out is None:
            return load
        out += load
        return out


@kernel
def _grid_step_load(c, v, conv, nx, ny, hx24, hy24, mass, out):
    """out_k += (M c)_k / dt (mass = |e| / (12 dt) per rectangle) and, if conv, the
    convection load ``int c v . grad phi_k`` (see :class:`_GridConvection`)."""
    row = nx + 1
    for j in range(ny):
        for i in range(nx):
            a00 = i + row * j
            a10 = a00 + 1
            a01 = a00 + row
            a11 = a01 + 1
            c00, c10, c01, c11 = c[a00], c[a10], c[a01], c[a11]
            m = mass[j, i]
            lc = c00 + c10 + c11                  # lower (v00, v10, v11)
            uc = c00 + c11 + c01                  # upper (v00, v11, v01)
            out[a00] += m * ((lc + c00) + (uc + c00))
            out[a10] += m * (lc + c10)
            out[a11] += m * ((lc + c11) + (uc + c11))
            out[a01] += m * (uc + c01)
            if conv:
                x00, x10, x01, x11 = v[2 * a00], v[2 * a10], v[2 * a01], v[2 * a11]
                y00, y10, y01, y11 = v[2 * a00 + 1], v[2 * a10 + 1], v[2 * a01 + 1], v[2 * a11 + 1]
                bx, by = x00 + x11, y00 + y11
                bcx, bcy = c00 * x00 + c11 * x11, c00 * y00 + c11 * y11
                lx, ly = bx + x10, by + y10
                lcx, lcy = bcx + c10 * x10, bcy + c10 * y10
                ux, uy = bx + x01, by + y01
                ucx, ucy = bcx + c01 * x01, bcy + c01 * y01
                ax_l = hy24[j] * (lc * lx + lcx)
                ay_l = hx24[i] * (lc * ly + lcy)
                ax_u = hy24[j] * (uc * ux + ucx)
                ay_u = hx24[i] * (uc * uy + ucy)
                out[a00] -= ax_l + ay_u
                out[a10] += ax_l - ay_l
                out[a11] += ay_l + ax_u
                out[a01] += ay_u - ax_u


def convection_load(mesh: GridMesh, c, v) -> np.ndarray:
    """Nodal vector ``int c v . grad phi_i`` (= - int div(v c) phi_i when v = 0 on dOmega).

    ``c`` (nv,), ``v`` (nv, 2) nodal P1 fields; exact for P1 c and v.
    """
    return _GridConvection(mesh)(np.asarray(c, float), np.asarray(v, float).reshape(-1, 2))


class GridSignalSolver:
    """The production :class:`cellshape.fields.solvers.SignalSolver` of Eq 7.1 on a GridMesh.

    ``M / dt + D K + D kappa R`` assembled once (scikit-fem) and factorised once (L D L^T,
    :class:`cellshape.fields.cholesky.BlockLDL`); a step forms the right-hand side in one
    compiled pass over the grid (:class:`_GridConvection`) and does one forward and one
    backward solve (timed by ``clock``, :class:`cellshape.fields.solvers.SolveClock`).  The
    point-source load is cached while the sources and rates stay the same.
    """

    def __init__(self, mesh: GridMesh, D: float, kappa: float, dt: float) -> None:
        self.mesh = mesh
        self.dt = float(dt)
        self.M, K, R = assemble_matrices(mesh)
        self.steady_matrix = (D * K + D * kappa * R).tocsc()
        self.A = (self.M / self.dt + self.steady_matrix).tocsc()
        self.factor = BlockLDL(self.A)          # SPD: one factor, solved each step
        self._steady_factor = None
        self._convection = _GridConvection(mesh)
        self._source_cache: tuple | None = None  # (sources bytes, rates bytes, load)
        self.clock = SolveClock()

    def fresh(self) -> "GridSignalSolver":
        """A solver sharing this one's matrices and factorisation, with no cached sources
        and a new clock."""
        new = object.__new__(type(self))      # not copy.copy: that pickles (refactorises)
        new.__dict__.update(self.__dict__)
        new._source_cache = None
        new.clock = SolveClock()
        return new

    def source_load(self, sources, rates) -> np.ndarray:
        """Nodal load ``sum_s k_s phi_i(x_s)`` (read-only), cached for the last (sources, rates)."""
        rates = np.asarray(rates, dtype=float).ravel()
        nv = self.mesh.n_vertices
        if rates.size == 0:
            return np.zeros(nv)
        pts = np.asarray(sources, dtype=float).reshape(-1, 2)
        if pts.shape[0] != rates.size:
            raise ValueError(f"{pts.shape[0]} sources but {rates.size} rates")
        key = (pts.tobytes(), rates.tobytes())
        cached = self._source_cache
        if cached is not None and cached[0] == key:
            return cached[1]  # sources rarely move or switch: located and loaded once
        on = rates != 0.0
        if not on.any():
            load = np.zeros(nv)
        else:
            load = point_load(self.mesh, locate(self.mesh, pts[on]), rates[on])
        load.setflags(write=False)
        self._source_cache = (key, load)
        return load

    def step(self, c, sources, rates, v, extra_load) -> np.ndarray:
        """c^{n+1}: the right-hand side in one grid pass, one solve with the factor."""
        moving = v is not None and v.any()   # the convection load is exactly 0 where v = 0
        rhs = self._convection.step_load(c, v if moving else None, 1.0 / self.dt,
                                         self.source_load(sources, rates))
        if extra_load is not None:
            rhs += extra_load
        return self.clock.solve(self.factor, rhs)   # a new (nv,) float array

    def steady(self, load: np.ndarray) -> np.ndarray:
        """``(D K + D kappa R) c = load`` with its own factorisation (built on first use)."""
        if self._steady_factor is None:
            self._steady_factor = BlockLDL(self.steady_matrix)
        return self._steady_factor.solve(load)

    def solve_floor(self) -> np.ndarray:
        """One triangular solve with the stored factorisation (benchmark 'floor')."""
        return self.factor.solve(np.ones(self.mesh.n_vertices))


class Signal:
    """The signal concentration of Eq 7.1 on a fixed mesh, advanced by a solver object.

    Parameters
    ----------
    mesh : GridMesh
        The fixed Eulerian mesh (um).
    D : float
        Diffusion coefficient (um^2/min).
    kappa : float
        Robin coefficient (1/um): ``dc/dn + kappa c = 0``, i.e. the boundary flux is
        ``D dc/dn = -D kappa c``; it enters as ``D kappa int_dOmega c w``.
    dt : float
        Time step (min).
    solver : callable, optional
        ``solver(mesh, D, kappa, dt)`` builds the
        :class:`cellshape.fields.solvers.SignalSolver` that does the steps; default
        :class:`GridSignalSolver` (the module docstring has the scheme).

    Attributes
    ----------
    c : (nv,) ndarray
        Nodal concentration, initially 0 (settable).
    time : float
        Elapsed time (min).
    solver : SignalSolver
    """

    def __init__(self, mesh: GridMesh, D: float, kappa: float, dt: float, solver=None) -> None:
        if not isinstance(mesh, GridMesh):
            raise TypeError(f"Signal needs a cellshape.fields.mesh.GridMesh, got {type(mesh).__name__}")
        if not (D > 0 and kappa >= 0 and dt > 0):
            raise ValueError(f"Signal needs D > 0, kappa >= 0, dt > 0; got D={D}, kappa={kappa}, dt={dt}")
        self.mesh = mesh
        self._D = float(D)
        self._kappa = float(kappa)
        self._dt = float(dt)
        self._grad_cache: np.ndarray | None = None
        self.c = np.zeros(mesh.n_vertices)
        self.time = 0.0
        self.recovery = GradientRecovery(mesh)
        self.solver = (GridSignalSolver if solver is None else solver)(mesh, self.D, self.kappa,
                                                                       self.dt)

    def fresh(self) -> "Signal":
        """A signal with c = 0 at time 0 whose solver shares this one's matrices and
        factorisation (a step never changes them).  Costs microseconds instead of a set-up."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.c = np.zeros(self.mesh.n_vertices)
        new.time = 0.0
        new.solver = self.solver.fresh()
        return new

    # the solver's matrices depend on these, so they are read-only
    D = property(lambda self: self._D, doc="Diffusion coefficient (um^2/min).")
    kappa = property(lambda self: self._kappa, doc="Robin coefficient (1/um).")
    dt = property(lambda self: self._dt, doc="Time step (min).")

    @property
    def c(self) -> np.ndarray:
        """Nodal concentration (nv,)."""
        return self._c

    @c.setter
    def c(self, value) -> None:
        value = np.array(value, dtype=float).ravel()
        if value.size != self.mesh.n_vertices:
            raise ValueError(f"c must have {self.mesh.n_vertices} values, got {value.size}")
        self._c = value
        self._grad_cache = None

    # ------------------------------------------------------------ stepping
    def source_load(self, sources, rates) -> np.ndarray:
        """Nodal load ``sum_s k_s phi_i(x_s)`` of point sources (m, 2) (um) with rates (m,)."""
        return np.array(self.solver.source_load(sources, rates))

    def step(self, sources=None, rates=None, velocity=None, extra_load=None) -> np.ndarray:
        """Advance one time step dt; returns the new ``c``.

        sources : (m, 2) source positions (um); rates : (m,) k_s ((conc) um^2/min); a
        source with rate 0 is off.  velocity : (nv, 2) nodal substrate velocity v^n
        (um/min) at the old step, zero on the outer boundary, or None for v = 0.
        extra_load : optional (nv,) vector added to the right-hand side (a distributed
        source or inhomogeneous Robin data, already tested against the basis; used by
        the verification tests).
        """
        if sources is None:
            sources, rates = np.zeros((0, 2)), np.zeros(0)
        v = None if velocity is None else np.asarray(velocity, dtype=float).reshape(-1, 2)
        self._c = self.solver.step(self._c, sources, rates, v, extra_load)
        self._grad_cache = None
        self.time += self.dt
        return self.c

    def solve_steady(self, sources, rates, extra_load=None) -> np.ndarray:
        """Steady state of Eq 7.1 with v = 0: ``(D K + D kappa R) c = sum_s k_s phi(x_s)``.

        Returns the field; does not change ``c``.  Needs kappa > 0 (else singular).
        """
        if self.kappa <= 0:
            raise ValueError("solve_steady needs kappa > 0 (pure Neumann problem is singular)")
        b = self.source_load(sources, rates)
        if extra_load is not None:
            b = b + extra_load
        return self.solver.steady(b)

    # ------------------------------------------------------------ sampling
    def sample(self, located: Located) -> np.ndarray:
        """Concentration at located points, shape (n,)."""
        return interpolate(self.mesh, self.c, located)

    def nodal_gradient(self) -> np.ndarray:
        """Recovered continuous nodal gradient of c, shape (nv, 2) (conc/um); cached per step."""
        if self._grad_cache is None:
            self._grad_cache = self.recovery.recover(self._c)
        return self._grad_cache

    def gradient(self, located: Located) -> np.ndarray:
        """Recovered (continuous, P1-interpolated) grad c at located points, shape (n, 2).

        The recovery is evaluated only at the vertices of the points' triangles
        (:meth:`GradientRecovery.at`) unless the whole nodal gradient is already cached.
        """
        if self._grad_cache is not None:
            return interpolate(self.mesh, self._grad_cache, located)
        return self.recovery.at(self._c, located)
