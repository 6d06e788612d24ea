"""Morphoelastic substrate: velocity v and effective Eulerian strain eps (thesis Eq 7.2-7.3).

Equations (MODEL.md section 3; thesis Eq 7.2-7.3, chapter 3.2 Eq 3.4-3.5)::

    rho [Dv/Dt + v (div v)] - div sigma = f                              in Omega
    D eps/Dt + eps skw(L) - skw(L) eps + (tr eps - 1) sym(L) = -alpha eps in Omega
    v = 0 on the outer boundary
    sigma = E/(1+nu) [eps + nu/(1-2nu) tr(eps) I] + mu_1 sym(L) + mu_2 tr(sym L) I
    L = grad v,  D/Dt = d/dt + (v . grad)

Units: lengths um, time min, E and stresses kg/(um min^2), mu_1 and mu_2 kg/(um min),
rho kg/um^3, alpha 1/min, velocities um/min, nodal forces kg um/min^2.

Discretisation (decisions; the README's model section repeats them)
-------------------------------------------------------------------
* A FIXED Eulerian mesh (:class:`cellshape.mesh.GridMesh`).  The velocity is continuous
  P1, stored nodally as ``v`` of shape (nv, 2); flattened C-order it is interleaved
  ``[x0, y0, x1, y1, ...]``, the DOF order of skfem's ``ElementVector(ElementTriP1())``.
  The strain is P0, ``eps`` of shape (ne, 2, 2), symmetric; every eps-dependent term
  uses one-point (centroid) quadrature, exact for P0 x grad(P1).
* Semi-implicit backward Euler (one linear solve per step; linear in v^{n+1} but not
  symmetric, the skw(L) terms couple rotation into the stress)::

      eps* = eps^n - dt (v^n . grad) eps^n                      (explicit convection)
      eps^{n+1} = (eps* + dt [skw(L) eps* - eps* skw(L) + (1 - tr eps*) sym(L)]) / (1 + alpha dt)
      L = grad v^{n+1},  sigma^{n+1} = sigma(eps^{n+1}, L)
      int sigma^{n+1} : grad w + rho/dt int (v^{n+1} - v^n) . w
          = <f, w> - rho int [(v^n . grad) v^n + v^n div v^n] . w      for all w, w = 0 on dOmega

  ``<f, w>`` is the nodal load vector (Dirac point forces through the P1 basis,
  :func:`cellshape.coupling.point_load`; or the Gaussian-smoothed alternative).
  The rho terms use the consistent P1 mass matrix and one-point quadrature.
* Convection of the P0 strain, ``(v . grad) eps``: first-order upwind finite volumes
  across interior element edges with the previous velocity, ``(v . grad) eps ~
  sum_f q_f (eps_upwind - eps_e) / |e|``; the flux through an edge is
  ``q_f = |edge| (v_a + v_b)/2 . n`` (exact for P1 v).  Sub-cycled automatically if the
  Courant number exceeds 0.9 (never at cell-scale velocities).  On triangles this
  scheme is consistent only on average over neighbouring elements (for flow along a
  grid line the two halves of a grid rectangle get 2/3 and 4/3 of the exact rate);
  it is a few per cent of d eps/dt at cell scale.  ``convection=False`` drops it.
* Displacement ``u += v dt`` at the fixed mesh nodes: the Eulerian approximation
  u(x, t) ~ int_0^t v(x, s) ds of the thesis (section 7.2.2), valid while displacements
  are small compared with the length over which v varies (the mesh does not move).
  With alpha = 0 the tissue returns to its original shape up to a residual of second
  order in the strain (relative residual ~ 2 x the peak strain): the P0 strain's
  nonlinear and convective terms leave a small self-equilibrated part.
* ``scheme="lagged"`` (an option; MODEL.md's scheme is the default "implicit") uses the
  previous step's L^n in the products of eps with L, so the operator is the constant
  symmetric K0: one triangular solve per step, equally first order in dt.

Fast path (``fast=True``, default)
----------------------------------
The eps-independent part of the operator K0 (viscosity, the ``c dt C : sym(L)`` part of
the elastic update, ``rho/dt M``; c = 1/(1 + alpha dt)) is assembled once.  The
eps-dependent part is applied matrix-free inside the iteration: ``L = B v`` with a
precomputed sparse P1 gradient operator B (4 ne x 2 nv), 2x2 algebra on component
arrays, and ``B^T`` for the load.  The linear system is solved by right-preconditioned
GMRES whose preconditioner is a stored sparse LU factorisation (``splu``) of the full
operator at a reference strain, starting from the extrapolation ``2 v^n - v^{n-1}``,
until ``||b - K v||_2 <= rtol ||b||_2`` (free DOFs).  Each iteration costs one
triangular solve and one operator application; the contraction per iteration is about
``0.2 max|eps|`` (the eps-dependent part is that small relative to K0), so rtol = 1e-10
takes ~4 iterations at strains ~1e-2.  The full operator is assembled by vectorised numpy
into a fixed CSR pattern (COO->CSR map precomputed) and refactorised when a solve needs
``refactor_after`` iterations or fails to converge.  The reference path (``fast=False``)
assembles the whole operator with scikit-fem forms every step, calls ``spsolve`` and
updates the strain in tensor form (:func:`strain_update`), convection edge by edge.

Cost of a lagged step (issue 7; the same arithmetic up to rounding): the free DOFs are
numbered in a fill-reducing order (minimum degree on the vertex graph, both DOFs of a
vertex together; :func:`_fill_reducing_order`), which shrinks L + U of K0 from 673k to
561k nonzeros on the SNB10 mesh; on a :class:`cellshape.mesh.GridMesh` the gradient
L = B v, the upwind transport and the load of the known stress are compiled stencils
(:class:`_GridKernels`, numba) instead of sparse products; the product terms of eps with
L^n are formed once, in one pass, for the stress and the strain update (:func:`_lagged_known`);
the residual check is evaluated only when read
(:class:`SolveStats`); and a substrate at rest (v = eps = L = 0) under zero load skips
the arithmetic of a step whose every term is exactly zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ._jit import kernel
from .errors import SolverError

__all__ = ["SubstrateParams", "SolveStats", "Substrate", "p1_gradients", "strain_update"]


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class SubstrateParams:
    """Material parameters of the morphoelastic substrate (Table 7.1 defaults).

    Attributes
    ----------
    E : float
        Young's modulus E_s, kg/(um min^2) (100 = 27.8 kPa).
    nu : float
        Poisson ratio nu_s, dimensionless, in (-1, 0.5).
    mu_1, mu_2 : float
        Shear and bulk viscosity, kg/(um min).
    rho : float
        Density, kg/um^3; 0 (default) is the quasi-static limit (the physical value
        1.02e-15 kg/um^3 is negligible at cell scale).
    alpha : float
        Rate of permanent (plastic) deformation in Eq 7.2, 1/min.
    """

    E: float = 100.0
    nu: float = 0.49
    mu_1: float = 33.783
    mu_2: float = 22.523
    rho: float = 0.0
    alpha: float = 0.1

    def __post_init__(self) -> None:
        for name in ("E", "nu", "mu_1", "mu_2", "rho", "alpha"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"SubstrateParams.{name} must be a finite number, got {value!r}")
        if self.E <= 0:
            raise ValueError(f"SubstrateParams.E must be > 0 (kg/(um min^2)), got {self.E}")
        if not -1.0 < self.nu < 0.5:
            raise ValueError(f"SubstrateParams.nu must lie in (-1, 0.5), got {self.nu}")
        for name in ("mu_1", "mu_2", "rho", "alpha"):
            if getattr(self, name) < 0:
                raise ValueError(f"SubstrateParams.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def lame(self) -> tuple[float, float]:
        """Plane-strain Lame parameters (lambda, mu) of E/(1+nu)[eps + nu/(1-2nu) tr eps I]."""
        lam = self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))
        mu = self.E / (2.0 * (1.0 + self.nu))
        return lam, mu


@dataclass
class SolveStats:
    """Statistics of the linear solves of a :class:`Substrate`.

    ``iterations`` (GMRES iterations = triangular solves with the stored LU in the last
    step; 1 for the lagged scheme and the reference path) and ``residual`` (final
    ``||b - K v|| / ||b||``) describe the last step; ``refactorisations`` (after the
    initial factorisation), ``total_iterations`` and ``steps`` are cumulative;
    ``substeps`` is the number of convection sub-steps of the last step.

    The lagged scheme's residual (one product with K0 and two norms, ~10% of a step) is
    evaluated only when ``residual`` is read: the step stores the solve's right-hand side
    and solution, nothing else changes.
    """

    iterations: int = 0
    residual_value: float = field(default=0.0, repr=False)
    refactorisations: int = 0
    total_iterations: int = 0
    steps: int = 0
    substeps: int = 1
    _pending: object = field(default=None, repr=False, compare=False)

    @property
    def residual(self) -> float:
        """``||b - K v|| / ||b||`` of the last step's solve."""
        if self._pending is not None:
            self.residual_value = float(self._pending())
            self._pending = None
        return self.residual_value

    @residual.setter
    def residual(self, value: float) -> None:
        self.residual_value = float(value)
        self._pending = None

    def defer_residual(self, evaluate) -> None:
        """Set the residual to ``evaluate()``, called on first read."""
        self._pending = evaluate

    def __getstate__(self) -> dict:
        self.residual  # evaluate before pickling (the closure holds the solver's arrays)
        return self.__dict__.copy()


# ------------------------------------------------------------------------ P1 geometry
def p1_gradients(p: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of the P1 basis functions and element areas.

    Parameters
    ----------
    p : (2, nv) vertex coordinates (um); t : (3, ne) counter-clockwise triangles.

    Returns
    -------
    G : (ne, 3, 2), ``G[e, a, j] = d phi_a / d x_j`` on element e (1/um)
    area : (ne,) element areas (um^2)
    """
    x = p[:, t]  # (2, 3, ne)
    d1 = x[:, 1] - x[:, 0]
    d2 = x[:, 2] - x[:, 0]
    det = d1[0] * d2[1] - d1[1] * d2[0]
    if np.any(det <= 0):
        raise ValueError("p1_gradients: triangles must be counter-clockwise and non-degenerate")
    g1 = np.stack([d2[1], -d2[0]], axis=-1) / det[:, None]  # rows of J^{-1}, J = [d1 d2]
    g2 = np.stack([-d1[1], d1[0]], axis=-1) / det[:, None]
    return np.stack([-g1 - g2, g1, g2], axis=1), 0.5 * det


def strain_update(eps: np.ndarray, L: np.ndarray, dt: float, alpha: float,
                  L_products: np.ndarray | None = None) -> np.ndarray:
    """Semi-implicit step of the strain equation of Eq 7.2 (convection excluded), tensor form.

    ``eps^{n+1} = (eps + dt [skw(Lp) eps - eps skw(Lp) - tr(eps) sym(Lp) + sym(L)]) / (1 + alpha dt)``

    eps, L : (..., 2, 2) strain (dimensionless) and velocity gradient L_ij = d v_i/d x_j
    (1/min); dt (min); alpha (1/min); ``L_products`` (Lp) the gradient used in the
    products with eps, default L (the implicit scheme; the lagged one passes L^n).  For a
    rigid rotation (L skew) the strain rotates with the material; for a uniaxial stretch at
    rate a it follows the Eulerian strain ``1 - exp(-a t)`` (to first order in dt).
    """
    Lp = L if L_products is None else L_products
    W = 0.5 * (Lp - np.swapaxes(Lp, -1, -2))
    Dp = 0.5 * (Lp + np.swapaxes(Lp, -1, -2))
    D = 0.5 * (L + np.swapaxes(L, -1, -2))
    tr = eps[..., 0, 0] + eps[..., 1, 1]
    return (eps + dt * (W @ eps - eps @ W - tr[..., None, None] * Dp + D)) / (1.0 + alpha * dt)


def _norm(x: np.ndarray) -> float:
    """2-norm of a vector without BLAS.

    numpy's ``norm``/``dot``/``@`` go to multithreaded OpenBLAS; on a loaded 2-core
    machine its worker threads turned these microsecond calls into milliseconds (they
    wait for descheduled threads).  ``einsum`` runs in the calling thread.
    """
    return math.sqrt(float(np.einsum("i,i->", x, x)))


def _mesh_arrays(mesh):
    """(p, t, boundary vertices, skfem mesh) of a GridMesh or a skfem.MeshTri."""
    import skfem

    if isinstance(mesh, skfem.MeshTri):
        return np.asarray(mesh.p, float), np.asarray(mesh.t), mesh.boundary_nodes(), mesh
    return (np.asarray(mesh.p, float), np.asarray(mesh.t), np.asarray(mesh.boundary_vertices),
            mesh.skfem)


def _fill_reducing_order(t: np.ndarray, free_idx: np.ndarray, nv: int) -> np.ndarray:
    """The free DOFs ``free_idx`` (vector P1, 2 per vertex) in a fill-reducing order.

    Minimum degree (SuperLU's MMD on A^T + A) applied to the graph of the free
    *vertices* (two triangles' vertices are adjacent when they share a triangle), and each
    vertex's two DOFs kept next to each other.  On the SNB10 mesh (88 x 40 grid, 6786
    free DOFs) the LU of K0 then has 561k nonzeros in L + U, against 673k for MMD on the
    DOF matrix (which, pruned of its exact-zero entries, is ordered worse) and 587k-606k
    for nested dissection built from the grid lines; fewer nonzeros is a proportionally
    cheaper triangular solve (and factorisation).
    """
    verts = free_idx[::2] // 2
    if free_idx.size != 2 * verts.size or np.any(free_idx[::2] != 2 * verts) \
            or np.any(free_idx[1::2] != 2 * verts + 1):
        return free_idx  # not whole vertices: keep the natural order
    local = -np.ones(nv, dtype=np.int64)
    local[verts] = np.arange(verts.size)
    lt = local[t]  # (3, ne), -1 at constrained vertices
    a = np.concatenate([lt[0], lt[1], lt[2], lt[1], lt[2], lt[0]])
    b = np.concatenate([lt[1], lt[2], lt[0], lt[0], lt[1], lt[2]])
    keep = (a >= 0) & (b >= 0)
    n = verts.size
    graph = sp.csr_matrix((-np.ones(keep.sum()), (a[keep], b[keep])), shape=(n, n))
    graph.sum_duplicates()
    graph.data[:] = -1.0
    degree = -np.asarray(graph.sum(axis=1)).ravel()
    graph = (graph + sp.diags(degree + 1.0)).tocsc()  # an M-matrix: factorises without pivoting
    order = spla.splu(graph, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True}).perm_c
    vo = verts[np.argsort(order)]
    return np.stack([2 * vo, 2 * vo + 1], axis=1).ravel()


class _GridKernels:
    """The fast step's element operators as compiled stencils on a tensor grid (GridMesh).

    On :class:`cellshape.mesh.GridMesh` (rectangle (i, j) split into the lower-right
    triangle (v00, v10, v11) and the upper-left one (v00, v11, v01); vertex and element
    arrays reshape to (ny+1, nx+1) and (ny, nx, 2)) the P1 gradient of a triangle is a
    difference along one grid line divided by that line's spacing, so

    * ``grad``: L = B v (the sparse gradient operator) is four differences of v;
    * ``convect``: the edge fluxes q_f = |f| n_f . (v_a + v_b)/2 and the upwind jumps are
      taken per edge family (the rectangle diagonals, the vertical and the horizontal grid
      edges), in one compiled pass per sub-step (:func:`_grid_convect`);
    * ``known_load``: the lagged step's known strain parts and the load B^T (|e| S) of
      their stress, scattered per rectangle (:func:`_grid_known_load`).

    Same arithmetic as the sparse operators up to rounding (the tests compare them); no
    index arrays are streamed and no temporaries made.  The scratch arrays are shared by
    the substrates of a solver cache (`Substrate.fresh`): one step at a time per process
    (no threads stepping substrates of one mesh concurrently).
    """

    def __init__(self, mesh) -> None:
        self.nx, self.ny = mesh.nx, mesh.ny
        hx, hy = np.diff(mesh.xs), np.diff(mesh.ys)
        self.inv_hx = 1.0 / hx                      # (nx,)
        self.inv_hy = 1.0 / hy                      # (ny,)
        # edge families: diagonal (lower -> upper, normal (-hy, hx)), vertical at x_i,
        # i = 1..nx-1 (lower of i-1 -> upper of i, normal (hy, 0)), horizontal at y_j,
        # j = 1..ny-1 (upper of j-1 -> lower of j, normal (0, hx)); normals scaled by |f|
        self.dhx = 0.5 * hx                         # (nx,)
        self.dhy = 0.5 * hy                         # (ny,)
        self._scratch = np.empty(2 * (self.nx + 1) * (self.ny + 1))
        self._stress = np.empty((3, 2 * self.nx * self.ny))    # known_load's S
        self._vscratch = np.empty(2 * (self.nx + 1) * (self.ny + 1))  # eps_load's v

    def known_load(self, ec: np.ndarray, Lc: np.ndarray, dt: float, c2mu: float, clam: float,
                   load: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Y, b) of the lagged step: Y = eps* + dt X per element and
        ``b = load[free] - (int c C : Y : grad w)[free]`` (:func:`_grid_known_load`)."""
        Y = np.empty_like(ec)
        b = np.empty(free.size)
        _grid_known_load(ec, Lc, dt, c2mu, clam, self.nx, self.ny, self.dhx, self.dhy, load,
                         free, self._scratch, Y, self._stress, b)
        return Y, b

    def eps_load(self, x: np.ndarray, free: np.ndarray, ec: np.ndarray, k2mu: float,
                 klam: float) -> np.ndarray:
        """``(B^T (|e| S_eps(B x)))[free]`` for x on the free DOFs: the eps-dependent part
        of the implicit operator (:func:`_grid_eps_load`)."""
        out = np.empty(free.size)
        _grid_eps_load(x, free, ec, k2mu, klam, self.nx, self.ny, self.inv_hx, self.inv_hy,
                       self.dhx, self.dhy, self._vscratch, self._scratch, out)
        return out

    def grad(self, v: np.ndarray) -> np.ndarray:
        """Element gradients (4, ne), components (00, 01, 10, 11), of nodal v (nv, 2)."""
        L = np.empty((4, 2 * self.nx * self.ny))
        _grid_gradient(np.ascontiguousarray(v, dtype=float).reshape(-1), self.nx, self.ny,
                       self.inv_hx, self.inv_hy, L)
        return L

    def convect(self, E: np.ndarray, v: np.ndarray, dt_area: np.ndarray,
                dt_area_max: float) -> tuple[np.ndarray, int]:
        """(E - dt (v . grad) E, number of sub-steps) for strain components E (3, ne)."""
        out = np.empty_like(E)
        nsub = _grid_convect(np.ascontiguousarray(E), np.ascontiguousarray(v).reshape(-1),
                             self.nx, self.ny, self.dhx, self.dhy, dt_area, dt_area_max, out)
        return out, nsub


@kernel
def _grid_gradient(v, nx, ny, inv_hx, inv_hy, L):
    """L[2k + d, e] = d v_k / d x_d on every grid triangle e (see :class:`_GridKernels`)."""
    row = nx + 1
    for j in range(ny):
        for i in range(nx):
            a = i + row * j                    # v00; v10 = a + 1, v01 = a + row, v11 = a + row + 1
            lo = 2 * (i + nx * j)
            up = lo + 1
            for k in range(2):
                v00 = v[2 * a + k]
                v10 = v[2 * (a + 1) + k]
                v01 = v[2 * (a + row) + k]
                v11 = v[2 * (a + row + 1) + k]
                L[2 * k, lo] = (v10 - v00) * inv_hx[i]
                L[2 * k, up] = (v11 - v01) * inv_hx[i]
                L[2 * k + 1, lo] = (v11 - v10) * inv_hy[j]
                L[2 * k + 1, up] = (v01 - v00) * inv_hy[j]


@kernel
def _grid_convect(E, v, nx, ny, dhx, dhy, dt_area, dt_area_max, out):
    """Upwind transport of the P0 components E (3, ne) by nodal v (flat, 2 nv) into out.

    Edge fluxes per family: diagonal q_d[j, i] (lower -> upper half of rectangle (i, j)),
    vertical q_v[j, i] at x_{i+1} (lower of i -> upper of i+1), horizontal q_h[j, i] at
    y_{j+1} (upper of j -> lower of j+1); 0 past the last column / row.  rate_e = sum
    over inflow edges |q_f| (E_e - E_upwind); sub-cycled when the Courant bound
    3 max|q| dt / min|e| <= 0.9 fails (then n = ceil(max_e inflow_e dt / |e| / 0.9)).
    Returns the number of sub-steps.
    """
    row = nx + 1
    qd = np.empty((ny, nx))
    qv = np.empty((ny, nx))
    qh = np.empty((ny, nx))
    qmax = 0.0
    for j in range(ny):
        for i in range(nx):
            a = i + row * j
            b = a + row + 1
            q = dhx[i] * (v[2 * a + 1] + v[2 * b + 1]) - dhy[j] * (v[2 * a] + v[2 * b])
            qd[j, i] = q
            qmax = max(qmax, abs(q))
            q = dhy[j] * (v[2 * (a + 1)] + v[2 * (a + 1 + row)]) if i < nx - 1 else 0.0
            qv[j, i] = q
            qmax = max(qmax, abs(q))
            q = dhx[i] * (v[2 * (a + row) + 1] + v[2 * (a + row + 1) + 1]) if j < ny - 1 else 0.0
            qh[j, i] = q
            qmax = max(qmax, abs(q))
    if qmax == 0.0:
        out[:] = E
        return 1
    nsub = 1
    if 3.0 * qmax * dt_area_max > 0.9:     # at most 3 inflow edges per element
        worst = 0.0
        for j in range(ny):
            for i in range(nx):
                lo = 2 * (i + nx * j)
                into_lo = max(-qd[j, i], 0.0) + max(-qv[j, i], 0.0)
                into_up = max(qd[j, i], 0.0) + max(-qh[j, i], 0.0)
                if i > 0:
                    into_up += max(qv[j, i - 1], 0.0)
                if j > 0:
                    into_lo += max(qh[j - 1, i], 0.0)
                worst = max(worst, into_lo * dt_area[lo], into_up * dt_area[lo + 1])
        nsub = max(1, int(math.ceil(worst / 0.9)))
    cur = E.copy() if nsub > 1 else E
    for _ in range(nsub):                  # convection sub-steps
        for j in range(ny):
            for i in range(nx):
                lo = 2 * (i + nx * j)
                up = lo + 1
                q = qd[j, i]
                pd = max(q, 0.0)
                md = pd - q                                   # max(-q, 0), exactly
                pv = max(qv[j, i - 1], 0.0) if i > 0 else 0.0  # left of the upper half
                q = qh[j, i]                                  # above the upper half
                mh = max(q, 0.0) - q
                q = qv[j, i]                                  # right of the lower half
                mv = max(q, 0.0) - q
                ph = max(qh[j - 1, i], 0.0) if j > 0 else 0.0  # below the lower half
                # neighbours across those edges (the element itself where the edge is
                # the domain's: its coefficient is 0 there)
                left = lo - 2 if i > 0 else lo
                above = lo + 2 * nx if j < ny - 1 else lo
                right = up + 2 if i < nx - 1 else up
                below = up - 2 * nx if j > 0 else up
                s_lo = dt_area[lo] / nsub
                s_up = dt_area[up] / nsub
                for c in range(3):
                    L = cur[c, lo]
                    U = cur[c, up]
                    jd = U - L
                    rate_up = pd * jd + pv * (U - cur[c, left]) - mh * (cur[c, above] - U)
                    rate_lo = md * jd + mv * (cur[c, right] - L) - ph * (L - cur[c, below])
                    out[c, lo] = L - s_lo * -rate_lo
                    out[c, up] = U - s_up * rate_up
        if nsub > 1:
            cur[:] = out
    return nsub


@kernel
def _lagged_known(ec, Lc, dt, c2mu, clam, Y, S):
    """The lagged step's known parts per element: Y = eps* + dt X and S = c C : Y.

    X = skw(Lp) eps* - eps* skw(Lp) - tr(eps*) sym(Lp), components (xx, xy, yy), with
    Lp = L^n (components 00, 01, 10, 11); C : Y = 2 mu Y + lam tr(Y) I.
    """
    for k in range(ec.shape[1]):
        e0, e1, e2 = ec[0, k], ec[1, k], ec[2, k]
        L0, L1, L2, L3 = Lc[0, k], Lc[1, k], Lc[2, k], Lc[3, k]
        tre = e0 + e2
        skew2 = L1 - L2                                # 2 skw(Lp)_01
        we1 = skew2 * e1
        y0 = (we1 - tre * L0) * dt + e0
        y1 = (0.5 * (skew2 * (e2 - e0) - tre * (L1 + L2))) * dt + e1
        y2 = (-we1 - tre * L3) * dt + e2
        Y[0, k], Y[1, k], Y[2, k] = y0, y1, y2
        trY = clam * (y0 + y2)
        S[0, k] = c2mu * y0 + trY
        S[1, k] = c2mu * y1
        S[2, k] = c2mu * y2 + trY


@kernel
def _grid_known_load(ec, Lc, dt, c2mu, clam, nx, ny, hxh, hyh, load, free, F, Y, S, b):
    """:func:`_lagged_known` (Y, S) and the load of the stress S, in one call:
    b = load[free] - (int S : grad w)[free] for the P0 symmetric stress S = c C : Y
    (components xx, xy, yy) on the grid triangles; F (2 nv) is scratch.  (Two loops: one
    fused loop was slower, 42 against 32 us on the SNB10 mesh.)

    ``|e| grad phi`` on the lower half (v00, v10, v11) is (-hy, 0), (hy, -hx), (0, hx)
    over 2 and on the upper half (v00, v11, v01) (0, -hx), (hy, 0), (-hy, hx) over 2
    (hxh, hyh: half the spacings)."""
    _lagged_known(ec, Lc, dt, c2mu, clam, Y, S)
    F[:] = 0.0
    row = nx + 1
    for j in range(ny):
        for i in range(nx):
            e = 2 * (i + nx * j)
            _scatter_stress(F, i + row * j, row, hxh[i], hyh[j], S[0, e], S[1, e], S[2, e],
                            S[0, e + 1], S[1, e + 1], S[2, e + 1])
    for r in range(free.size):
        b[r] = load[free[r]] - F[free[r]]


@kernel
def _scatter_stress(F, a00, row, hx, hy, lxx, lxy, lyy, uxx, uxy, uyy):
    """F += int S : grad phi over rectangle a00 (vertex index of its lower-left corner) of
    the P0 symmetric stresses of its lower (l) and upper (u) halves; hx, hy: half the
    spacings (see :func:`_grid_known_load`)."""
    a10 = a00 + 1
    a01 = a00 + row
    a11 = a01 + 1
    F[2 * a00] -= hy * lxx + hx * uxy
    F[2 * a00 + 1] -= hy * lxy + hx * uyy
    F[2 * a10] += hy * lxx - hx * lxy
    F[2 * a10 + 1] += hy * lxy - hx * lyy
    F[2 * a11] += hx * lxy + hy * uxx
    F[2 * a11 + 1] += hx * lyy + hy * uxy
    F[2 * a01] += hx * uxy - hy * uxx
    F[2 * a01 + 1] += hx * uyy - hy * uxy


@kernel
def _eps_stress_at(L00, L01, L10, L11, e00, e01, e11, k2mu, klam):
    """(xx, xy, yy) of ``Substrate._eps_stress_flat`` for one element (same arithmetic)."""
    w = 0.5 * (L01 - L10)
    tre = e00 + e11
    vol = klam * tre * (L00 + L11)
    diag = 2.0 * k2mu * w * e01
    return (diag - k2mu * tre * L00 - vol, k2mu * (w * (e11 - e00) - 0.5 * tre * (L01 + L10)),
            -diag - k2mu * tre * L11 - vol)


@kernel
def _grid_eps_load(x, free, ec, k2mu, klam, nx, ny, inv_hx, inv_hy, hxh, hyh, V, F, out):
    """out = (B^T (|e| S_eps(L)))[free] for L = B x: the eps-dependent part of the implicit
    operator applied to x (free DOFs), as ``Substrate._apply``'s sparse products.

    V (2 nv) and F (2 nv) are scratch.  Per grid triangle the gradient of
    :func:`_grid_gradient`, the stress of ``Substrate._eps_stress_flat`` (symmetric) and
    the scatter of :func:`_scatter_stress`.
    """
    V[:] = 0.0
    for r in range(free.size):
        V[free[r]] = x[r]
    F[:] = 0.0
    row = nx + 1
    for j in range(ny):
        for i in range(nx):
            a = i + row * j
            e = 2 * (i + nx * j)
            ihx, ihy = inv_hx[i], inv_hy[j]
            b, c, d = a + 1, a + row + 1, a + row        # v10, v11, v01
            lxx, lxy, lyy = _eps_stress_at(                  # lower (v00, v10, v11)
                (V[2 * b] - V[2 * a]) * ihx, (V[2 * c] - V[2 * b]) * ihy,
                (V[2 * b + 1] - V[2 * a + 1]) * ihx, (V[2 * c + 1] - V[2 * b + 1]) * ihy,
                ec[0, e], ec[1, e], ec[2, e], k2mu, klam)
            uxx, uxy, uyy = _eps_stress_at(                  # upper (v00, v11, v01)
                (V[2 * c] - V[2 * d]) * ihx, (V[2 * d] - V[2 * a]) * ihy,
                (V[2 * c + 1] - V[2 * d + 1]) * ihx, (V[2 * d + 1] - V[2 * a + 1]) * ihy,
                ec[0, e + 1], ec[1, e + 1], ec[2, e + 1], k2mu, klam)
            _scatter_stress(F, a, row, hxh[i], hyh[j], lxx, lxy, lyy, uxx, uxy, uyy)
    for r in range(free.size):
        out[r] = F[free[r]]


@kernel
def _displace(u, v, dt):
    """u += dt v in place (flat arrays); returns (every v finite, some v != 0)."""
    finite, moving = True, False
    for k in range(u.size):
        vk = v[k]
        u[k] += dt * vk
        if vk != 0.0:
            moving = True
            if not math.isfinite(vk):   # NaN != 0 too
                finite = False
    return finite, moving


@kernel
def _lagged_strain(Y, Lc, c, cdt):
    """eps^{n+1} = c Y + c dt sym(L^{n+1}), in place in Y (components xx, xy, yy)."""
    for k in range(Y.shape[1]):
        Y[0, k] = Y[0, k] * c + cdt * Lc[0, k]
        Y[1, k] = Y[1, k] * c + (0.5 * cdt) * (Lc[1, k] + Lc[2, k])
        Y[2, k] = Y[2, k] * c + cdt * Lc[3, k]


def _to_tensor(ec: np.ndarray) -> np.ndarray:
    """(3, ne) components (xx, xy, yy) -> symmetric (ne, 2, 2)."""
    out = np.empty((ec.shape[1], 2, 2))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = ec[0], ec[1], ec[1], ec[2]
    return out


def _gradient_tensor(Lc: np.ndarray) -> np.ndarray:
    """(4, ne) components (00, 01, 10, 11) -> (ne, 2, 2)."""
    return Lc.reshape(2, 2, -1).transpose(2, 0, 1).copy()


# --------------------------------------------------------------------------- substrate
class Substrate:
    """The morphoelastic substrate on a fixed mesh, advanced by :meth:`step`.

    Parameters
    ----------
    mesh : cellshape.mesh.GridMesh (or skfem.MeshTri)
        Fixed triangular mesh of the domain (um); v = 0 on its outer boundary.
    params : SubstrateParams
        Material parameters (Table 7.1 defaults).
    dt : float
        Time step (min), fixed for the lifetime of the object (the constant part of the
        operator is assembled and factorised with it).
    fast : bool
        True: matrix-free eps-dependent operator, LU-preconditioned GMRES with
        factorisation reuse.  False: reference path (skfem assembly + spsolve per step).
    rtol : float
        Relative residual tolerance of the fast solver, ``||b - K v|| <= rtol ||b||``.
    convection : bool
        Include the explicit upwind transport (v . grad) eps of the material derivative.
    refactor_after : int
        Refactorise the preconditioner once a solve needs this many iterations.
    max_iterations : int
        Iterations after which an unconverged solve refactorises and restarts.
    extrapolate : bool
        Start the iteration from the linear extrapolation 2 v^n - v^{n-1} (else v^n).
    scheme : {"implicit", "lagged"}
        "implicit" (default, MODEL.md): L = grad v^{n+1} everywhere in the strain update.
        "lagged": the products of eps with L (``skw(L) eps - eps skw(L) - tr(eps) sym(L)``)
        use the previous step's L^n, only the ``sym(L)`` source and the viscous stress
        use L^{n+1}.  The operator is then the constant, symmetric K0, factorised once:
        exactly one triangular solve per step.  Also first order in dt; the two schemes
        share every steady state (see tests/test_substrate.py for their difference).

    State: ``v`` (nv, 2) um/min, ``u`` (nv, 2) um, ``eps`` (ne, 2, 2) (a property; assign
    to set an initial strain), ``time`` (min).  ``stats`` (:class:`SolveStats`).
    """

    def __init__(self, mesh, params: SubstrateParams | None = None, dt: float = 0.1, *,
                 fast: bool = True, rtol: float = 1e-10, convection: bool = True,
                 refactor_after: int = 6, max_iterations: int = 30,
                 extrapolate: bool = True, scheme: str = "implicit") -> None:
        if not dt > 0:
            raise ValueError(f"Substrate dt must be > 0 (min), got {dt}")
        if not 0 < rtol < 1:
            raise ValueError(f"Substrate rtol must lie in (0, 1), got {rtol}")
        if scheme not in ("implicit", "lagged"):
            raise ValueError(f"Substrate scheme must be 'implicit' or 'lagged', got {scheme!r}")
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
        self.extrapolate = bool(extrapolate)
        self.scheme = scheme

        p, t, bnd, self._skmesh = _mesh_arrays(mesh)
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

        free = np.ones(self.n_dofs, dtype=bool)
        free[2 * bnd] = False
        free[2 * bnd + 1] = False
        # the free DOFs, numbered in a fill-reducing order: every free-DOF vector and
        # matrix (K0, the LU, B restricted to the free columns) uses this order
        self._free_idx = _fill_reducing_order(t, np.flatnonzero(free), nv) if self.fast \
            else np.flatnonzero(free)
        self._nf = self._free_idx.size

        self._setup_gradient_operator()
        self._setup_convection()
        from cellshape.mesh import GridMesh

        self._grid = _GridKernels(mesh) if self.fast and isinstance(mesh, GridMesh) else None
        self._mass = self._mass_matrix() if self.params.rho > 0 else None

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
            import skfem

            centroid = (np.array([[1.0 / 3.0], [1.0 / 3.0]]), np.array([0.5]))  # one-point rule
            self._basis = skfem.Basis(self._skmesh, skfem.ElementVector(skfem.ElementTriP1()),
                                      quadrature=centroid)

    def __getstate__(self) -> dict:
        """Picklable state: the SuperLU factorisation is dropped and rebuilt on load."""
        state = self.__dict__.copy()
        state.pop("_lu", None)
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
        replaces ``_lu`` on the copy only).  Costs microseconds instead of a set-up."""
        if self._recovery is None:             # depends on the mesh only: built once, shared
            from cellshape.coupling import GradientRecovery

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
        if self.fast and (self.scheme == "implicit" and self._e.any()):
            new._factorise(new._e)          # the preconditioner of a strained original
            new.stats.refactorisations = 0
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

    # -------------------------------------------------------------- element kernels
    def _setup_gradient_operator(self) -> None:
        """Sparse B (4 ne, 2 nv): (B @ v.ravel()).reshape(4, ne) = (L00, L01, L10, L11).

        Row ``(2 i + j) ne + e`` is d v_i / d x_j on element e.  ``B.T @ (area S).ravel()``
        is the load ``int S : grad w`` of a P0 tensor field S in the same component order.
        """
        ne, t, G = self.n_elements, self._t, self._G
        rows, cols, vals = [], [], []
        for i in range(2):  # the 4 tensor components, not elements
            for j in range(2):
                rows.append(np.repeat((2 * i + j) * ne + np.arange(ne), 3))
                cols.append((2 * t.T + i).ravel())
                vals.append(G[:, :, j].ravel())
        B = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(4 * ne, self.n_dofs))
        self._B = B
        self._BT = B.T.tocsr()
        self._Bf = B[:, self._free_idx].tocsr()
        self._BfT = self._Bf.T.tocsr()
        # load int S : grad w of a symmetric P0 stress given by its components (xx, xy, yy),
        # areas folded in, free rows only: (nf, 3 ne)
        BTa = (self._BfT @ sp.diags(np.tile(self._area, 4))).tocsc()
        self._SfT = sp.hstack([BTa[:, :ne], BTa[:, ne:2 * ne] + BTa[:, 2 * ne:3 * ne],
                               BTa[:, 3 * ne:]]).tocsr()
        self._SfT.sort_indices()

    def _elastic_flat(self, ec: np.ndarray) -> np.ndarray:
        """C : eps = 2 mu eps + lambda tr(eps) I, as (4, ne) components from (3, ne)."""
        tr = self._lam * (ec[0] + ec[2])
        m2 = 2.0 * self._mu
        return np.stack([m2 * ec[0] + tr, m2 * ec[1], m2 * ec[1], m2 * ec[2] + tr])

    def _const_stress_flat(self, Lc: np.ndarray) -> np.ndarray:
        """eps-independent part of sigma^{n+1}(L): (c dt 2 mu + mu_1) sym L + (c dt lam + mu_2) tr L I."""
        a = self._k2mu + self.params.mu_1
        b = (self._klam + self.params.mu_2) * (Lc[0] + Lc[3])
        off = 0.5 * a * (Lc[1] + Lc[2])
        return np.stack([a * Lc[0] + b, off, off, a * Lc[3] + b])

    def _eps_stress_flat(self, Lc: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """eps-dependent part of sigma^{n+1}(L): c dt C : [skw(L) eps - eps skw(L) - tr(eps) sym(L)].

        With w = skw(L)_01 the commutator is ``[[2 w e01, w (e11 - e00)], [., -2 w e01]]``
        (symmetric, traceless: C acts on it as 2 mu).  Lc (4, ne), ec (3, ne) -> (4, ne).
        """
        L00, L01, L10, L11 = Lc
        e00, e01, e11 = ec
        w = 0.5 * (L01 - L10)
        tre = e00 + e11
        vol = self._klam * tre * (L00 + L11)
        off = self._k2mu * (w * (e11 - e00) - 0.5 * tre * (L01 + L10))
        diag = 2.0 * self._k2mu * w * e01
        return np.stack([diag - self._k2mu * tre * L00 - vol, off, off,
                         -diag - self._k2mu * tre * L11 - vol])

    def _load_of_stress(self, S: np.ndarray) -> np.ndarray:
        """int S : grad w for every P1 test function (flattened, all DOFs); S (4, ne)."""
        return self._BT @ (S * self._area).ravel()

    def _element_matrices(self, stress_flat) -> np.ndarray:
        """(ne, 6, 6) element matrices ``|e| sigma(L(phi_ak)) : grad phi_bi`` of a linear stress map.

        Rows (b, i), columns (a, k) in local order, DOF ``2 t[b] + i``.
        """
        ne, G = self.n_elements, self._G
        Ke = np.empty((ne, 3, 2, 3, 2))
        for a in range(3):  # the 6 local unit DOFs, not elements
            for k in range(2):
                Lc = np.zeros((4, ne))
                Lc[2 * k] = G[:, a, 0]  # L_{k q} = G[a, q]
                Lc[2 * k + 1] = G[:, a, 1]
                S = stress_flat(Lc) * self._area  # (4, ne) = S_ij
                Ke[:, :, 0, a, k] = S[0][:, None] * G[:, :, 0] + S[1][:, None] * G[:, :, 1]
                Ke[:, :, 1, a, k] = S[2][:, None] * G[:, :, 0] + S[3][:, None] * G[:, :, 1]
        return Ke.reshape(ne, 6, 6)

    # ------------------------------------------------------------------- convection
    def _setup_convection(self) -> None:
        m = self._skmesh
        f2t = np.asarray(m.f2t)
        facets = np.asarray(m.facets)
        inner = f2t[1] >= 0
        self._cf = facets[:, inner]  # (2, nfi) vertices of the interior edges
        e1, e2 = f2t[0, inner], f2t[1, inner]
        pa, pb = self._p[:, self._cf[0]], self._p[:, self._cf[1]]
        d = pb - pa
        n = np.vstack([d[1], -d[0]])  # normal scaled by the edge length
        cent1 = self._p[:, self._t[:, e1]].mean(axis=1)
        sign = np.sign(np.sum(n * (0.5 * (pa + pb) - cent1), axis=0))
        self._cn = n * sign  # (2, nfi), pointing from e1 to e2
        ne, nfi = self.n_elements, e1.size
        self._ce1, self._ce2 = e1, e2
        # edge flux q_f = |f| n_f . (v_a + v_b) / 2 = (Q @ v.ravel())_f
        rows = np.repeat(np.arange(nfi), 4)
        cols = np.stack([2 * self._cf[0], 2 * self._cf[0] + 1,
                         2 * self._cf[1], 2 * self._cf[1] + 1], axis=1).ravel()
        vals = 0.5 * np.stack([self._cn[0], self._cn[1], self._cn[0], self._cn[1]], axis=1).ravel()
        self._Q = sp.csr_matrix((vals, (rows, cols)), shape=(nfi, self.n_dofs))
        # fixed operators of the fast transport on the flattened components (3 ne,):
        # D3: differences d_f = eps_e2 - eps_e1 across each interior edge, per component;
        # S3: scatter of [q+ d; q- d] (per component) as +q+ d into e2 and -q- d into e1,
        # so that (S3 @ W) is the upwind rate sum_{f in} |q_f| (eps_e - eps_upwind);
        # Sabs: the inflow sum_{f in} |q_f| of [q+; q-] (only when the Courant bound fails)
        f = np.arange(nfi)
        D = sp.csr_matrix((np.r_[np.ones(nfi), -np.ones(nfi)], (np.r_[f, f], np.r_[e2, e1])),
                          shape=(nfi, ne))
        S = sp.csr_matrix((np.r_[np.ones(nfi), -np.ones(nfi)], (np.r_[e2, e1], np.r_[f, nfi + f])),
                          shape=(ne, 2 * nfi))
        self._D3 = sp.block_diag([D] * 3, format="csr")
        self._S3 = sp.block_diag([S] * 3, format="csr")
        self._Sabs = abs(S).tocsr()
        self._dt_area = self.dt / self._area
        self._dt_area_max = float(self._dt_area.max())

    def _convect(self, ec: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Components (3, ne) of eps - dt (v . grad) eps, first-order upwind with the edge fluxes of v.

        ``(v . grad) eps ~ sum_f q_f (eps_f - eps_e) / |e|`` with q_f the outward flux and
        eps_f the upwind value: only inflow edges contribute,
        ``rate_e = sum_{f in} |q_f| (eps_e - eps_neighbour) / |e|``.  Four products with
        fixed sparse matrices: the fluxes ``q = Q v``, the jumps ``D3 eps`` across the
        edges, their upwind scatter ``S3 [q+ jump; q- jump]`` and (only if the bound
        ``3 max|q| dt / min|e| <= 0.9`` on the Courant number fails) the inflows.
        """
        if self._grid is not None:
            return self._convect_grid(ec, v)
        q = self._Q @ v.reshape(-1)
        qmax = float(np.max(np.abs(q))) if q.size else 0.0
        if qmax == 0.0:
            self.stats.substeps = 1
            return ec
        nfi = q.size
        qq = np.empty(2 * nfi)                    # [q+, q-]: flux into e2, into e1
        np.maximum(q, 0.0, out=qq[:nfi])
        np.subtract(qq[:nfi], q, out=qq[nfi:])    # max(q, 0) - q = max(-q, 0), exactly
        # every element has at most 3 inflow edges, so the Courant number is at most
        if 3.0 * qmax * self._dt_area_max <= 0.9:
            nsub = 1
        else:
            inflow = self._Sabs @ qq
            nsub = max(1, math.ceil(float(np.max(inflow * self._dt_area)) / 0.9))
        self.stats.substeps = nsub
        scale = self._dt_area if nsub == 1 else self._dt_area / nsub
        qq = qq.reshape(1, 2, nfi)
        e = ec
        for _ in range(nsub):  # convection sub-steps, not a loop over elements
            jump = (self._D3 @ e.ravel()).reshape(3, 1, nfi)
            rate = (self._S3 @ (qq * jump).ravel()).reshape(3, -1)
            e = e - scale * rate
        return e

    def _convect_grid(self, ec: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`_convect` with the compiled grid stencil of :class:`_GridKernels` (same scheme)."""
        e, self.stats.substeps = self._grid.convect(ec, v, self._dt_area, self._dt_area_max)
        return e

    # ------------------------------------------------------------------ assembly
    def _mass_matrix(self) -> sp.csr_matrix:
        """Consistent P1 vector mass matrix (all DOFs), um^2."""
        import skfem
        from skfem.helpers import dot

        basis = skfem.Basis(self._skmesh, skfem.ElementVector(skfem.ElementTriP1()), intorder=2)

        @skfem.BilinearForm
        def vmass(u, w, _):
            return dot(u, w)

        return vmass.assemble(basis).tocsr()

    def _setup_fast(self) -> None:
        """Fixed CSR pattern over the free DOFs, COO->CSR map, K0, first factorisation."""
        edofs = (2 * self._t.T[:, :, None] + np.arange(2)).reshape(-1, 6)
        renum = -np.ones(self.n_dofs, dtype=np.int64)
        renum[self._free_idx] = np.arange(self._nf)
        rows = renum[np.repeat(edofs, 6, axis=1).ravel()]
        cols = renum[np.tile(edofs, (1, 6)).ravel()]
        keep = (rows >= 0) & (cols >= 0)
        nf = self._nf
        ukey, inv = np.unique(rows[keep] * nf + cols[keep], return_inverse=True)
        self._pat_indices = (ukey % nf).astype(np.int32)
        self._pat_indptr = np.searchsorted(ukey // nf, np.arange(nf + 1)).astype(np.int32)
        self._pat_keep = keep
        self._pat_inv = inv.ravel()
        self._pat_nnz = ukey.size
        K0 = self._csr(self._scatter(self._element_matrices(self._const_stress_flat)))
        if self._mass is not None:
            fi = self._free_idx
            K0 = (K0 + (self.params.rho / self.dt) * self._mass[fi][:, fi]).tocsr()
        K0.sort_indices()
        self._K0 = K0
        self._factorise(self._e)
        self.stats.refactorisations = 0

    def _scatter(self, Ke: np.ndarray) -> np.ndarray:
        """CSR data (fixed pattern over the free DOFs) of element matrices Ke (ne, 6, 6)."""
        return np.bincount(self._pat_inv, weights=Ke.reshape(-1)[self._pat_keep],
                           minlength=self._pat_nnz)

    def _csr(self, data: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((data, self._pat_indices, self._pat_indptr), shape=(self._nf, self._nf))

    def operator(self, eps=None) -> sp.csr_matrix:
        """The full system matrix K(eps) over the free DOFs (CSR, fast path only).

        ``eps`` (ne, 2, 2) defaults to the current strain.  Assembled by vectorised numpy
        into the fixed pattern.  Rows and columns are the free DOFs in increasing order
        (the solver works in a fill-reducing order of them internally).
        """
        if not self.fast:
            raise RuntimeError("Substrate.operator is available on the fast path (fast=True) only")
        K = self._assemble(self._e if eps is None else Substrate._components(eps))
        natural = np.argsort(self._free_idx)  # internal (fill-reducing) -> increasing DOF order
        return K[natural][:, natural].tocsr()

    def _assemble(self, ec: np.ndarray) -> sp.csr_matrix:
        """K0 + the eps-dependent part for strain components ec (3, ne), fixed CSR pattern."""
        Ke = self._element_matrices(lambda Lc: self._eps_stress_flat(Lc, ec))
        return (self._K0 + self._csr(self._scatter(Ke))).tocsr()

    @staticmethod
    def _components(eps) -> np.ndarray:
        e = np.asarray(eps, dtype=float)
        return np.stack([e[:, 0, 0], 0.5 * (e[:, 0, 1] + e[:, 1, 0]), e[:, 1, 1]])

    def _factorise(self, ec: np.ndarray) -> None:
        """Sparse LU of K(eps); the free DOFs are already in a fill-reducing order
        (:func:`_fill_reducing_order`), so SuperLU keeps the columns as they are."""
        self._lu = spla.splu(self._assemble(ec).tocsc(), permc_spec="NATURAL")
        self.stats.refactorisations += 1

    def _apply(self, x: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """K(eps) x over the free DOFs; the eps-dependent part matrix-free."""
        if self._grid is not None:
            return self._K0 @ x + self._grid.eps_load(x, self._free_idx, ec, self._k2mu,
                                                      self._klam)
        Lc = (self._Bf @ x).reshape(4, -1)
        return self._K0 @ x + self._BfT @ (self._eps_stress_flat(Lc, ec) * self._area).ravel()

    # -------------------------------------------------------------------- stepping
    def step(self, nodal_force) -> np.ndarray:
        """Advance one time step dt under the nodal loads; returns v^{n+1} (nv, 2), um/min.

        Parameters
        ----------
        nodal_force : (nv, 2) array
            Load vector ``<f, phi_k>`` of the forces on the substrate (kg um/min^2), e.g.
            :func:`cellshape.coupling.point_load` of the point forces of Eq 7.4-7.8.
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
        known = self._c * self._elastic_flat(ec)  # stress terms known before the solve
        b = load.reshape(-1) - self._load_of_stress(known)
        if self._mass is not None:
            rho = self.params.rho
            b += (rho / self.dt) * (self._mass @ self.v.reshape(-1)) - rho * self._inertia_load(self.v)
        vf = self._solve_fast(b[self._free_idx], ec)
        vflat = np.zeros(self.n_dofs)
        vflat[self._free_idx] = vf
        Lc = (self._Bf @ vf).reshape(4, -1)
        # eps^{n+1} = c (eps* + dt [skw(L) eps* - eps* skw(L) - tr(eps*) sym(L) + sym(L)]),
        # L = L^{n+1}
        Lp = Lc
        w = 0.5 * (Lp[1] - Lp[2])
        tre = ec[0] + ec[2]
        dt = self.dt
        self._e = self._c * np.stack([
            ec[0] + dt * (2.0 * w * ec[1] - tre * Lp[0] + Lc[0]),
            ec[1] + dt * (w * (ec[2] - ec[0]) + 0.5 * (Lc[1] + Lc[2] - tre * (Lp[1] + Lp[2]))),
            ec[2] + dt * (-2.0 * w * ec[1] - tre * Lp[3] + Lc[3]),
        ])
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
        if self._grid is not None:
            Y, b = self._grid.known_load(ec, self._Lc, dt, self._c2mu, self._clam,
                                         np.ascontiguousarray(load, dtype=float).reshape(-1),
                                         self._free_idx)
        else:
            Y = np.empty_like(ec)
            S = np.empty_like(ec)
            _lagged_known(ec, self._Lc, dt, self._c2mu, self._clam, Y, S)
            b = load.reshape(-1)[self._free_idx] - self._SfT @ S.ravel()
        if self._mass is not None:
            rho = self.params.rho
            b += ((rho / self.dt) * (self._mass @ self.v.reshape(-1))
                  - rho * self._inertia_load(self.v))[self._free_idx]
        vf = self._solve_constant(b)
        vflat = np.zeros(self.n_dofs)
        vflat[self._free_idx] = vf
        Lc = self._grid.grad(vflat) if self._grid is not None else (self._Bf @ vf).reshape(4, -1)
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

    def _inertia_load(self, v: np.ndarray) -> np.ndarray:
        """int [(v . grad) v + v div v] . w, one-point quadrature (centroid), flattened."""
        Lc = (self._B @ v.reshape(-1)).reshape(4, -1)
        vc = v[self._t].mean(axis=0)  # (ne, 2) centroid values
        div = Lc[0] + Lc[3]
        a0 = Lc[0] * vc[:, 0] + Lc[1] * vc[:, 1] + vc[:, 0] * div
        a1 = Lc[2] * vc[:, 0] + Lc[3] * vc[:, 1] + vc[:, 1] * div
        wgt = self._area / 3.0
        out = np.zeros((self.n_vertices, 2))
        for c, a in enumerate((a0, a1)):  # 2 components
            out[:, c] = np.bincount(self._t.ravel(), weights=np.tile(a * wgt, 3),
                                    minlength=self.n_vertices)
        return out.ravel()

    def _reference_convect(self, eps: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Upwind transport of eps (ne, 2, 2), edge by edge with ``np.add.at`` (reference path)."""
        e1, e2 = self._ce1, self._ce2
        q = np.einsum("fi,if->f", 0.5 * (v[self._cf[0]] + v[self._cf[1]]), self._cn)
        inflow = np.zeros(self.n_elements)
        np.add.at(inflow, e2, np.maximum(q, 0.0))
        np.add.at(inflow, e1, np.maximum(-q, 0.0))
        nsub = max(1, math.ceil(float(np.max(inflow / self._area)) * self.dt / 0.9))
        self.stats.substeps = nsub
        h = self.dt / nsub
        for _ in range(nsub):  # convection sub-steps
            rate = np.zeros_like(eps)  # sum over inflow edges of |q| (eps_e - eps_upwind)
            np.add.at(rate, e2, np.maximum(q, 0.0)[:, None, None] * (eps[e2] - eps[e1]))
            np.add.at(rate, e1, np.maximum(-q, 0.0)[:, None, None] * (eps[e1] - eps[e2]))
            eps = eps - h * rate / self._area[:, None, None]
        return eps

    def _reference_step(self, load: np.ndarray) -> np.ndarray:
        """One step on the reference path: skfem assembly, ``spsolve``, tensor-form update."""
        import skfem
        from skfem.helpers import ddot, dot, eye, grad, mul, sym_grad, trace, transpose

        eps = _to_tensor(self._e)
        if self.convection:
            eps = self._reference_convect(eps, self.v)
        lam, mu = self._lam, self._mu
        k = self._c * self.dt
        mu1, mu2, rho = self.params.mu_1, self.params.mu_2, self.params.rho

        implicit = self.scheme == "implicit"

        def products(L, E):  # skw(L) E - E skw(L) - tr(E) sym(L)
            W = 0.5 * (L - transpose(L))
            return mul(W, E) - mul(E, W) - trace(E) * 0.5 * (L + transpose(L))

        @skfem.BilinearForm
        def operator(v, w, p):
            D = sym_grad(v)
            X = D + products(grad(v), p.eps) if implicit else D
            sig = k * (2.0 * mu * X + lam * eye(trace(X), 2)) + mu1 * D + mu2 * eye(trace(D), 2)
            return ddot(sig, grad(w))

        @skfem.LinearForm
        def rhs(w, p):
            E = p.eps
            S = self._c * (2.0 * mu * E + lam * eye(trace(E), 2))
            if not implicit:  # the products with the previous gradient L^n
                X = products(p.Lold, E)
                S = S + k * (2.0 * mu * X + lam * eye(trace(X), 2))
            return -ddot(S, grad(w))

        @skfem.LinearForm
        def inertia(w, p):  # rho [(v . grad) v + v div v] at the old step
            vo = p.vold
            return -rho * dot(mul(grad(vo), vo) + vo * trace(grad(vo)), w)

        epsq = np.transpose(eps, (1, 2, 0))[..., None]  # (2, 2, ne, 1 quadrature point)
        K = operator.assemble(self._basis, eps=epsq).tocsr()
        Lold = np.transpose(_gradient_tensor(self._Lc), (1, 2, 0))[..., None]
        b = load.reshape(-1) + rhs.assemble(self._basis, eps=epsq, Lold=Lold)
        if rho > 0:
            K = K + (rho / self.dt) * self._mass
            b = b + (rho / self.dt) * (self._mass @ self.v.reshape(-1))
            b = b + inertia.assemble(self._basis, vold=self.v.reshape(-1))
        fi = self._free_idx
        Kff = K[fi][:, fi].tocsc()
        x = np.zeros(self.n_dofs)
        x[fi] = spla.spsolve(Kff, b[fi])
        nb = np.linalg.norm(b[fi])
        st = self.stats
        st.iterations = 1
        st.residual = float(np.linalg.norm(b[fi] - Kff @ x[fi]) / nb) if nb > 0 else 0.0
        st.total_iterations += 1
        v = x.reshape(-1, 2)
        L = np.zeros((self.n_elements, 2, 2))  # element gradient sum_a v_a (x) grad phi_a
        for a in range(3):  # the 3 local vertices
            L += v[self._t[a]][:, :, None] * self._G[:, a, None, :]
        Lp = None if implicit else _gradient_tensor(self._Lc)
        self._e = Substrate._components(strain_update(eps, L, self.dt, self.params.alpha, Lp))
        return self._advance(x, L.transpose(1, 2, 0).reshape(4, -1))

    def _solve_constant(self, b: np.ndarray) -> np.ndarray:
        """K0 v = b with the stored factorisation of the constant operator (lagged scheme)."""
        st = self.stats
        x = self._lu.solve(b)
        K0 = self._K0

        def residual() -> float:
            nb = _norm(b)
            return _norm(b - K0 @ x) / nb if nb > 0 else 0.0

        st.iterations = 1
        st.defer_residual(residual)
        st.total_iterations += 1
        return x

    def _solve_fast(self, b: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """K(eps*) v = b by LU-preconditioned GMRES from the extrapolated v; refactorises as needed.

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
        x = self.v.reshape(-1)[self._free_idx]
        if self.extrapolate:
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

    def _gmres(self, b: np.ndarray, x0: np.ndarray, ec: np.ndarray, tol: float):
        """One cycle of right-preconditioned GMRES (preconditioner: the stored LU).

        Minimises the true residual ``||b - K x||`` over ``x0 + LU^{-1} Krylov``; returns
        (x, residual norm, iterations).  Classical Gram-Schmidt with one
        reorthogonalisation, least squares on the small Hessenberg matrix.
        """
        m = self.max_iterations
        r = b - self._apply(x0, ec)
        beta = _norm(r)
        if beta <= tol:
            return x0, beta, 0
        V = np.empty((m + 1, b.size))
        Z = np.empty((m, b.size))
        H = np.zeros((m + 1, m))
        V[0] = r / beta
        res, y, j = beta, None, 0
        for j in range(m):  # Krylov iterations
            Z[j] = self._lu.solve(V[j])
            w = self._apply(Z[j], ec)
            Vj = V[: j + 1]
            h = np.einsum("ij,j->i", Vj, w)  # einsum, not BLAS: see _norm
            w -= np.einsum("i,ij->j", h, Vj)
            h2 = np.einsum("ij,j->i", Vj, w)
            w -= np.einsum("i,ij->j", h2, Vj)
            H[: j + 1, j] = h + h2
            H[j + 1, j] = _norm(w)
            rhs = np.zeros(j + 2)
            rhs[0] = beta
            y = np.linalg.lstsq(H[: j + 2, : j + 1], rhs, rcond=None)[0]
            res = float(np.linalg.norm(rhs - H[: j + 2, : j + 1] @ y))
            if res <= tol or H[j + 1, j] <= 1e-14 * beta:
                break
            V[j + 1] = w / H[j + 1, j]
        return x0 + np.einsum("i,ij->j", y, Z[: j + 1]), res, j + 1

    def solve_floor(self) -> np.ndarray:
        """One triangular solve with the stored factorisation (benchmark 'floor'), free DOFs."""
        if not self.fast:
            raise RuntimeError("Substrate.solve_floor needs the fast path (fast=True)")
        return self._lu.solve(np.ones(self._nf))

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

        ``located`` is a :class:`cellshape.coupling.Located` of this mesh.
        """
        from cellshape.coupling import interpolate

        return interpolate(self.mesh, self.v, located)

    def velocity_gradient_at(self, located) -> np.ndarray:
        """Recovered (continuous) velocity gradient at located points, (n, 2, 2), 1/min.

        ``[:, i, j] = d v_i / d x_j`` from the nodal gradient recovery of
        :class:`cellshape.coupling.GradientRecovery` (area-weighted averages of the element
        gradients), interpolated with P1; exact for linear v.  ``located`` is a
        :class:`cellshape.coupling.Located` of this mesh.
        """
        from cellshape.coupling import GradientRecovery

        if self._recovery is None:
            self._recovery = GradientRecovery(self.mesh)
        # the recovery is evaluated only at the vertices of the points' triangles
        return self._recovery.at(self.v, located)
