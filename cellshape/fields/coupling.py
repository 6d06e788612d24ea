"""Points <-> finite-element fields on a :class:`~cellshape.fields.mesh.GridMesh`.

Cells are clouds of points (boundary nodes, segment midpoints); the fields are P1
(continuous piecewise-linear) nodal vectors.  This module carries information between
them, fully vectorised:

- :func:`locate` finds each point's triangle and barycentric weights in O(n log m) using
  the grid's known layout (two ``np.searchsorted`` calls);
- :func:`interpolate` samples a nodal field at located points (P1 interpolation);
- :func:`point_load` is the Dirac delta tested against the P1 basis (thesis Eq 7.4:
  point forces at segment midpoints enter the load vector as ``sum_j F_j phi_i(x_j)``);
- :func:`gaussian_load` is the smoothed alternative of thesis Part II (Chapter 5), each
  delta replaced by the Gaussian ``delta_eps(x) = exp(-|x|^2 / (2 eps^2)) / (2 pi eps^2)``;
- :class:`GradientRecovery` gives a continuous nodal gradient of a P1 field (needed for
  the chemotactic drive ``grad c`` at cell nodes, docs/model.md section 5); ``at`` evaluates
  it at a few located points without recovering it on the whole mesh.

Lengths in um; forces in whatever unit the caller uses (kg um / min^2 for the substrate).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from cellshape.fields.mesh import GridMesh

from ..support.jit import kernel

__all__ = [
    "Located",
    "locate",
    "interpolate",
    "interpolation_matrix",
    "point_load",
    "gaussian_load",
    "GradientRecovery",
]


@dataclass(frozen=True, eq=False)
class Located:
    """Points located in a :class:`GridMesh`.

    Attributes
    ----------
    elements : (n,) int
        Triangle index of each point.
    bary : (n, 3) float
        Barycentric weights of each point with respect to the vertices
        ``mesh.t[:, elements]`` (in that order); each row lies in [0, 1] and sums to 1.
    """

    elements: np.ndarray
    bary: np.ndarray

    def __len__(self) -> int:
        return int(self.elements.size)

    def vertices(self, mesh: GridMesh) -> np.ndarray:
        """Vertex indices of each point's triangle, shape (n, 3)."""
        return mesh.t[:, self.elements].T

    def __getitem__(self, rows) -> "Located":
        """The located points ``rows`` (a slice or an index array), as a new Located."""
        return Located(self.elements[rows], self.bary[rows])


def _points(points, name: str = "points", check_finite: bool = True) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim == 1 and pts.size == 2:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2), got {pts.shape}")
    if check_finite and not np.all(np.isfinite(pts)):
        _not_finite(pts, name)
    return pts


def _not_finite(pts: np.ndarray, name: str):
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    raise ValueError(f"{name} contain NaN or infinite coordinates at rows {bad[:10].tolist()}")


@kernel
def _locate(px, py, xs, ys, elements, bary):
    """Rectangle by binary search on each grid line array (the last line <= the clamped
    coordinate, clipped to the last rectangle), local coordinates (r, s) in [0, 1]^2,
    the half (upper if s > r) and the barycentric weights; see :func:`locate`.  Returns
    the number of points with a NaN or infinite coordinate (their rows are meaningless)."""
    nx, ny = xs.size - 1, ys.size - 1
    bad = 0
    for k in range(px.size):
        if not (math.isfinite(px[k]) and math.isfinite(py[k])):
            bad += 1
            elements[k] = 0
            bary[k, 0], bary[k, 1], bary[k, 2] = 1.0, 0.0, 0.0
            continue
        x = min(max(px[k], xs[0]), xs[nx])
        y = min(max(py[k], ys[0]), ys[ny])
        i = np.searchsorted(xs, x, side="right") - 1
        i = min(max(i, 0), nx - 1)
        j = np.searchsorted(ys, y, side="right") - 1
        j = min(max(j, 0), ny - 1)
        r = min(max((x - xs[i]) / (xs[i + 1] - xs[i]), 0.0), 1.0)
        s = min(max((y - ys[j]) / (ys[j + 1] - ys[j]), 0.0), 1.0)
        upper = s > r
        elements[k] = 2 * (i + nx * j) + (1 if upper else 0)
        bary[k, 0] = 1.0 - max(r, s)             # 1 - s (upper), 1 - r (lower)
        bary[k, 1] = r if upper else r - s
        bary[k, 2] = s - r if upper else s
    return bad


def locate(mesh: GridMesh, points) -> Located:
    """Triangle and barycentric weights of each point (n, 2) (um).

    Points outside the domain (at any distance) are first clamped to the nearest point
    of the outer rectangle (coordinate-wise clipping), so every point gets a valid
    element; a point on an edge or vertex gets one of the adjacent triangles, with
    weights in [0, 1] (a zero weight for the vertex opposite the edge).  NaN or
    infinite coordinates raise ``ValueError``.

    The grid layout (see :mod:`cellshape.fields.mesh`) makes this exact: the rectangle (i, j)
    comes from a binary search on the grid lines, the half from comparing the local
    coordinates (r, s) in [0, 1]^2 (upper-left half if s > r), and the weights are
    ``(1 - r, r - s, s)`` for the lower half ``(v00, v10, v11)`` and ``(1 - s, r, s - r)``
    for the upper half ``(v00, v11, v01)``.  One compiled pass over the points
    (:func:`_locate`); one call for all the points of a step (cell nodes, force points,
    centres, markers) saves the per-call cost.
    """
    pts = _points(points, check_finite=False)     # checked in the same pass
    n = pts.shape[0]
    elements = np.empty(n, dtype=np.int64)
    bary = np.empty((n, 3))
    if _locate(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), mesh.xs,
               mesh.ys, elements, bary):
        _not_finite(pts, "points")
    return Located(elements, bary)


@kernel
def _interpolate(f, t, elements, bary, out):
    """out[n, k] = sum_a bary[n, a] f[t[a, elements[n]], k] (f and out 2-D)."""
    for n in range(elements.size):
        e = elements[n]
        for k in range(f.shape[1]):
            out[n, k] = (bary[n, 0] * f[t[0, e], k] + bary[n, 1] * f[t[1, e], k]
                         + bary[n, 2] * f[t[2, e], k])


def interpolate(mesh: GridMesh, nodal, located: Located) -> np.ndarray:
    """P1 interpolation of a nodal field at located points.

    ``nodal`` has shape (nv,) or (nv, k); returns (n,) or (n, k).
    """
    f = np.asarray(nodal, dtype=float)
    if f.shape[0] != mesh.n_vertices:
        raise ValueError(f"nodal field has {f.shape[0]} rows, mesh has {mesh.n_vertices} vertices")
    f2 = np.ascontiguousarray(f.reshape(f.shape[0], -1))
    out = np.empty((len(located), f2.shape[1]))
    _interpolate(f2, mesh.t, located.elements, located.bary, out)
    return out.reshape((len(located),) + f.shape[1:])


def interpolation_matrix(mesh: GridMesh, located: Located) -> sp.csr_matrix:
    """Sparse (n, nv) matrix P with ``P @ f == interpolate(mesh, f, located)``.

    ``P.T @ F`` is the point load of :func:`point_load`.
    """
    n = len(located)
    rows = np.repeat(np.arange(n), 3)
    cols = mesh.t[:, located.elements].T.ravel()
    return sp.csr_matrix((located.bary.ravel(), (rows, cols)), shape=(n, mesh.n_vertices))


def point_load(mesh: GridMesh, located: Located, forces) -> np.ndarray:
    """Load vector of point forces: ``b_i = sum_j F_j phi_i(x_j)`` (Dirac delta vs P1 basis).

    ``forces`` has shape (n,) (scalar sources) or (n, 2) (force vectors); the result has
    shape (nv,) or (nv, 2).  For vectors, ``result.ravel()`` is interleaved
    ``[x0, y0, x1, y1, ...]``, the DOF order of skfem's ``ElementVector(ElementTriP1())``.
    Since the P1 basis is a partition of unity, the resultant ``sum_i b_i`` equals
    ``sum_j F_j`` exactly.
    """
    F = np.asarray(forces, dtype=float)
    n = len(located)
    if F.shape[0] != n or F.ndim not in (1, 2):
        raise ValueError(f"forces must have shape ({n},) or ({n}, k), got {F.shape}")
    F2 = np.ascontiguousarray(F.reshape(n, F.shape[1] if F.ndim == 2 else 1))
    out = np.zeros((mesh.n_vertices, F2.shape[1]))
    _point_load(F2, mesh.t, located.elements, located.bary, out)
    return out.reshape((mesh.n_vertices,) + F.shape[1:])


@kernel
def _point_load(F, t, elements, bary, out):
    """out[t[a, elements[n]], k] += bary[n, a] F[n, k] (the transpose of _interpolate)."""
    for n in range(elements.size):
        e = elements[n]
        for a in range(3):
            w = bary[n, a]
            v = t[a, e]
            for k in range(F.shape[1]):
                out[v, k] += w * F[n, k]


# --------------------------------------------------------------- smoothed load
@lru_cache(maxsize=16)
def _reference_rule(m: int, order: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Composite quadrature on the reference triangle (0,0),(1,0),(0,1).

    The reference triangle is refined uniformly into m^2 sub-triangles, each with the
    degree-``order`` rule of skfem.  Returns points (2, q) and weights (q,) summing to 1/2.
    """
    from skfem.quadrature import get_quadrature
    from skfem.refdom import RefTri

    X, W = get_quadrature(RefTri, order)
    subs = []
    for a in range(m):
        for b in range(m - a):
            subs.append((np.array([a, b]), 1.0))  # upright: (a,b),(a+1,b),(a,b+1)
            if a + b < m - 1:
                subs.append((np.array([a + 1, b + 1]), -1.0))  # inverted
    pts, wts = [], []
    for corner, sign in subs:
        pts.append((corner[:, None] + sign * X) / m)
        wts.append(W / m**2)
    X, W = np.hstack(pts), np.concatenate(wts)
    X.setflags(write=False)
    W.setflags(write=False)
    return X, W


def gaussian_load(mesh: GridMesh, points, forces, width: float, cutoff: float = 4.0,
                  order: int = 4) -> np.ndarray:
    """Smoothed load vector ``b_i = sum_j F_j int delta_eps(x - x_j) phi_i(x) dx`` (Part II).

    Thesis Chapter 5 replaces each Dirac delta by the 2-D Gaussian
    ``delta_eps(x) = exp(-|x|^2 / (2 eps^2)) / (2 pi eps^2)`` of width ``eps = width`` (um),
    which integrates to 1 over R^2.  The integral is restricted to the grid rectangles
    meeting the square of half-side ``cutoff * width`` around each point (mass lost
    ~1e-4 for cutoff 4) and to the domain (no renormalisation: a point near the outer
    boundary loses the part of its Gaussian outside the domain, as in the thesis).
    Each triangle is integrated with a composite rule of degree ``order`` on
    ``m^2`` sub-triangles, ``m = ceil(h / width)`` for the largest spacing h met, so the
    Gaussian is resolved even on coarse elements (quadrature error ~1e-8 relative with
    the default degree 4, far below the cut-off's 1e-4).

    ``points`` (n, 2) (um); ``forces`` (n,) or (n, 2); returns (nv,) or (nv, 2) like
    :func:`point_load`.  Points are not clamped here: a point outside contributes only
    the part of its Gaussian inside the domain.
    """
    pts = _points(points)
    F = np.asarray(forces, dtype=float)
    if F.shape[0] != pts.shape[0] or F.ndim not in (1, 2):
        raise ValueError(f"forces must have shape ({pts.shape[0]},) or (n, k), got {F.shape}")
    if not width > 0:
        raise ValueError(f"gaussian_load width must be positive, got {width}")
    F2 = F[:, None] if F.ndim == 1 else F
    nv = mesh.n_vertices
    out = np.zeros((nv, F2.shape[1]))
    if pts.shape[0] == 0:
        return out[:, 0] if F.ndim == 1 else out

    reach = cutoff * width
    nx, ny = mesh.nx, mesh.ny
    i0 = np.clip(np.searchsorted(mesh.xs, pts[:, 0] - reach, side="right") - 1, 0, nx - 1)
    i1 = np.clip(np.searchsorted(mesh.xs, pts[:, 0] + reach, side="left"), 1, nx) - 1
    j0 = np.clip(np.searchsorted(mesh.ys, pts[:, 1] - reach, side="right") - 1, 0, ny - 1)
    j1 = np.clip(np.searchsorted(mesh.ys, pts[:, 1] + reach, side="left"), 1, ny) - 1
    ni = np.maximum(i1 - i0 + 1, 0)
    nj = np.maximum(j1 - j0 + 1, 0)
    # points whose cutoff square misses the domain entirely contribute nothing
    miss = ((pts[:, 0] + reach < mesh.xs[0]) | (pts[:, 0] - reach > mesh.xs[-1])
            | (pts[:, 1] + reach < mesh.ys[0]) | (pts[:, 1] - reach > mesh.ys[-1]))
    count = np.where(miss, 0, ni * nj)
    total = int(count.sum())
    if total == 0:
        return out[:, 0] if F.ndim == 1 else out

    # flat list of (point, rectangle) pairs
    owner = np.repeat(np.arange(pts.shape[0]), count)
    local = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    ri = i0[owner] + local % ni[owner]
    rj = j0[owner] + local // ni[owner]
    hx = mesh.xs[ri + 1] - mesh.xs[ri]
    hy = mesh.ys[rj + 1] - mesh.ys[rj]
    m = max(1, math.ceil(max(hx.max(), hy.max()) / width - 1e-9))
    Xr, Wr = _reference_rule(m, order)  # reference triangle rule, (2, q), (q,)

    nx1 = nx + 1
    v00 = ri + nx1 * rj
    corners = {  # local coordinates (r, s) of the triangle vertices in the rectangle
        0: (np.array([[0.0, 1.0, 1.0], [0.0, 0.0, 1.0]]), np.stack([v00, v00 + 1, v00 + nx1 + 1])),
        1: (np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1.0]]), np.stack([v00, v00 + nx1 + 1, v00 + nx1])),
    }
    lam = np.vstack([1.0 - Xr[0] - Xr[1], Xr[0], Xr[1]])  # (3, q) barycentric of the rule
    for half in (0, 1):
        rs, verts = corners[half]
        qr = rs @ lam  # (2, q) local rectangle coordinates of quadrature points
        qx = mesh.xs[ri][:, None] + hx[:, None] * qr[0][None, :]  # (pairs, q)
        qy = mesh.ys[rj][:, None] + hy[:, None] * qr[1][None, :]
        dx = qx - pts[owner, 0][:, None]
        dy = qy - pts[owner, 1][:, None]
        g = np.exp(-(dx * dx + dy * dy) / (2.0 * width**2)) / (2.0 * math.pi * width**2)
        jac = (hx * hy)[:, None]  # |det| of the affine map from the reference triangle
        integ = (g * Wr[None, :] * jac) @ lam.T  # (pairs, 3) = int delta_eps phi_k
        flat_v = verts.T.ravel()
        for c in range(F2.shape[1]):
            out[:, c] += np.bincount(flat_v, weights=(integ * F2[owner, c][:, None]).ravel(),
                                     minlength=nv)
    return out[:, 0] if F.ndim == 1 else out


# --------------------------------------------------------- gradient recovery
@kernel
def _recovered_at(f, cols, vals, t, elements, bary, out):
    """out[n, k, d] = sum_a bary[n, a] g_d(f_k) at vertex t[a, elements[n]], with the
    recovered gradient g_d(f_k)(v) = sum_w vals[v, d, w] f[cols[v, d width + w], k]."""
    width = vals.shape[2]
    for n in range(elements.size):
        e = elements[n]
        for k in range(f.shape[1]):
            for d in range(2):
                acc = 0.0
                for a in range(3):
                    v = t[a, e]
                    g = 0.0
                    for w in range(width):
                        g += vals[v, d, w] * f[cols[v, d * width + w], k]
                    acc += bary[n, a] * g
                out[n, k, d] = acc


class GradientRecovery:
    """Continuous nodal gradient of a P1 field (lumped L2 projection).

    The element gradient of a P1 field is constant per triangle (P0).  The recovered
    nodal gradient at vertex i is the area-weighted average of the gradients of the
    triangles around i,
    ``g_i = sum_{e ∋ i} |e| grad f|_e / sum_{e ∋ i} |e|``,
    i.e. the L2 projection of the P0 gradient onto P1 with a lumped mass matrix.  It is
    exact for linear fields and converges for smooth ones (superconvergent on uniform
    meshes).  ``G`` is a sparse (2 nv, nv) matrix with interleaved rows, so
    ``(G @ f).reshape(nv, 2)`` is the recovered gradient.
    """

    def __init__(self, mesh: GridMesh) -> None:
        self.mesh = mesh
        p, t = mesh.p, mesh.t
        ne, nv = mesh.n_elements, mesh.n_vertices
        x, y = p[0, t], p[1, t]  # (3, ne)
        det = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])  # 2 |e| > 0
        # gradients of the barycentric functions: grad lambda_k = (y_{k+1} - y_{k+2},
        # x_{k+2} - x_{k+1}) / det
        gx = np.stack([y[1] - y[2], y[2] - y[0], y[0] - y[1]]) / det
        gy = np.stack([x[2] - x[1], x[0] - x[2], x[1] - x[0]]) / det
        rows = np.tile(np.arange(ne), 3)
        cols = t.ravel()
        self.Ex = sp.csr_matrix((gx.ravel(), (rows, cols)), shape=(ne, nv))
        self.Ey = sp.csr_matrix((gy.ravel(), (rows, cols)), shape=(ne, nv))
        area = 0.5 * det
        A = sp.csr_matrix((np.tile(area, 3), (cols, rows)), shape=(nv, ne))  # vertex-element
        lumped = np.asarray(A.sum(axis=1)).ravel()
        Aw = sp.diags(1.0 / lumped) @ A
        Gx = (Aw @ self.Ex).tocoo()
        Gy = (Aw @ self.Ey).tocoo()
        self.G = sp.csr_matrix(
            (np.concatenate([Gx.data, Gy.data]),
             (np.concatenate([2 * Gx.row, 2 * Gy.row + 1]), np.concatenate([Gx.col, Gy.col]))),
            shape=(2 * nv, nv),
        )

        # the same rows padded to a fixed width, for evaluation at a few vertices (`at`)
        Gc = self.G.tocsr()
        Gc.sort_indices()
        counts = np.diff(Gc.indptr)
        width = int(counts.max()) if counts.size else 0
        slot = np.arange(Gc.nnz) - np.repeat(Gc.indptr[:-1], counts)
        rows = np.repeat(np.arange(2 * nv), counts)
        cols_pad = np.zeros((2 * nv, width), dtype=np.int64)
        vals_pad = np.zeros((2 * nv, width))
        cols_pad[rows, slot] = Gc.indices
        vals_pad[rows, slot] = Gc.data
        # (nv, 2 width): the x-row's entries, then the y-row's
        self._cols = cols_pad.reshape(nv, 2 * width)
        self._vals = vals_pad.reshape(nv, 2, width)

    def at(self, f, located: Located) -> np.ndarray:
        """Recovered gradient of the nodal field ``f`` at located points, P1-interpolated.

        The same values as ``interpolate(mesh, recover(f), located)`` (up to rounding), but
        the recovery is evaluated only at the vertices of the points' triangles (a few
        dozen rows of ``G`` instead of the whole mesh).  ``f`` (nv,) gives (n, 2);
        ``f`` (nv, k) gives (n, k, 2) with ``[:, i, j] = d f_i / d x_j``.
        """
        f = np.asarray(f, dtype=float)
        f2 = np.ascontiguousarray(f.reshape(f.shape[0], -1))
        out = np.empty((len(located), f2.shape[1], 2))
        _recovered_at(f2, self._cols, self._vals, self.mesh.t, located.elements, located.bary, out)
        return out[:, 0, :] if f.ndim == 1 else out

    def recover(self, f) -> np.ndarray:
        """Recovered nodal gradient (nv, 2) of the nodal P1 field ``f`` (nv,)."""
        f = np.asarray(f, dtype=float)
        return (self.G @ f).reshape(-1, 2)

    def element_gradient(self, f) -> np.ndarray:
        """Exact (piecewise constant) gradient per triangle, shape (ne, 2)."""
        f = np.asarray(f, dtype=float)
        return np.stack([self.Ex @ f, self.Ey @ f], axis=1)
