"""The substrate object: state (v, u, eps, L, time), the step of Eq 7.2-7.3, sampling.

The discretisation is stated in the package docstring (:mod:`cellshape.fields.substrate`); the
operators are assembled by :mod:`.assembly`, solved by :mod:`.solver`, the strain
transported by :mod:`.transport`, and the element loops are the kernels of :mod:`.kernels`.
"""
from __future__ import annotations

import numpy as np

from ..coupling import GradientRecovery, interpolate
from ..mesh import GridMesh
from .assembly import _Assembly, _components, _fill_reducing_order, _gradient_tensor, _to_tensor, p1_gradients
from .kernels import _displace, _GridKernels, _implicit_strain, _lagged_strain, _on_all_dofs
from .params import SolveStats, SubstrateParams, _schema
from .solver import _Solver

__all__ = ["Substrate"]


class Substrate(_Assembly, _Solver):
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
    fast : bool
        True: matrix-free operator, GMRES preconditioned by the factor of K0 (of a
        strained operator after a slow solve).  False: the reference implementation
        (:class:`cellshape.fields.reference.SubstrateReference`: scikit-fem assembly and spsolve
        every step), the oracle of the tests.
    rtol : float
        Relative residual tolerance of the fast solver, ``||b - K v|| <= rtol ||b||``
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
        "implicit" (default, docs/model.md): L = grad v^{n+1} everywhere in the strain update.
        "lagged": the products of eps with L (``skw(L) eps - eps skw(L) - tr(eps) sym(L)``)
        use the previous step's L^n, only the ``sym(L)`` source and the viscous stress
        use L^{n+1}.  The operator is then the constant, symmetric K0, factorised once
        (L D L^T): exactly one (forward and backward) solve per step.  Also first order in dt; the two schemes
        share every steady state (see tests/test_substrate.py for their difference).

    State: ``v`` (nv, 2) um/min, ``u`` (nv, 2) um, ``eps`` (ne, 2, 2) (a property; assign
    to set an initial strain), ``time`` (min).  ``stats`` (:class:`SolveStats`).
    """

    def __init__(self, mesh, params: SubstrateParams | None = None, dt: float = 0.1, *,
                 fast: bool = True, rtol: float = _schema("rtol"), convection: bool = True,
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
        self.mesh = mesh
        self.params = params if params is not None else SubstrateParams()
        self.dt = float(dt)
        self.fast = bool(fast)
        self.rtol = float(rtol)
        self.convection = bool(convection)
        self.refactor_after = int(refactor_after)
        self.max_iterations = int(max_iterations)
        self.initial_guess = initial_guess
        self.scheme = scheme

        if not isinstance(mesh, GridMesh):
            raise TypeError(f"Substrate needs a cellshape.fields.mesh.GridMesh, got {type(mesh).__name__}")
        p, t = np.asarray(mesh.p, float), np.asarray(mesh.t)
        bnd = np.asarray(mesh.boundary_vertices)
        self._p, self._t = p, t
        self.n_vertices = nv = p.shape[1]
        self.n_elements = ne = t.shape[1]
        self.n_dofs = 2 * nv
        self._G, self._area = p1_gradients(p, t)

        lam, mu = self.params.lame
        self._lam, self._mu = lam, mu
        self._c = 1.0 / (1.0 + self.params.alpha * self.dt)
        self._k2mu = self._c * self.dt * 2.0 * mu  # c dt 2 mu
        self._klam = self._c * self.dt * lam  # c dt lambda
        self._c2mu = self._c * 2.0 * mu  # c 2 mu
        self._clam = self._c * lam  # c lambda
        self._a0 = self._k2mu + self.params.mu_1  # the eps-independent stress of L^{n+1}:
        self._b0 = self._klam + self.params.mu_2  # a0 sym(L) + b0 tr(L) I

        free = np.ones(self.n_dofs, dtype=bool)
        free[2 * bnd] = False
        free[2 * bnd + 1] = False
        # the free DOFs, numbered in a fill-reducing order: every free-DOF vector and
        # matrix (K0, the LU, B restricted to the free columns) uses this order
        self._free_idx = _fill_reducing_order(t, np.flatnonzero(free), nv) if self.fast \
            else np.flatnonzero(free)
        self._nf = self._free_idx.size

        self._setup_gradient_operator()
        self._dt_area = self.dt / self._area
        self._dt_area_max = float(self._dt_area.max())
        self._grid = _GridKernels(mesh)
        self._mass = self._mass_matrix() if self.params.rho > 0 else None
        self._mass_free = None if self._mass is None else \
            ((self.params.rho / self.dt) * self._mass[self._free_idx][:, self._free_idx]).tocsr()

        # state
        self.v = np.zeros((nv, 2))
        self._v_prev = self.v
        self.u = np.zeros((nv, 2))
        self._e = np.zeros((3, ne))  # strain components (xx, xy, yy)
        self._Lc = np.zeros((4, ne))  # last velocity gradient (00, 01, 10, 11)
        self.time = 0.0
        self._recovery = None
        self.stats = SolveStats()

        if self.fast:
            self._setup_fast()
        else:
            from ..reference import SubstrateReference

            self._reference = SubstrateReference(mesh)

    def __getstate__(self) -> dict:
        """Picklable state: the factorisation is dropped and rebuilt on load."""
        state = self.__dict__.copy()
        state.pop("_factor", None)
        state.pop("_factor0", None)
        state.pop("_krylov", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.fast:
            refactorisations = self.stats.refactorisations
            self._factorise(self._e if self.scheme == "implicit" else np.zeros_like(self._e))
            self.stats.refactorisations = refactorisations

    def fresh(self) -> "Substrate":
        """A substrate at rest (v = u = eps = 0, time 0, new statistics) sharing this one's
        operators and factorisation, which a step never changes in place (a refactorisation
        replaces ``_factor`` on the copy only).  Costs microseconds instead of a set-up."""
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
        new.stats = SolveStats(refactorisations=0)
        if self.fast:                       # at rest: K0's factor (a strained original's LU is not)
            new._factor = self._k0_factor()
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

    def _convect(self, ec: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Components (3, ne) of eps - dt (v . grad) eps: the upwind transport of
        :mod:`cellshape.fields.substrate.transport` (compiled grid stencil, sub-cycled)."""
        e, self.stats.substeps = self._grid.convect(ec, v, self._dt_area, self._dt_area_max)
        return e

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
        if not self.fast:
            return self._reference_step(load)
        if not self.moving and self._at_rest() and not load.any():
            return self._rest_step()
        ec = self._convect(self._e, self.v) if self.convection else self._e
        if self.scheme == "lagged":
            return self._lagged_step(load, ec)
        return self._implicit_step(load, ec)

    def _implicit_step(self, load: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """The rest of an implicit step after the transport: K(eps*) v = b by GMRES, then
        eps^{n+1} = c (eps* + dt [skw(L) eps* - eps* skw(L) - tr(eps*) sym(L) + sym(L)])
        with L = L^{n+1}.

        The stress known before the solve is c C : eps*, and b = load - its load
        (:meth:`_GridKernels.strain_load`); L^{n+1} and eps^{n+1} by compiled passes
        (:func:`kernels._implicit_strain`).
        """
        ec = np.ascontiguousarray(ec)
        b = self._grid.strain_load(ec, self._c2mu, self._clam,
                                   np.ascontiguousarray(load, dtype=float).reshape(-1),
                                   self._free_idx)
        if self._mass is not None:
            rho = self.params.rho
            b += ((rho / self.dt) * (self._mass @ self.v.reshape(-1))
                  - rho * self._inertia_load(self.v))[self._free_idx]
        vf = self._solve_fast(b, ec)
        vflat = np.empty(self.n_dofs)
        _on_all_dofs(vf, self._free_idx, vflat)
        Lc = self._grid.grad(vflat)
        e = np.empty_like(ec)
        _implicit_strain(ec, Lc, self._c, self.dt, e)
        self._e = e
        return self._advance(vflat, Lc)

    def _lagged_step(self, load: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """The rest of a lagged step after the transport: one solve with K0.

        With Lp = L^n and X = skw(Lp) eps* - eps* skw(Lp) - tr(eps*) sym(Lp) (components
        xx, xy, yy), the strain update is eps^{n+1} = c (Y + dt sym(L^{n+1})) with
        Y = eps* + dt X, and the part of sigma^{n+1} known before the solve is c C : Y;
        X is formed once and serves both.
        """
        dt, c = self.dt, self._c
        ec = np.ascontiguousarray(ec)
        Y, b = self._grid.known_load(ec, self._Lc, dt, self._c2mu, self._clam,
                                     np.ascontiguousarray(load, dtype=float).reshape(-1),
                                     self._free_idx)
        if self._mass is not None:
            rho = self.params.rho
            b += ((rho / self.dt) * (self._mass @ self.v.reshape(-1))
                  - rho * self._inertia_load(self.v))[self._free_idx]
        vf = self._solve_constant(b)
        vflat = np.empty(self.n_dofs)
        _on_all_dofs(vf, self._free_idx, vflat)
        Lc = self._grid.grad(vflat)
        _lagged_strain(Y, Lc, c, c * dt)
        e = Y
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

    def _at_rest(self) -> bool:
        """v^n = 0, eps^n = 0 and L^n = 0 exactly: with no load the step changes nothing."""
        return not (self.v.any() or self._e.any() or self._Lc.any())

    def _rest_step(self) -> np.ndarray:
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
        return self._advance(np.zeros(self.n_dofs), np.zeros_like(self._Lc))

    def _reference_step(self, load: np.ndarray) -> np.ndarray:
        """One step of the reference implementation (:mod:`cellshape.fields.reference`)."""
        prm = self.params
        out = self._reference.step(
            _to_tensor(self._e), self.v, _gradient_tensor(self._Lc), load, dt=self.dt,
            alpha=prm.alpha, lam=self._lam, mu=self._mu, mu_1=prm.mu_1, mu_2=prm.mu_2,
            rho=prm.rho, implicit=self.scheme == "implicit", convection=self.convection,
            mass=self._mass, free=self._free_idx)
        st = self.stats
        st.substeps = out["substeps"]
        st.iterations = 1
        st.residual = out["residual"]
        st.total_iterations += 1
        self._e = _components(out["eps"])
        return self._advance(out["x"], out["L"].transpose(1, 2, 0).reshape(4, -1))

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
        Lc = self._Lc
        m1, m2 = self.params.mu_1, self.params.mu_2
        div = m2 * (Lc[0] + Lc[3])
        S = self._elastic_flat(self._e) + np.stack(
            [m1 * Lc[0] + div, 0.5 * m1 * (Lc[1] + Lc[2]), 0.5 * m1 * (Lc[1] + Lc[2]),
             m1 * Lc[3] + div])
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
