"""The substrate object: state (v, u, eps, L, time), the step of Eq 7.2-7.3 through a
solver object, sampling.

The discretisation is stated in the package docstring (:mod:`cellshape.fields.substrate`);
the production solver (:class:`.solver.GridSubstrateSolver`) holds the operators of
:mod:`.assembly`, the solves of :mod:`.solver` and the grid stencils of :mod:`.kernels`
and :mod:`.transport`.
"""
from __future__ import annotations

import numpy as np

from ..coupling import GradientRecovery, interpolate
from ..mesh import GridMesh
from .assembly import _components, _elastic_flat, _gradient_tensor, _to_tensor
from .kernels import _displace, symmetric_stress
from .params import SubstrateParams, _schema
from .solver import GridSubstrateSolver

__all__ = ["Substrate"]


class Substrate:
    """The morphoelastic substrate on a fixed mesh, advanced by :meth:`step`.

    Parameters
    ----------
    mesh : cellshape.fields.mesh.GridMesh
        Fixed triangular mesh of the domain (um); v = 0 on its outer boundary.
    params : SubstrateParams
        Material parameters (the scenario schema's Table 7.1 defaults).
    dt : float
        Time step (min), fixed for the lifetime of the object (the constant part of the
        operator is assembled and factorised with it).
    solver : callable, optional
        ``solver(substrate)`` builds the :class:`cellshape.fields.solvers.SubstrateSolver`
        that does the steps, from this object's mesh, parameters, dt and the options
        below; default :class:`cellshape.fields.substrate.GridSubstrateSolver`
        (matrix-free operator, GMRES preconditioned by the factor of K0, of a strained
        operator after a slow solve).
    rtol : float
        Relative residual tolerance of the implicit solve, ``||b - K v|| <= rtol ||b||``
        (default: the scenario schema's ``substrate.rtol``).
    convection : bool
        Include the explicit upwind transport (v . grad) eps of the material derivative.
    refactor_after : int
        Refactorise the preconditioner once a solve needs this many iterations.
    max_iterations : int
        Iterations after which an unconverged solve refactorises and restarts.
    initial_guess : {"zero", "previous", "extrapolate"}
        Where the implicit scheme's iteration starts: 0 (default), v^n, or the linear
        extrapolation 2 v^n - v^{n-1}.  The point loads move with the cells' noisy nodes,
        so v^n predicts v^{n+1} poorly: on the migration scenario the initial residual is
        ||b|| from 0, a median 1.26 ||b|| from v^n and 2.1 ||b|| from the extrapolation
        (the same ~4 iterations), and 0 saves the first operator product.
    scheme : {"implicit", "lagged"}
        "lagged" (default): the products of eps with L (``skw(L) eps - eps skw(L) -
        tr(eps) sym(L)``) use the previous step's L^n, only the ``sym(L)`` source and the
        viscous stress use L^{n+1}.  The operator is then the constant, symmetric K0,
        factorised once (L D L^T): exactly one (forward and backward) solve per step.
        "implicit": L = grad v^{n+1} everywhere in the strain update (the semi-implicit
        step of docs/model.md section 4), a non-symmetric system solved by preconditioned
        GMRES (~4 iterations a step).  Both are first order in dt and share every steady
        state; on the shipped scenarios (without the random walk) they differ by at most
        the implicit scheme's own dt error (docs/decisions/substrate-scheme.md;
        tests/test_substrate.py).

    State: ``v`` (nv, 2) um/min, ``u`` (nv, 2) um, ``eps`` (ne, 2, 2) (a property; assign
    to set an initial strain), ``time`` (min).  ``solver``; ``stats``
    (:class:`SolveStats`, the solver's).
    """

    def __init__(self, mesh, params: SubstrateParams | None = None, dt: float = 0.1, *,
                 solver=None, rtol: float = _schema("rtol"), convection: bool = True,
                 refactor_after: int = 6, max_iterations: int = 30,
                 initial_guess: str = "zero", scheme: str = _schema("scheme")) -> None:
        if not dt > 0:
            raise ValueError(f"Substrate dt must be > 0 (min), got {dt}")
        if not 0 < rtol < 1:
            raise ValueError(f"Substrate rtol must lie in (0, 1), got {rtol}")
        if scheme not in ("implicit", "lagged"):
            raise ValueError(f"Substrate scheme must be 'implicit' or 'lagged', got {scheme!r}")
        if initial_guess not in ("zero", "previous", "extrapolate"):
            raise ValueError("Substrate initial_guess must be 'zero', 'previous' or "
                             f"'extrapolate', got {initial_guess!r}")
        if refactor_after < 1 or max_iterations < refactor_after:
            raise ValueError("Substrate needs 1 <= refactor_after <= max_iterations, got "
                             f"{refactor_after}, {max_iterations}")
        if not isinstance(mesh, GridMesh):
            raise TypeError(f"Substrate needs a cellshape.fields.mesh.GridMesh, got {type(mesh).__name__}")
        self.mesh = mesh
        self.params = params if params is not None else SubstrateParams()
        self.dt = float(dt)
        self.rtol = float(rtol)
        self.convection = bool(convection)
        self.refactor_after = int(refactor_after)
        self.max_iterations = int(max_iterations)
        self.initial_guess = initial_guess
        self.scheme = scheme
        self.n_vertices = nv = mesh.n_vertices
        self.n_elements = ne = mesh.n_elements
        self.n_dofs = 2 * nv

        # state
        self.v = np.zeros((nv, 2))
        self._v_prev = self.v
        self.u = np.zeros((nv, 2))
        self._e = np.zeros((3, ne))  # strain components (xx, xy, yy)
        self._Lc = np.zeros((4, ne))  # last velocity gradient (00, 01, 10, 11)
        self.time = 0.0
        self._recovery = None
        self.solver = (GridSubstrateSolver if solver is None else solver)(self)

    @property
    def stats(self):
        """The solver's :class:`SolveStats`."""
        return self.solver.stats

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.solver.restore(self._e)

    def fresh(self) -> "Substrate":
        """A substrate at rest (v = u = eps = 0, time 0) whose solver shares this one's
        operators and factorisation of K0 (:meth:`GridSubstrateSolver.fresh`), which a
        step never changes in place.  Costs microseconds instead of a set-up."""
        if self._recovery is None:             # depends on the mesh only: built once, shared
            self._recovery = GradientRecovery(self.mesh)
        new = object.__new__(type(self))      # not copy.copy: that pickles (refactorises)
        new.__dict__.update(self.__dict__)
        nv, ne = self.n_vertices, self.n_elements
        new.v = np.zeros((nv, 2))
        new._v_prev = new.v
        new.u = np.zeros((nv, 2))
        new._e = np.zeros((3, ne))
        new._Lc = np.zeros((4, ne))
        new.time = 0.0
        new.solver = self.solver.fresh()
        return new

    # ---------------------------------------------------------------- state access
    @property
    def v(self) -> np.ndarray:
        """Nodal velocity v^n (nv, 2), um/min; ``moving`` (some v != 0) and ``finite`` (every
        v finite) describe it (set by each step, and here when v is assigned)."""
        return self._v

    @v.setter
    def v(self, value) -> None:
        value = np.array(value, dtype=float).reshape(self.n_vertices, 2)
        self._v = value
        self.finite = bool(np.isfinite(value).all())
        self.moving = bool(value.any())

    @property
    def eps(self) -> np.ndarray:
        """Effective Eulerian strain per element, (ne, 2, 2), dimensionless (a copy)."""
        return _to_tensor(self._e)

    @eps.setter
    def eps(self, value) -> None:
        e = np.asarray(value, dtype=float)
        if e.shape != (self.n_elements, 2, 2):
            raise ValueError(f"Substrate.eps must have shape ({self.n_elements}, 2, 2), got {e.shape}")
        self._e = np.stack([e[:, 0, 0], 0.5 * (e[:, 0, 1] + e[:, 1, 0]), e[:, 1, 1]])

    # -------------------------------------------------------------------- stepping
    def step(self, nodal_force) -> np.ndarray:
        """Advance one time step dt under the nodal loads; returns v^{n+1} (nv, 2), um/min.

        Parameters
        ----------
        nodal_force : (nv, 2) array
            Load vector ``<f, phi_k>`` of the forces on the substrate (kg um/min^2), e.g.
            :func:`cellshape.fields.coupling.point_load` of the point forces of Eq 7.4-7.8.
            Entries at outer-boundary vertices are ignored (Dirichlet v = 0).
        """
        load = np.asarray(nodal_force, dtype=float)
        if load.shape != (self.n_vertices, 2):
            raise ValueError(f"Substrate.step: nodal_force must have shape ({self.n_vertices}, 2), "
                             f"got {load.shape}")
        vflat, Lc, e = self.solver.step(self._e, self._Lc, self.v, self._v_prev, self.moving,
                                        load)
        self._e = e
        return self._advance(vflat, Lc)

    def _advance(self, vflat: np.ndarray, Lc: np.ndarray) -> np.ndarray:
        """Store v^{n+1} (flat, all DOFs) and L^{n+1}; u += dt v (in place), the flags
        ``finite`` and ``moving`` from the same pass; the clock."""
        self._Lc = Lc
        self._v_prev = self._v
        self._v = vflat.reshape(-1, 2)
        self.finite, self.moving = _displace(self.u.reshape(-1), vflat, self.dt)
        self.time += self.dt
        self.stats.steps += 1
        return self.v

    def operator(self, eps=None) -> "scipy.sparse.csr_matrix":
        """The full system matrix K(eps) over the free DOFs (CSR), rows and columns the
        free DOFs in increasing order; ``eps`` (ne, 2, 2) defaults to the current strain.
        Needs a solver with operators (the production one)."""
        return self.solver.ops.operator(self._e if eps is None else _components(eps))

    # --------------------------------------------------------------------- outputs
    def strain(self) -> np.ndarray:
        """Effective Eulerian strain eps^n per element, (ne, 2, 2), dimensionless."""
        return _to_tensor(self._e)

    def velocity_gradient(self) -> np.ndarray:
        """Element-wise (P0) velocity gradient L = grad v^n, (ne, 2, 2), 1/min."""
        return _gradient_tensor(self._Lc)

    def stress(self) -> np.ndarray:
        """Cauchy stress sigma^n per element (Eq 7.3), (ne, 2, 2), kg/(um min^2).

        ``E/(1+nu)[eps + nu/(1-2nu) tr(eps) I] + mu_1 sym(L) + mu_2 tr(sym L) I`` with the
        current strain and the last step's velocity gradient.
        """
        lam, mu = self.params.lame
        S = _elastic_flat(self._e, lam, mu) + symmetric_stress(self._Lc, self.params.mu_1,
                                                               self.params.mu_2)
        return _gradient_tensor(S)

    def velocity_at(self, located) -> np.ndarray:
        """Substrate velocity v^n (um/min) at located points, (n, 2), P1 interpolation.

        ``located`` is a :class:`cellshape.fields.coupling.Located` of this mesh.
        """
        return interpolate(self.mesh, self.v, located)

    def velocity_gradient_at(self, located) -> np.ndarray:
        """Recovered (continuous) velocity gradient at located points, (n, 2, 2), 1/min.

        ``[:, i, j] = d v_i / d x_j`` from the nodal gradient recovery of
        :class:`cellshape.fields.coupling.GradientRecovery` (area-weighted averages of the element
        gradients), interpolated with P1; exact for linear v.  ``located`` is a
        :class:`cellshape.fields.coupling.Located` of this mesh.
        """
        if self._recovery is None:
            self._recovery = GradientRecovery(self.mesh)
        # the recovery is evaluated only at the vertices of the points' triangles
        return self._recovery.at(self.v, located)
