"""Fixed Eulerian meshes for the signal and substrate fields.

The fields of cellshape (the signal concentration c of Eq 7.1 and the substrate velocity
v of Eq 7.2-7.3) live on one *fixed* triangular mesh of the rectangular domain.  Fixing
the mesh (an Eulerian formulation, allowed by docs/model.md section 4) keeps every finite
element matrix constant, so it is assembled and factorised once.

The mesh is a tensor-product grid: grid lines ``xs`` (nx+1 values) and ``ys`` (ny+1
values), possibly graded towards a region of interest (a microchannel).  Every rectangle
is split into two triangles along its south-west to north-east diagonal, in a layout that
is known in closed form:

- vertex ``k = i + (nx + 1) * j`` is the grid point ``(xs[i], ys[j])``;
- rectangle ``(i, j)`` (``0 <= i < nx``, ``0 <= j < ny``) has corners
  ``v00 = i + (nx+1) j``, ``v10 = v00 + 1``, ``v01 = v00 + nx + 1``, ``v11 = v01 + 1``;
- element ``2 (i + nx j)`` is its lower-right half ``(v00, v10, v11)`` (below the
  diagonal), element ``2 (i + nx j) + 1`` its upper-left half ``(v00, v11, v01)``.
  Both are counter-clockwise.

Because of this layout a point is located exactly with two ``np.searchsorted`` calls
(see :mod:`cellshape.fields.coupling`).  Lengths are in micrometres (um).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import skfem

__all__ = ["GridMesh", "uniform_grid", "graded_lines", "graded_grid"]


def _as_lines(values, name: str) -> np.ndarray:
    arr = np.array(values, dtype=float).ravel()
    if arr.size < 2:
        raise ValueError(f"GridMesh.{name} needs at least two grid lines, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"GridMesh.{name} contains non-finite values")
    if np.any(np.diff(arr) <= 0.0):
        raise ValueError(f"GridMesh.{name} must be strictly increasing")
    arr.setflags(write=False)
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GridMesh:
    """A tensor-product triangular mesh of the rectangle ``[xs[0], xs[-1]] x [ys[0], ys[-1]]``.

    Parameters
    ----------
    xs, ys : array_like
        Strictly increasing grid lines in x and y (um); ``nx = len(xs) - 1`` by
        ``ny = len(ys) - 1`` rectangles, each split into two triangles (module docstring
        gives the vertex and element numbering).

    All derived arrays are read-only and computed on first use.
    """

    xs: np.ndarray
    ys: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "xs", _as_lines(self.xs, "xs"))
        object.__setattr__(self, "ys", _as_lines(self.ys, "ys"))

    # ----------------------------------------------------------------- sizes
    @property
    def nx(self) -> int:
        """Number of grid cells (rectangles) in x."""
        return self.xs.size - 1

    @property
    def ny(self) -> int:
        """Number of grid cells (rectangles) in y."""
        return self.ys.size - 1

    @property
    def n_vertices(self) -> int:
        """Number of vertices, ``(nx + 1) (ny + 1)``."""
        return self.xs.size * self.ys.size

    @property
    def n_elements(self) -> int:
        """Number of triangles, ``2 nx ny``."""
        return 2 * self.nx * self.ny

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the domain (um)."""
        return (float(self.xs[0]), float(self.xs[-1]), float(self.ys[0]), float(self.ys[-1]))

    @property
    def h_max(self) -> float:
        """Largest grid spacing (um), the longest triangle leg."""
        return float(max(np.diff(self.xs).max(), np.diff(self.ys).max()))

    @property
    def h_min(self) -> float:
        """Smallest grid spacing (um)."""
        return float(min(np.diff(self.xs).min(), np.diff(self.ys).min()))

    # ------------------------------------------------------------- topology
    @cached_property
    def p(self) -> np.ndarray:
        """Vertex coordinates, shape (2, n_vertices) (um); column k = (xs[i], ys[j])."""
        X, Y = np.meshgrid(self.xs, self.ys, indexing="xy")  # (ny+1, nx+1), row j
        return _readonly(np.vstack([X.ravel(), Y.ravel()]))

    @cached_property
    def t(self) -> np.ndarray:
        """Triangles, shape (3, n_elements), counter-clockwise vertex indices."""
        nx, ny = self.nx, self.ny
        i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
        v00 = (i + (nx + 1) * j).ravel()  # rectangle r = i + nx j in this order
        v10 = v00 + 1
        v01 = v00 + nx + 1
        v11 = v01 + 1
        t = np.empty((3, 2 * v00.size), dtype=np.int64)
        t[:, 0::2] = np.vstack([v00, v10, v11])
        t[:, 1::2] = np.vstack([v00, v11, v01])
        return _readonly(t)

    @cached_property
    def element_areas(self) -> np.ndarray:
        """Triangle areas, shape (n_elements,) (um^2): half the rectangle's area."""
        hx = np.diff(self.xs)
        hy = np.diff(self.ys)
        rect = (hy[:, None] * hx[None, :]).ravel()  # rectangle r = i + nx j
        return _readonly(np.repeat(0.5 * rect, 2))

    @cached_property
    def boundary_vertices(self) -> np.ndarray:
        """Sorted indices of the vertices on the outer rectangle."""
        nx1, ny1 = self.xs.size, self.ys.size
        k = np.arange(self.n_vertices)
        i, j = k % nx1, k // nx1
        on = (i == 0) | (i == nx1 - 1) | (j == 0) | (j == ny1 - 1)
        return _readonly(k[on])

    @cached_property
    def skfem(self) -> "skfem.MeshTri":
        """The same mesh as a :class:`skfem.MeshTri` (same vertex and element order)."""
        import skfem

        return skfem.MeshTri(np.array(self.p), np.array(self.t), sort_t=False)

    # -------------------------------------------------------------- helpers
    def element_index(self, i, j, upper) -> np.ndarray:
        """Element index of half ``upper`` (0 lower-right, 1 upper-left) of rectangle (i, j)."""
        return 2 * (np.asarray(i) + self.nx * np.asarray(j)) + np.asarray(upper, dtype=np.int64)

    def __repr__(self) -> str:
        x0, x1, y0, y1 = self.bounds
        return (
            f"GridMesh([{x0:g}, {x1:g}] x [{y0:g}, {y1:g}], {self.nx} x {self.ny} cells, "
            f"h in [{self.h_min:.3g}, {self.h_max:.3g}])"
        )


def _n_segments(length: float, h: float) -> int:
    return max(1, math.ceil(length / h - 1e-9))


def uniform_grid(width: float, height: float, h: float, origin=(0.0, 0.0)) -> GridMesh:
    """A uniform grid of ``[x0, x0 + width] x [y0, y0 + height]`` (um).

    The number of grid cells per direction is the smallest with spacing ``<= h`` (um), so
    every triangle leg is at most ``h`` (its hypotenuse at most ``sqrt(2) h``).
    """
    if width <= 0 or height <= 0 or h <= 0:
        raise ValueError(f"uniform_grid needs positive width, height, h; got {width}, {height}, {h}")
    x0, y0 = float(origin[0]), float(origin[1])
    nx = _n_segments(width, h)
    ny = _n_segments(height, h)
    return GridMesh(x0 + np.linspace(0.0, width, nx + 1), y0 + np.linspace(0.0, height, ny + 1))


def _growing(length: float, h_fine: float, h_coarse: float, ratio: float) -> np.ndarray:
    """Spacings (sum = length) starting near h_fine * ratio and growing by ``ratio`` up to h_coarse.

    The geometric sequence ``min(h_fine ratio^k, h_coarse)``, k = 1, 2, ..., is cut after
    n or n - 1 terms (n the first count whose sum reaches ``length``) and scaled uniformly
    to fit exactly; the choice that needs the scale nearest 1 without exceeding h_coarse
    wins.  Uniform scaling keeps the growth ratio of neighbouring spacings.
    """
    if length <= 0.0:
        return np.zeros(0)
    seq = []
    total = 0.0
    k = 1
    while total < length * (1.0 - 1e-12):
        s = min(h_fine * ratio**k, h_coarse)
        seq.append(s)
        total += s
        k += 1
    seq = np.array(seq)
    best = seq * (length / total)  # shrink: always admissible
    if seq.size >= 2:
        shorter = seq[:-1]
        grown = shorter * (length / shorter.sum())
        if grown.max() <= h_coarse * (1.0 + 1e-12) and length / shorter.sum() - 1.0 < 1.0 - length / total:
            best = grown
    return best


def graded_lines(a: float, b: float, h_fine: float, h_coarse: float, band=None,
                 ratio: float = 1.25) -> np.ndarray:
    """Grid lines on ``[a, b]`` (um), fine inside ``band`` and growing geometrically outside.

    Inside ``band = (lo, hi)`` (clipped to [a, b]; ``None`` means the whole interval) the
    spacing is uniform and at most ``h_fine``; away from the band it grows by the factor
    ``ratio`` per element up to ``h_coarse``.  Each side is scaled uniformly so that the
    lines hit ``a`` and ``b`` exactly (the band may touch either end); the scale is
    nearest 1 among the two candidate element counts, so neighbouring spacings differ by
    at most about ``1.4 ratio`` (at the band edge; inside the growth zone by exactly
    ``ratio``), except that a side shorter than one fine element is one short element.
    Returns a strictly increasing array with first value ``a`` and last value ``b``.
    """
    if not b > a:
        raise ValueError(f"graded_lines needs b > a, got a={a}, b={b}")
    if not (0 < h_fine <= h_coarse):
        raise ValueError(f"graded_lines needs 0 < h_fine <= h_coarse, got {h_fine}, {h_coarse}")
    if ratio < 1.0:
        raise ValueError(f"graded_lines needs ratio >= 1, got {ratio}")
    lo, hi = (a, b) if band is None else (float(band[0]), float(band[1]))
    if lo > hi:
        raise ValueError(f"graded_lines band must satisfy lo <= hi, got {band}")
    lo, hi = min(max(lo, a), b), min(max(hi, a), b)
    if hi > lo:
        n = _n_segments(hi - lo, h_fine)
        mid = np.linspace(lo, hi, n + 1)
        h_band = (hi - lo) / n
    else:
        mid = np.array([lo])
        h_band = h_fine
    right = hi + np.cumsum(_growing(b - hi, h_band, h_coarse, ratio))
    left = lo - np.cumsum(_growing(lo - a, h_band, h_coarse, ratio))[::-1]
    lines = np.concatenate([left, mid, right])
    lines[0], lines[-1] = a, b
    return lines


def graded_grid(width: float, height: float, h_fine: float, h_coarse: float, x_band=None,
                y_band=None, ratio: float = 1.25, origin=(0.0, 0.0)) -> GridMesh:
    """A grid of ``[x0, x0 + width] x [y0, y0 + height]`` (um) refined towards bands.

    ``x_band`` and ``y_band`` are intervals in absolute coordinates (um; ``None`` for no
    refinement in that direction, i.e. spacing ``h_coarse`` -- still graded from nothing,
    so uniform at most h_coarse).  Lines follow :func:`graded_lines` in each direction, so
    the fine region is the cross of the two bands' strips; e.g. a channel along x is
    ``x_band = (channel start, channel end)``, ``y_band = (axis - w, axis + w)``.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"graded_grid needs positive width and height, got {width}, {height}")
    x0, y0 = float(origin[0]), float(origin[1])

    def lines(a, b, band):
        if band is None:
            n = _n_segments(b - a, h_coarse)
            return np.linspace(a, b, n + 1)
        return graded_lines(a, b, h_fine, h_coarse, band, ratio)

    return GridMesh(lines(x0, x0 + width, x_band), lines(y0, y0 + height, y_band))
