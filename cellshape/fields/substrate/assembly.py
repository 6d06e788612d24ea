"""Assembly of the substrate operator (Eq 7.3 tested with P1): gradients, element
matrices, the fixed CSR pattern over the free DOFs, the mass matrix, the factorisation.

``L = B v`` with the sparse P1 gradient operator B (4 ne x 2 nv); the element matrices of
a linear stress map ``|e| sigma(L(phi_ak)) : grad phi_bi``; K0 (the eps-independent part:
viscosity, ``c dt C : sym(L)``, ``rho/dt M``) assembled once, K(eps) = K0 + the
eps-dependent part for the preconditioner; held by :class:`Operators`, the part of the
production solver (:class:`cellshape.fields.substrate.GridSubstrateSolver`) that a step
never changes.  Units: um, min, kg.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..cholesky import BlockLDL
from .kernels import _eps_stress, symmetric_stress

__all__ = ["Operators", "p1_gradients"]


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


def _components(eps) -> np.ndarray:
    """Symmetric (ne, 2, 2) -> components (3, ne) (xx, xy, yy)."""
    e = np.asarray(eps, dtype=float)
    return np.stack([e[:, 0, 0], 0.5 * (e[:, 0, 1] + e[:, 1, 0]), e[:, 1, 1]])



def _to_tensor(ec: np.ndarray) -> np.ndarray:
    """(3, ne) components (xx, xy, yy) -> symmetric (ne, 2, 2)."""
    out = np.empty((ec.shape[1], 2, 2))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = ec[0], ec[1], ec[1], ec[2]
    return out


def _gradient_tensor(Lc: np.ndarray) -> np.ndarray:
    """(4, ne) components (00, 01, 10, 11) -> (ne, 2, 2)."""
    return Lc.reshape(2, 2, -1).transpose(2, 0, 1).copy()



class Operators:
    """The substrate's operators on a mesh: the coefficients of the step, the P1
    gradients, the free DOFs in a fill-reducing order, B, the mass matrix, the fixed CSR
    pattern over the free DOFs and K0.  Built once; a step never changes them.

    Coefficients (c = 1/(1 + alpha dt)): ``c``, ``k2mu`` = c dt 2 mu, ``klam`` = c dt
    lambda, ``c2mu`` = c 2 mu, ``clam`` = c lambda, and ``a0`` = k2mu + mu_1, ``b0`` =
    klam + mu_2: the eps-independent stress of L^{n+1} is a0 sym(L) + b0 tr(L) I.
    """

    def __init__(self, mesh, params, dt: float) -> None:
        self.mesh = mesh
        p, t = np.asarray(mesh.p, float), np.asarray(mesh.t)
        bnd = np.asarray(mesh.boundary_vertices)
        self.t = t
        self.n_vertices = nv = p.shape[1]
        self.n_elements = t.shape[1]
        self.n_dofs = 2 * nv
        self.G, self.area = p1_gradients(p, t)

        lam, mu = params.lame
        self.lam, self.mu = lam, mu
        self.c = 1.0 / (1.0 + params.alpha * dt)
        self.k2mu = self.c * dt * 2.0 * mu  # c dt 2 mu
        self.klam = self.c * dt * lam  # c dt lambda
        self.c2mu = self.c * 2.0 * mu  # c 2 mu
        self.clam = self.c * lam  # c lambda
        self.a0 = self.k2mu + params.mu_1  # the eps-independent stress of L^{n+1}:
        self.b0 = self.klam + params.mu_2  # a0 sym(L) + b0 tr(L) I

        free = np.ones(self.n_dofs, dtype=bool)
        free[2 * bnd] = False
        free[2 * bnd + 1] = False
        # the free DOFs, numbered in a fill-reducing order: every free-DOF vector and
        # matrix (K0, the LU, B restricted to the free columns) uses this order
        self.free_idx = _fill_reducing_order(t, np.flatnonzero(free), nv)
        self.nf = self.free_idx.size

        self._setup_gradient_operator()
        self.rho = params.rho
        self.mass = self._mass_matrix() if params.rho > 0 else None
        self.mass_free = None if self.mass is None else \
            ((params.rho / dt) * self.mass[self.free_idx][:, self.free_idx]).tocsr()
        self._setup_pattern()

    def _setup_gradient_operator(self) -> None:
        """Sparse B (4 ne, 2 nv): (B @ v.ravel()).reshape(4, ne) = (L00, L01, L10, L11).

        Row ``(2 i + j) ne + e`` is d v_i / d x_j on element e.  ``B.T @ (area S).ravel()``
        is the load ``int S : grad w`` of a P0 tensor field S in the same component order.
        """
        ne, t, G = self.n_elements, self.t, self.G
        rows, cols, vals = [], [], []
        for i in range(2):  # the 4 tensor components, not elements
            for j in range(2):
                rows.append(np.repeat((2 * i + j) * ne + np.arange(ne), 3))
                cols.append((2 * t.T + i).ravel())
                vals.append(G[:, :, j].ravel())
        B = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(4 * ne, self.n_dofs))
        self.B = B
        self._BT = B.T.tocsr()

    def const_stress_flat(self, Lc: np.ndarray) -> np.ndarray:
        """eps-independent part of sigma^{n+1}(L): (c dt 2 mu + mu_1) sym L + (c dt lam + mu_2) tr L I
        (:func:`kernels.symmetric_stress`), (4, ne) from Lc (4, ne)."""
        return symmetric_stress(Lc, self.a0, self.b0)

    def eps_stress_flat(self, Lc: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """eps-dependent part of sigma^{n+1}(L): c dt C : [skw(L) eps - eps skw(L) - tr(eps) sym(L)].

        Lc (4, ne), ec (3, ne) -> (4, ne); the formula is :func:`kernels._eps_stress_at`.
        """
        out = np.empty((4, ec.shape[1]))
        _eps_stress(np.ascontiguousarray(Lc), np.ascontiguousarray(ec), self.k2mu,
                    self.klam, out)
        return out

    def load_of_stress(self, S: np.ndarray) -> np.ndarray:
        """int S : grad w for every P1 test function (flattened, all DOFs); S (4, ne)."""
        return self._BT @ (S * self.area).ravel()

    def element_matrices(self, stress_flat) -> np.ndarray:
        """(ne, 6, 6) element matrices ``|e| sigma(L(phi_ak)) : grad phi_bi`` of a linear stress map.

        Rows (b, i), columns (a, k) in local order, DOF ``2 t[b] + i``.
        """
        ne, G = self.n_elements, self.G
        Ke = np.empty((ne, 3, 2, 3, 2))
        for a in range(3):  # the 6 local unit DOFs, not elements
            for k in range(2):
                Lc = np.zeros((4, ne))
                Lc[2 * k] = G[:, a, 0]  # L_{k q} = G[a, q]
                Lc[2 * k + 1] = G[:, a, 1]
                S = stress_flat(Lc) * self.area  # (4, ne) = S_ij
                Ke[:, :, 0, a, k] = S[0][:, None] * G[:, :, 0] + S[1][:, None] * G[:, :, 1]
                Ke[:, :, 1, a, k] = S[2][:, None] * G[:, :, 0] + S[3][:, None] * G[:, :, 1]
        return Ke.reshape(ne, 6, 6)

    def _mass_matrix(self) -> sp.csr_matrix:
        """Consistent P1 vector mass matrix (all DOFs), um^2."""
        import skfem
        from skfem.helpers import dot

        basis = skfem.Basis(self.mesh.skfem, skfem.ElementVector(skfem.ElementTriP1()), intorder=2)

        @skfem.BilinearForm
        def vmass(u, w, _):
            return dot(u, w)

        return vmass.assemble(basis).tocsr()

    def _setup_pattern(self) -> None:
        """Fixed CSR pattern over the free DOFs, COO->CSR map, K0."""
        edofs = (2 * self.t.T[:, :, None] + np.arange(2)).reshape(-1, 6)
        renum = -np.ones(self.n_dofs, dtype=np.int64)
        renum[self.free_idx] = np.arange(self.nf)
        rows = renum[np.repeat(edofs, 6, axis=1).ravel()]
        cols = renum[np.tile(edofs, (1, 6)).ravel()]
        keep = (rows >= 0) & (cols >= 0)
        nf = self.nf
        ukey, inv = np.unique(rows[keep] * nf + cols[keep], return_inverse=True)
        self._pat_indices = (ukey % nf).astype(np.int32)
        self._pat_indptr = np.searchsorted(ukey // nf, np.arange(nf + 1)).astype(np.int32)
        self._pat_keep = keep
        self._pat_inv = inv.ravel()
        self._pat_nnz = ukey.size
        K0 = self._csr(self._scatter(self.element_matrices(self.const_stress_flat)))
        if self.mass_free is not None:
            K0 = (K0 + self.mass_free).tocsr()
        K0.sort_indices()
        self.K0 = K0

    def _scatter(self, Ke: np.ndarray) -> np.ndarray:
        """CSR data (fixed pattern over the free DOFs) of element matrices Ke (ne, 6, 6)."""
        return np.bincount(self._pat_inv, weights=Ke.reshape(-1)[self._pat_keep],
                           minlength=self._pat_nnz)

    def _csr(self, data: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((data, self._pat_indices, self._pat_indptr), shape=(self.nf, self.nf))

    def operator(self, ec: np.ndarray) -> sp.csr_matrix:
        """The full system matrix K(eps) over the free DOFs for strain components ec
        (3, ne), rows and columns the free DOFs in increasing order (the solver works in
        the fill-reducing order of them internally)."""
        K = self.assemble(ec)
        natural = np.argsort(self.free_idx)  # internal (fill-reducing) -> increasing DOF order
        return K[natural][:, natural].tocsr()

    def assemble(self, ec: np.ndarray) -> sp.csr_matrix:
        """K0 + the eps-dependent part for strain components ec (3, ne), fixed CSR pattern
        (vectorised numpy)."""
        Ke = self.element_matrices(lambda Lc: self.eps_stress_flat(Lc, ec))
        return (self.K0 + self._csr(self._scatter(Ke))).tocsr()

    def k0_factor(self) -> BlockLDL:
        """The L D L^T factor of K0 (built on first use, then shared with `fresh` copies
        of the solver, which share this object)."""
        f = self.__dict__.get("_factor0")
        if f is None:
            f = self._factor0 = BlockLDL(self.K0, ordered=True)
        return f

    def __getstate__(self) -> dict:
        """Picklable state: K0's factor is dropped and rebuilt on first use."""
        state = self.__dict__.copy()
        state.pop("_factor0", None)
        return state

    def inertia_load(self, v: np.ndarray) -> np.ndarray:
        """int [(v . grad) v + v div v] . w, one-point quadrature (centroid), flattened."""
        Lc = (self.B @ v.reshape(-1)).reshape(4, -1)
        vc = v[self.t].mean(axis=0)  # (ne, 2) centroid values
        div = Lc[0] + Lc[3]
        a0 = Lc[0] * vc[:, 0] + Lc[1] * vc[:, 1] + vc[:, 0] * div
        a1 = Lc[2] * vc[:, 0] + Lc[3] * vc[:, 1] + vc[:, 1] * div
        wgt = self.area / 3.0
        out = np.zeros((self.n_vertices, 2))
        for c, a in enumerate((a0, a1)):  # 2 components
            out[:, c] = np.bincount(self.t.ravel(), weights=np.tile(a * wgt, 3),
                                    minlength=self.n_vertices)
        return out.ravel()


def _elastic_flat(ec: np.ndarray, lam: float, mu: float) -> np.ndarray:
    """C : eps = 2 mu eps + lambda tr(eps) I, as (4, ne) components from (3, ne)
    (:func:`kernels.symmetric_stress`)."""
    return symmetric_stress(ec, 2.0 * mu, lam)
