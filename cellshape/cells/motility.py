"""The active displacement rate a_j of Eq 7.12 (thesis section 7.2.3; docs/model.md 1).

Chemotaxis, a_j = beta grad c / (|grad c| + gamma) at each node (Eq 7.9), or a fixed
velocity V mu_m (CSI/CSI_0 + A/A_0)/2 e shared by all nodes, with the mobility
beta = beta_0 mu_m (CSI/CSI_0 + A/A_0)/2.  Rates in um/min; the cell is read, never changed.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Union

import numpy as np

from ..params import model as _params
from ..support.jit import kernel
from ..geometry.polygon import _area_perimeter

if TYPE_CHECKING:
    from .cell import Cell

__all__ = ["NodeField", "shape_factor", "mobility", "active_chemotaxis", "active_velocity",
           "Chemotaxis", "FixedVelocity", "active_rate"]

NodeField = Union[np.ndarray, Callable[[np.ndarray], np.ndarray]]
"""A vector field at the nodes: an (N, 2) array, or a callable mapping (N, 2) points to
(N, 2) values."""

def shape_factor(csi, area, csi_0, area_0):
    """(CSI/CSI_0 + A/A_0) / 2, the shape and area reduction of mobility (after Eq 7.9).

    Parameters
    ----------
    csi, csi_0 : float or ndarray
        Current and equilibrium cell shape index (dimensionless).
    area, area_0 : float or ndarray
        Current and equilibrium area (um^2).
    """
    return 0.5 * (np.asarray(csi) / csi_0 + np.asarray(area) / area_0)


def mobility(beta_0, mu_m, csi, area, csi_0, area_0):
    """Mobility beta = beta_0 mu_m (CSI/CSI_0 + A/A_0)/2 (thesis text after Eq 7.9).

    Parameters
    ----------
    beta_0 : float
        Maximal response to the signal (um/min; Table 7.1: 10, listed as 1/min).  With
        the normalised gradient of :func:`active_chemotaxis` beta is a speed.
    mu_m : float
        Mobility reduction coefficient (dimensionless).
    csi, area, csi_0, area_0 : float
        Current and equilibrium shape index (dimensionless) and area (um^2).

    Returns
    -------
    float or ndarray
        beta (um/min).
    """
    return beta_0 * mu_m * shape_factor(csi, area, csi_0, area_0)


def active_chemotaxis(grad_c, beta, gamma):
    """Chemotactic rate a_j = beta grad c(x_j) / (|grad c(x_j)| + gamma) (Eq 7.12).

    Parameters
    ----------
    grad_c : array_like, shape (..., 2)
        Concentration gradient at each node (kg/um^4 for c in kg/um^3).
    beta : float
        Mobility (um/min), see :func:`mobility`.
    gamma : float
        Small positive constant (same units as |grad c|; default 1e-6) keeping
        the rate finite where grad c = 0.

    Returns
    -------
    ndarray, shape (..., 2)
        a_j (um/min); |a_j| < beta, tending to beta where |grad c| >> gamma.

    Row by row the compiled per-node formula :func:`_chemotaxis`, which the node step's
    :class:`Chemotaxis` (and the membrane step of :mod:`cellshape.cells.step`) calls too.
    """
    if not gamma > 0.0:
        raise ValueError(f"gamma must be a small positive constant; got {gamma!r}")
    g = np.asarray(grad_c, dtype=float)
    if g.shape[-1:] != (2,):
        raise ValueError(f"grad_c must have shape (..., 2); got {g.shape}")
    rows = np.ascontiguousarray(g.reshape(-1, 2))
    out = np.empty_like(rows)
    _chemotaxis_rows(rows, float(beta), float(gamma), out)
    return out.reshape(g.shape)


@kernel(inline=True)
def _chemotaxis(gx, gy, beta, gamma):
    """a = beta g / (|g| + gamma) at one node (Eq 7.12): (a_x, a_y) of g = (gx, gy)."""
    scale = beta / (math.sqrt(gx ** 2 + gy ** 2) + gamma)
    return gx * scale, gy * scale


@kernel
def _chemotaxis_rows(g, beta, gamma, out):
    """out_j = :func:`_chemotaxis` of row g_j (g, out (M, 2))."""
    for j in range(g.shape[0]):
        out[j, 0], out[j, 1] = _chemotaxis(g[j, 0], g[j, 1], beta, gamma)


def active_velocity(V, mu_m, factor, direction) -> np.ndarray:
    """Fixed-velocity rate a = V mu_m (CSI/CSI_0 + A/A_0)/2 e, the same for all nodes.

    The microtube runs of section 7.3.5 / Table 7.5 (docs/model.md 1): V takes beta_0's place.

    Parameters
    ----------
    V : float
        Speed (um/min), e.g. 10 or U(6, 15).
    mu_m : float
        Mobility reduction coefficient (dimensionless).
    factor : float
        (CSI/CSI_0 + A/A_0)/2 of the cell (dimensionless), see :func:`shape_factor`.
    direction : array_like, shape (2,)
        Direction e; normalised here (must be non-zero).

    Returns
    -------
    ndarray, shape (2,)
        The rate (um/min), to be broadcast over the nodes.
    """
    e, norm = _unit_direction(direction)
    return V * mu_m * float(factor) * e / norm


def _unit_direction(direction) -> tuple[np.ndarray, float]:
    """(e, |e|) of a direction (2,), checked: a non-zero 2-vector."""
    e = np.asarray(direction, dtype=float)
    norm = np.linalg.norm(e) if e.shape == (2,) else 0.0
    if not norm > 0.0:
        raise ValueError(f"direction must be a non-zero 2-vector; got {direction!r}")
    return e, norm


def _sample(f: NodeField, points: np.ndarray, what: str) -> np.ndarray:
    """Evaluate a node field (array or callable) at ``points`` (N, 2); check its shape."""
    values = np.asarray(f(points) if callable(f) else f, dtype=float)
    if values.shape != points.shape:
        try:
            values = np.broadcast_to(values, points.shape)
        except ValueError:
            raise ValueError(
                f"{what} must have shape {points.shape} (one 2-vector per node) or (2,); "
                f"got {values.shape}"
            ) from None
    return values


@dataclass(frozen=True)
class Chemotaxis:
    """Chemotaxis: a_j = beta grad c(x_j)/(|grad c(x_j)| + gamma), per node (Eq 7.12).

    beta = beta_0 mu_m (CSI/CSI_0 + A/A_0)/2 with the cell's current geometry and mu_m.
    The node-wise evaluation is what forms the "nose" towards the source.

    Parameters
    ----------
    beta_0 : float
        Maximal response (um/min; Table 7.1: 10).
    gamma : float
        Regularisation of |grad c| (concentration units per um; default 1e-6).
    """

    beta_0: float
    gamma: float = _params.default(_params.SignalParams, "gamma")

    def rate(self, cell: Cell, grad_c: NodeField | None = None) -> np.ndarray:
        """Active rate (um/min), shape (N, 2); ``grad_c`` at the nodes is required."""
        if grad_c is None:
            raise ValueError("chemotaxis needs grad_c at the cell's nodes (array or callable)")
        g = np.ascontiguousarray(_sample(grad_c, cell.nodes, "grad_c"))
        if not self.gamma > 0.0:
            raise ValueError(f"gamma must be a small positive constant; got {self.gamma!r}")
        out = np.empty_like(g)
        _chemotaxis_rate(cell.nodes, g, float(self.beta_0 * cell.mu_m), cell.csi_0,
                         cell.area_0, float(self.gamma), out)
        return out


@kernel
def _chemotaxis_rate(x, g, beta_mu, csi_0, area_0, gamma, out):
    """out_j = beta g_j / (|g_j| + gamma) (:func:`_chemotaxis`), beta = beta_0 mu_m
    (CSI/CSI_0 + A/A_0)/2 with the area and CSI of the polygon x (as :func:`mobility`)."""
    n = x.shape[0]
    a, p = _area_perimeter(x)
    csi = 4.0 * math.pi * a / p ** 2
    beta = beta_mu * (0.5 * (csi / csi_0 + a / area_0))
    for j in range(n):
        out[j, 0], out[j, 1] = _chemotaxis(g[j, 0], g[j, 1], beta, gamma)


@dataclass(frozen=True)
class FixedVelocity:
    """Fixed velocity: a = V mu_m (CSI/CSI_0 + A/A_0)/2 e for every node (docs/model.md 1).

    Parameters
    ----------
    V : float
        Speed (um/min).
    direction : tuple of 2 floats
        Direction e (normalised on use), e.g. (1, 0) along the channel.
    """

    V: float
    direction: tuple[float, float] = _params.default(_params.Motility, "direction")

    def rate(self, cell: Cell, grad_c: NodeField | None = None) -> np.ndarray:
        """Active rate (um/min), shape (N, 2), identical rows; ``grad_c`` is ignored.

        :func:`active_velocity`'s arithmetic with the direction normalised once (its
        ``e / norm``, `_unit`) and the rows filled in place of np.tile.
        """
        e, norm = self._unit
        out = np.empty((cell.n_nodes, 2))
        out[:] = self.V * cell.mu_m * float(cell.shape_factor) * e / norm
        return out

    @functools.cached_property
    def _unit(self) -> tuple[np.ndarray, float]:
        """(e, |e|) of `direction` (:func:`_unit_direction`, as :func:`active_velocity`)."""
        return _unit_direction(self.direction)


def active_rate(cell: Cell, mechanism, grad_c: NodeField | None = None) -> np.ndarray:
    """Active displacement rate a_j (um/min), shape (N, 2), for a cell and a mechanism.

    Parameters
    ----------
    cell : Cell
    mechanism : Chemotaxis, FixedVelocity, None, or any object with
        ``rate(cell, grad_c) -> (N, 2)``.  None means no active motion (zeros).
    grad_c : (N, 2) array or callable, optional
        Concentration gradient at the nodes, for chemotaxis.
    """
    if mechanism is None:
        return np.zeros_like(cell.nodes)
    return np.asarray(mechanism.rate(cell, grad_c), dtype=float)
