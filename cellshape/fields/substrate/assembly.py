"""Assembly of the substrate operator (Eq 7.3 tested with P1): gradients, element
matrices, the fixed CSR pattern over the free DOFs, the mass matrix, the factorisation.

``L = B v`` with the sparse P1 gradient operator B (4 ne x 2 nv); the element matrices of
a linear stress map ``|e| sigma(L(phi_ak)) : grad phi_bi``; K0 (the eps-independent part:
viscosity, ``c dt C : sym(L)``, ``rho/dt M``) assembled once, K(eps) = K0 + the
eps-dependent part for the preconditioner.  Units: um, min, kg.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..cholesky import BlockLDL
from .kernels import _eps_stress

__all__ = ["p1_gradients"]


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



class _Assembly:
    """The assembly methods of :class:`cellshape.fields.substrate.Substrate` (its operators)."""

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

    def _elastic_flat(self, ec: np.ndarray) -> np.ndarray:
        """C : eps = 2 mu eps + lambda tr(eps) I, as (4, ne) components from (3, ne)."""
        tr = self._lam * (ec[0] + ec[2])
        m2 = 2.0 * self._mu
        return np.stack([m2 * ec[0] + tr, m2 * ec[1], m2 * ec[1], m2 * ec[2] + tr])

    def _const_stress_flat(self, Lc: np.ndarray) -> np.ndarray:
        """eps-independent part of sigma^{n+1}(L): (c dt 2 mu + mu_1) sym L + (c dt lam + mu_2) tr L I."""
        a = self._a0
        b = self._b0 * (Lc[0] + Lc[3])
        off = 0.5 * a * (Lc[1] + Lc[2])
        return np.stack([a * Lc[0] + b, off, off, a * Lc[3] + b])

    def _eps_stress_flat(self, Lc: np.ndarray, ec: np.ndarray) -> np.ndarray:
        """eps-dependent part of sigma^{n+1}(L): c dt C : [skw(L) eps - eps skw(L) - tr(eps) sym(L)].

        Lc (4, ne), ec (3, ne) -> (4, ne); the formula is :func:`kernels._eps_stress_at`.
        """
        out = np.empty((4, ec.shape[1]))
        _eps_stress(np.ascontiguousarray(Lc), np.ascontiguousarray(ec), self._k2mu,
                    self._klam, out)
        return out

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
    def _mass_matrix(self) -> sp.csr_matrix:
        """Consistent P1 vector mass matrix (all DOFs), um^2."""
        import skfem
        from skfem.helpers import dot

        basis = skfem.Basis(self.mesh.skfem, skfem.ElementVector(skfem.ElementTriP1()), intorder=2)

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
        if self._mass_free is not None:
            K0 = (K0 + self._mass_free).tocsr()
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
        K = self._assemble(self._e if eps is None else _components(eps))
        natural = np.argsort(self._free_idx)  # internal (fill-reducing) -> increasing DOF order
        return K[natural][:, natural].tocsr()

    def _assemble(self, ec: np.ndarray) -> sp.csr_matrix:
        """K0 + the eps-dependent part for strain components ec (3, ne), fixed CSR pattern."""
        Ke = self._element_matrices(lambda Lc: self._eps_stress_flat(Lc, ec))
        return (self._K0 + self._csr(self._scatter(Ke))).tocsr()

    def _factorise(self, ec: np.ndarray) -> None:
        """Factorise K(eps), the preconditioner of the solves that follow.

        The free DOFs are already in a fill-reducing order, a vertex's two together
        (:func:`_fill_reducing_order`), which both factorisations keep.  Lagged scheme,
        and the implicit scheme at zero strain (where K(0) = K0): K0, symmetric positive
        definite, as L D L^T in the 2x2 blocks of the vertices
        (:class:`cellshape.fields.cholesky.BlockLDL`; :meth:`_k0_factor`, factorised once).
        Implicit scheme at a nonzero strain: K(eps), not symmetric, by sparse LU."""
        if self.scheme == "lagged" or not ec.any():
            self._factor = self._k0_factor()
        else:
            self._factor = spla.splu(self._assemble(ec).tocsc(), permc_spec="NATURAL")
        self.stats.refactorisations += 1

    def _k0_factor(self) -> BlockLDL:
        """The L D L^T factor of K0 (built on first use, then shared with `fresh` copies)."""
        f = self.__dict__.get("_factor0")
        if f is None:
            f = self._factor0 = BlockLDL(self._K0, ordered=True)
        return f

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

