"""The substrate step's element operators as compiled stencils on a tensor grid (numba).

The pointwise formulas are stated once, as inline kernels that every path calls: the
strain update of Eq 7.2 (:func:`_strain_step_at`, both schemes), the isotropic stress
maps of Eq 7.3 (:func:`_isotropic_at`: C : eps, the viscous stress, the eps-independent
operator) and the eps-dependent stress linear in L (:func:`_eps_stress_at`, the
matrix-free operator and the assembled one).  Around them: the P1 gradient and the
loads of P0 stresses on a :class:`cellshape.fields.mesh.GridMesh`; the tests' oracle is
``tests/oracle_fields.py``.  Units: um, min, kg.
"""
from __future__ import annotations

import numpy as np

from ...support.jit import kernel
from .transport import _grid_convect

__all__: list[str] = []


class _GridKernels:
    """The production step's element operators as compiled stencils on a tensor grid (GridMesh).

    On :class:`cellshape.fields.mesh.GridMesh` (rectangle (i, j) split into the lower-right
    triangle (v00, v10, v11) and the upper-left one (v00, v11, v01); vertex and element
    arrays reshape to (ny+1, nx+1) and (ny, nx, 2)) the P1 gradient of a triangle is a
    difference along one grid line divided by that line's spacing, so

    * ``grad``: L = B v (the sparse gradient operator) is four differences of v;
    * ``convect``: the edge fluxes q_f = |f| n_f . (v_a + v_b)/2 and the upwind jumps are
      taken per edge family (the rectangle diagonals, the vertical and the horizontal grid
      edges), in one compiled pass per sub-step (:func:`_grid_convect`);
    * ``known_load``: the lagged step's known strain parts and the load B^T (|e| S) of
      their stress, scattered per rectangle (:func:`_grid_known_load`); ``strain_load``
      the same with a zero gradient, the implicit step's known load;
    * ``stress_load``: K(eps) x without the mass term (:func:`_grid_eps_load`).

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
        self._zero_grad = np.zeros((4, 2 * self.nx * self.ny))  # strain_load's L (stays 0)
        self._strain = np.empty((3, 2 * self.nx * self.ny))     # strain_load's unused Y

    def known_load(self, ec: np.ndarray, Lc: np.ndarray, dt: float, c2mu: float, clam: float,
                   load: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Y, b) of the lagged step: Y = eps* + dt X per element and
        ``b = load[free] - (int c C : Y : grad w)[free]`` (:func:`_grid_known_load`)."""
        Y = np.empty_like(ec)
        b = np.empty(free.size)
        _grid_known_load(ec, Lc, dt, c2mu, clam, self.nx, self.ny, self.dhx, self.dhy, load,
                         free, self._scratch, Y, self._stress, b)
        return Y, b

    def strain_load(self, ec: np.ndarray, c2mu: float, clam: float, load: np.ndarray,
                    free: np.ndarray) -> np.ndarray:
        """``b = load[free] - (int c C : eps : grad w)[free]``: the implicit step's known
        load, :func:`_grid_known_load` with a zero lagged gradient and dt = 0 (so its Y is
        eps, unused)."""
        b = np.empty(free.size)
        _grid_known_load(ec, self._zero_grad, 0.0, c2mu, clam, self.nx, self.ny, self.dhx,
                         self.dhy, load, free, self._scratch, self._strain, self._stress, b)
        return b

    def eps_load(self, x: np.ndarray, free: np.ndarray, ec: np.ndarray, k2mu: float,
                 klam: float) -> np.ndarray:
        """``(B^T (|e| S_eps(B x)))[free]`` for x on the free DOFs: the eps-dependent part
        of the implicit operator (:func:`_grid_eps_load`)."""
        return self.stress_load(x, free, ec, k2mu, klam, 0.0, 0.0)

    def stress_load(self, x: np.ndarray, free: np.ndarray, ec: np.ndarray, k2mu: float,
                    klam: float, a0: float, b0: float) -> np.ndarray:
        """``(B^T (|e| S(B x)))[free]`` with ``S = S_eps + a0 sym(L) + b0 tr(L) I``
        (:func:`_grid_eps_load`): with the viscous and elastic constants a0, b0 the
        implicit operator K(eps) x without its mass term, in one pass."""
        out = np.empty(free.size)
        _grid_eps_load(x, free, ec, k2mu, klam, a0, b0, self.nx, self.ny, self.inv_hx,
                       self.inv_hy, self.dhx, self.dhy, self._vscratch, self._scratch, out)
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
    """L[2k + d, e] = d v_k / d x_d on every grid triangle e (see :class:`_GridKernels`).

    The rows of L as 1-D views and the eight values of a rectangle read once: 7.6 us on
    the SNB10 mesh against 18.4 us for the loop over k with 2-D indexing (timeit);
    the same differences and products.
    """
    row = nx + 1
    L0, L1, L2, L3 = L[0], L[1], L[2], L[3]
    for j in range(ny):
        ihy = inv_hy[j]
        for i in range(nx):
            ihx = inv_hx[i]
            a = i + row * j                    # v00; v10 = a + 1, v01 = a + row, v11 = a + row + 1
            lo = 2 * (i + nx * j)              # the lower half; the upper is lo + 1
            p00, p10, p01, p11 = 2 * a, 2 * (a + 1), 2 * (a + row), 2 * (a + row + 1)
            x00, x10, x01, x11 = v[p00], v[p10], v[p01], v[p11]
            y00, y10, y01, y11 = v[p00 + 1], v[p10 + 1], v[p01 + 1], v[p11 + 1]
            L0[lo] = (x10 - x00) * ihx
            L0[lo + 1] = (x11 - x01) * ihx
            L1[lo] = (x11 - x10) * ihy
            L1[lo + 1] = (x01 - x00) * ihy
            L2[lo] = (y10 - y00) * ihx
            L2[lo + 1] = (y11 - y01) * ihx
            L3[lo] = (y11 - y10) * ihy
            L3[lo + 1] = (y01 - y00) * ihy


@kernel(inline=True)
def _isotropic_at(x0, x1, x2, a, b):
    """(xx, xy, yy) of ``a X + b tr(X) I`` for a symmetric X of components (x0, x1, x2).

    The one formula of the isotropic linear maps of the stress (Eq 7.3): C : eps with
    (a, b) = (2 mu, lambda) (times c in the step), the viscous stress of sym(L) with
    (mu_1, mu_2), and the eps-independent stress of L^{n+1} with (a0, b0)."""
    tr = b * (x0 + x2)
    return a * x0 + tr, a * x1, a * x2 + tr


@kernel(inline=True)
def _strain_step_at(e0, e1, e2, P0, P1, P2, P3, S0, S1, S2, S3, dt):
    """(xx, xy, yy) of ``eps + dt [skw(P) eps - eps skw(P) - tr(eps) sym(P) + sym(S)]``.

    The one formula of the strain update of Eq 7.2 (convection excluded): eps (e0, e1,
    e2), the gradient P (00, 01, 10, 11) of the products with eps and the gradient S of
    the source, 1/min; dt min.  The implicit scheme takes P = S = L^{n+1} and multiplies
    by c = 1/(1 + alpha dt) (:func:`_implicit_strain`); the lagged scheme takes P = L^n,
    S = 0 before the solve (Y of :func:`_lagged_known`) and adds c dt sym(L^{n+1}) after
    it (:func:`_lagged_strain`).  With w = skw(P)_01 the commutator is
    ``[[2 w e01, w (e11 - e00)], [., -2 w e01]]``."""
    w = 0.5 * (P1 - P2)
    tre = e0 + e2
    return (e0 + dt * (2.0 * w * e1 - tre * P0 + S0),
            e1 + dt * (w * (e2 - e0) + 0.5 * (S1 + S2 - tre * (P1 + P2))),
            e2 + dt * (-2.0 * w * e1 - tre * P3 + S3))


@kernel
def _lagged_known(ec, Lc, dt, c2mu, clam, Y, S):
    """The lagged step's known parts per element: Y = eps* + dt X and S = c C : Y.

    X = skw(Lp) eps* - eps* skw(Lp) - tr(eps*) sym(Lp), components (xx, xy, yy), with
    Lp = L^n (components 00, 01, 10, 11) (:func:`_strain_step_at` with no source);
    C : Y = 2 mu Y + lam tr(Y) I (:func:`_isotropic_at`).
    """
    for k in range(ec.shape[1]):
        y0, y1, y2 = _strain_step_at(ec[0, k], ec[1, k], ec[2, k], Lc[0, k], Lc[1, k],
                                     Lc[2, k], Lc[3, k], 0.0, 0.0, 0.0, 0.0, dt)
        Y[0, k], Y[1, k], Y[2, k] = y0, y1, y2
        S[0, k], S[1, k], S[2, k] = _isotropic_at(y0, y1, y2, c2mu, clam)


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


@kernel(inline=True)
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


@kernel(inline=True)
def _eps_stress_at(L00, L01, L10, L11, e00, e01, e11, k2mu, klam):
    """(xx, xy, yy) of the eps-dependent stress c dt C : [skw(L) eps - eps skw(L) - tr(eps) sym(L)]
    of one element, linear in L; k2mu = c dt 2 mu, klam = c dt lambda (kg/(um min)).

    With w = skw(L)_01 the commutator is ``[[2 w e01, w (e11 - e00)], [., -2 w e01]]``
    (symmetric, traceless: C acts on it as 2 mu).  The one formula of this term: the
    matrix-free operator (:func:`_grid_eps_load`) and the assembled one (:func:`_eps_stress`)
    both call it."""
    w = 0.5 * (L01 - L10)
    tre = e00 + e11
    vol = klam * tre * (L00 + L11)
    diag = 2.0 * k2mu * w * e01
    return (diag - k2mu * tre * L00 - vol, k2mu * (w * (e11 - e00) - 0.5 * tre * (L01 + L10)),
            -diag - k2mu * tre * L11 - vol)


@kernel(inline=True)
def _stress_at(L00, L01, L10, L11, e00, e01, e11, k2mu, klam, a0, b0):
    """(xx, xy, yy) of ``S_eps(L) + a0 sym(L) + b0 tr(L) I`` of one element
    (:func:`_eps_stress_at` plus the eps-independent viscous and elastic part,
    :func:`_isotropic_at` of sym(L))."""
    xx, xy, yy = _eps_stress_at(L00, L01, L10, L11, e00, e01, e11, k2mu, klam)
    cxx, cxy, cyy = _isotropic_at(L00, 0.5 * (L01 + L10), L11, a0, b0)
    return xx + cxx, xy + cxy, yy + cyy


@kernel
def _grid_eps_load(x, free, ec, k2mu, klam, a0, b0, nx, ny, inv_hx, inv_hy, hxh, hyh, V, F,
                   out):
    """out = (B^T (|e| S(L)))[free] for L = B x, x on the free DOFs, with the stress
    ``S(L) = S_eps(L) + a0 sym(L) + b0 tr(L) I``: a0 = b0 = 0 is the eps-dependent part
    of the implicit operator, a0 = c dt 2 mu + mu_1 and b0 = c dt lambda + mu_2 the whole
    operator K(eps) without the mass term (``K0`` is the second part, assembled).

    V (2 nv) and F (2 nv) are scratch.  Per grid triangle the gradient of
    :func:`_grid_gradient`, the stress of :func:`_eps_stress_at` (symmetric) plus the
    constant part, and the scatter of :func:`_scatter_stress`.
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
            lxx, lxy, lyy = _stress_at(                      # lower (v00, v10, v11)
                (V[2 * b] - V[2 * a]) * ihx, (V[2 * c] - V[2 * b]) * ihy,
                (V[2 * b + 1] - V[2 * a + 1]) * ihx, (V[2 * c + 1] - V[2 * b + 1]) * ihy,
                ec[0, e], ec[1, e], ec[2, e], k2mu, klam, a0, b0)
            uxx, uxy, uyy = _stress_at(                      # upper (v00, v11, v01)
                (V[2 * c] - V[2 * d]) * ihx, (V[2 * d] - V[2 * a]) * ihy,
                (V[2 * c + 1] - V[2 * d + 1]) * ihx, (V[2 * d + 1] - V[2 * a + 1]) * ihy,
                ec[0, e + 1], ec[1, e + 1], ec[2, e + 1], k2mu, klam, a0, b0)
            _scatter_stress(F, a, row, hxh[i], hyh[j], lxx, lxy, lyy, uxx, uxy, uyy)
    for r in range(free.size):
        out[r] = F[free[r]]


@kernel
def _on_all_dofs(x, free, out):
    """out = x on the free DOFs, 0 on the others (``out[:] = 0; out[free] = x``): 4.7 us
    with np.empty against 9.4 us for np.zeros and the fancy-index assignment (timeit,
    SNB10 mesh)."""
    out[:] = 0.0
    for r in range(free.size):
        out[free[r]] = x[r]


@kernel
def _displace(u, v, dt):
    """u += dt v in place (flat arrays); returns (every v finite, some v != 0).

    Two branch-free loops that LLVM vectorises: 2.1 us on the SNB10 mesh against 7 us
    for one loop with the tests as branches (timeit); the same u and flags
    (a NaN is neither finite nor 0, an inf not finite).
    """
    for k in range(u.size):
        u[k] += dt * v[k]
    not_finite = 0
    nonzero = 0
    for k in range(v.size):
        a = abs(v[k])
        not_finite += not (a <= 1.7976931348623157e308)    # NaN or inf
        nonzero += not (a == 0.0)                            # NaN too
    return not_finite == 0, nonzero > 0


@kernel
def _lagged_strain(Y, Lc, c, cdt):
    """eps^{n+1} = c Y + c dt sym(L^{n+1}), in place in Y (components xx, xy, yy)."""
    for k in range(Y.shape[1]):
        Y[0, k] = Y[0, k] * c + cdt * Lc[0, k]
        Y[1, k] = Y[1, k] * c + (0.5 * cdt) * (Lc[1, k] + Lc[2, k])
        Y[2, k] = Y[2, k] * c + cdt * Lc[3, k]


@kernel
def _implicit_strain(ec, Lc, c, dt, out):
    """out = eps^{n+1} = c (eps* + dt [skw(L) eps* - eps* skw(L) - tr(eps*) sym(L) + sym(L)])
    of the implicit scheme (:func:`_strain_step_at` with P = S = L), L = L^{n+1}
    (components 00, 01, 10, 11), eps* = ec and out (xx, xy, yy)."""
    for k in range(ec.shape[1]):
        L0, L1, L2, L3 = Lc[0, k], Lc[1, k], Lc[2, k], Lc[3, k]
        y0, y1, y2 = _strain_step_at(ec[0, k], ec[1, k], ec[2, k], L0, L1, L2, L3,
                                     L0, L1, L2, L3, dt)
        out[0, k] = c * y0
        out[1, k] = c * y1
        out[2, k] = c * y2


@kernel
def _symmetric_stress(X, a, b, out):
    """out (4, ne; 00, 01, 10, 11) = ``a X + b tr(X) I`` per element (:func:`_isotropic_at`)
    for X (3, ne; xx, xy, yy) symmetric components, or, when X has 4 rows, for the
    symmetric part of the gradient X (00, 01, 10, 11)."""
    full = X.shape[0] == 4
    for e in range(X.shape[1]):
        if full:
            xx, xy, yy = _isotropic_at(X[0, e], 0.5 * (X[1, e] + X[2, e]), X[3, e], a, b)
        else:
            xx, xy, yy = _isotropic_at(X[0, e], X[1, e], X[2, e], a, b)
        out[0, e] = xx
        out[1, e] = xy
        out[2, e] = xy
        out[3, e] = yy


def symmetric_stress(X: np.ndarray, a: float, b: float) -> np.ndarray:
    """``a X + b tr(X) I`` as (4, ne) components: of symmetric components X (3, ne), or
    of sym(L) for a gradient X (4, ne) (:func:`_symmetric_stress`)."""
    out = np.empty((4, X.shape[1]))
    _symmetric_stress(np.ascontiguousarray(X, dtype=float), float(a), float(b), out)
    return out


@kernel
def _eps_stress(Lc, ec, k2mu, klam, out):
    """out (4, ne) = the eps-dependent part of sigma^{n+1}(L) per element,
    ``c dt C : [skw(L) eps - eps skw(L) - tr(eps) sym(L)]`` (:func:`_eps_stress_at`), for
    gradients Lc (4, ne; 00, 01, 10, 11) and strains ec (3, ne; xx, xy, yy)."""
    for e in range(ec.shape[1]):
        xx, xy, yy = _eps_stress_at(Lc[0, e], Lc[1, e], Lc[2, e], Lc[3, e],
                                    ec[0, e], ec[1, e], ec[2, e], k2mu, klam)
        out[0, e] = xx
        out[1, e] = xy
        out[2, e] = xy
        out[3, e] = yy
