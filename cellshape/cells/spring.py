"""The stochastic node step of Eq 7.12 (thesis section 7.2.3; docs/model.md 1).

One Euler-Maruyama step of Eq 7.12 moves node j of a :class:`~cellshape.cells.cell.Cell` by

    dx_j = a_j dt + E_c (x_c + B(phi) xhat_j - x_j) dt + v(x_j) dt + sigma_rw dW,

with

- a_j the active displacement rate (um/min, :mod:`cellshape.cells.motility`): chemotaxis,
  beta grad c / (|grad c| + gamma) at each node, or a fixed velocity
  V mu_m (CSI/CSI_0 + A/A_0)/2 e shared by all nodes;
- E_c the cell elasticity, here a relaxation rate (1/min);
- x_c the centre (mean of the nodes), xhat_j the template offsets, B(phi) the rotation
  of Eq 7.10 with phi the least-squares orientation of Eq 7.11;
- v(x_j) the substrate velocity at the node (um/min), supplied by the caller;
- dW a Wiener increment, N(0, dt I): variance dt (min) per component, so sigma_rw is
  in um/min^(1/2).  By default one 2-vector per cell shared by all its nodes, or
  independent per node (:func:`noise_block`).

No finite-element code lives here: fields arrive as arrays sampled at the nodes or as
callables ``f(points (N, 2)) -> (N, 2)``.  :func:`node_step` returns the displacement
without applying it, so that the caller can resolve contacts (Eq 7.13-7.14) first and
then call :func:`apply`.  The spring term is one kernel (:func:`_spring`), called by
:func:`spring_rate` and by the step's kernel (:func:`_euler_step`, also inside the
compiled membrane step of :mod:`cellshape.cells.step`).

Two properties of the step that the tests check and the rest of the package relies on:

- The spring term never moves the centre.  Summed over the nodes it is
  E_c (N x_c + B(phi) sum_j xhat_j - sum_j x_j) = 0, because x_c is the node mean and
  the template is centred (:class:`Cell` stores it centred).  This holds exactly, for any
  deformation and any phi, not only to first order.
- For a deformed cell without other terms, the deviation from the rotated template obeys
  d^{n+1} = (1 - E_c dt) d^n exactly (phi and x_c are unchanged by the step), the explicit
  Euler image of exp(-E_c t): first-order accurate, monotone for E_c dt < 1, oscillating
  but decaying for 1 < E_c dt < 2, unstable beyond 2.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..geometry import polygon as geometry
from ..geometry.polygon import _centre_orientation, _rotate
from ..support.jit import kernel
from .motility import NodeField, _sample

if TYPE_CHECKING:
    from .cell import Cell

__all__ = ["NOISE_MODES", "equilibrium_nodes", "spring_rate", "noise_block",
           "wiener_increment", "node_step", "apply"]

NOISE_MODES = ("per_cell", "per_node")
"""Wiener increment modes of :func:`node_step`: one 2-vector per cell (default) or one
per node."""


def equilibrium_nodes(cell: Cell, phi: float | None = None) -> np.ndarray:
    """Equilibrium positions x_c + B(phi) xhat_j (um), shape (N, 2).

    phi defaults to the least-squares orientation (Eq 7.11) of the current nodes.
    """
    if phi is None:
        phi = geometry.orientation(cell.xhat, cell.nodes)
    return cell.centre + geometry.rotate(cell.xhat, phi)


def spring_rate(cell: Cell, phi: float | None = None) -> np.ndarray:
    """Spring term of Eq 7.12, E_c (x_c + B(phi) xhat_j - x_j) (um/min), shape (N, 2).

    phi defaults to the orientation of Eq 7.11 fitted to the current nodes.  Its node sum
    is zero for any phi (centred template), so it changes the shape and never the centre.
    The compiled :func:`_spring`, which the node step calls too.
    """
    out = np.empty_like(cell.nodes)
    _spring(cell.nodes, cell.xhat, float(cell.E_c), math.nan if phi is None else float(phi), out)
    return out


@kernel
def _spring(x, xhat, E_c, phi, out):
    """out_j = E_c (x_c + B(phi) xhat_j - x_j) (Eq 7.12's spring term, um/min) for the
    nodes x and template xhat (N, 2); phi = NaN: fitted to x (Eq 7.11).  Returns phi."""
    cx, cy, fitted = _centre_orientation(x, xhat)
    if math.isnan(phi):
        phi = fitted
    cs = math.cos(phi)
    sn = math.sin(phi)
    for j in range(x.shape[0]):
        rx, ry = _rotate(cs, sn, xhat[j, 0], xhat[j, 1])
        out[j, 0] = E_c * ((cx + rx) - x[j, 0])
        out[j, 1] = E_c * ((cy + ry) - x[j, 1])
    return phi


def noise_block(rng: np.random.Generator, noise: str, n_nodes: int) -> np.ndarray:
    """One cell's standard-normal block z = dW / sqrt(dt) of Eq 7.12: (1, 2) for
    ``"per_cell"`` (one 2-vector shared by the nodes), (N, 2) for ``"per_node"`` (row j for
    node j).  Exactly that many numbers are drawn, in that order, so a run is reproducible
    from its generator; the node step and the time loop draw through here."""
    if noise == "per_cell":
        return rng.standard_normal((1, 2))
    if noise == "per_node":
        return rng.standard_normal((n_nodes, 2))
    raise ValueError(f"noise must be one of {NOISE_MODES}; got {noise!r}")


def wiener_increment(rng: np.random.Generator, dt: float, n_nodes: int, noise: str = "per_cell"):
    """A Wiener increment dW ~ N(0, dt I) for one cell, shape (N, 2) (min^1/2):
    sqrt(dt) times :func:`noise_block` (its row broadcast over the nodes per cell)."""
    return np.sqrt(dt) * np.broadcast_to(noise_block(rng, noise, n_nodes), (n_nodes, 2))


def node_step(
    cell: Cell,
    dt: float,
    active: np.ndarray | None,
    substrate_velocity: NodeField | None,
    sigma_rw: float,
    rng: np.random.Generator | None,
    noise: str = "per_cell",
    phi: float | None = None,
    z: np.ndarray | None = None,
) -> np.ndarray:
    """Displacement dx_j of one Euler-Maruyama step of Eq 7.12 (um), shape (N, 2).

        dx_j = a_j dt + E_c (x_c + B(phi) xhat_j - x_j) dt + v(x_j) dt + sigma_rw dW
               - k_A (A - A_0) dA/dx_j dt,     dA/dx_j = (1/2) J^T (x_{j+1} - x_{j-1})

    with x_c, phi (Eq 7.11) from the current nodes.  The last term is the optional area
    elasticity (``cell.k_A``, 1/(um^2 min); 0 = the thesis model, then nothing is added):
    the gradient flow of the energy (k_A/2)(A - A_0)^2 with the mobility of the springs,
    A the shoelace area (um^2) and J the 90-degree rotation, so dA/dx_j =
    (y_{j+1} - y_{j-1})/2 and dA/dy_j = (x_{j-1} - x_{j+1})/2 for a counter-clockwise
    polygon.  It moves the nodes along the boundary's outward normal (a pressure) and has
    zero sum over the nodes (the centre does not move).  Explicitly it would relax
    A - A_0 at the rate k_A |grad A|^2 ~ k_A l^2/N (l the perimeter) and be stable only
    for (E_c + k_A |grad A|^2) dt < 2, far below the k_A that keeps a pressed cell's
    area; so it is taken linearly implicit along grad A, at the positions x* = x + dx
    after the other terms:

        dx_j += -k_A dt (A* - A_0) / (1 + k_A dt |grad A*|^2) dA*/dx_j,

    the backward-Euler step of the area mode (A - A_0 shrinks by 1/(1 + k_A dt |grad A|^2)
    to first order), stable for every k_A and dt; the spring check E_c dt < 2 is unchanged.  The displacement is returned, not
    applied: resolve contacts (Eq 7.13-7.14) on it, then :func:`apply` it.

    Parameters
    ----------
    cell : Cell
    dt : float
        Time step (min), > 0.
    active : ndarray of shape (N, 2) or (2,), or None
        Active rate a_j (um/min), e.g. from :func:`active_rate`; None for none.
    substrate_velocity : (N, 2) array, callable, or None
        Substrate velocity v at the nodes (um/min), or a callable evaluated at the
        current nodes; None for a still substrate.
    sigma_rw : float
        Random-walk weight (um/min^1/2; Table 7.1: 1).
    rng : numpy.random.Generator or None
        Source of dW.  If given, exactly one increment block is drawn per call (even for
        sigma_rw = 0), so the stream does not depend on sigma_rw.  May be None only if
        sigma_rw == 0.
    noise : {"per_cell", "per_node"}
        One increment per cell shared by its nodes (default, docs/model.md), or independent
        per node.  The centre of a per-node cell diffuses N times more slowly in MSD.
    phi : float, optional
        The orientation of Eq 7.11 (rad) if the caller has it already; default: fitted
        to the current nodes.
    z : ndarray of shape (1, 2) or (N, 2), optional
        The standard-normal block of dW/sqrt(dt), drawn by the caller (in place of
        `rng`, which is then not used): `Simulation` draws every cell's block in the
        cells' canonical order, so that a cell's noise does not depend on its place in
        the scenario file.

    Returns
    -------
    ndarray, shape (N, 2)
        dx (um).
    """
    if not dt > 0.0:
        raise ValueError(f"dt must be positive (min); got {dt!r}")
    if noise not in NOISE_MODES:
        raise ValueError(f"noise must be one of {NOISE_MODES}; got {noise!r}")
    x = cell.nodes
    drift = None                                   # a_j + v(x_j), um/min
    for field_, what in ((active, "active"), (substrate_velocity, "substrate_velocity")):
        if field_ is not None:
            d = _sample(field_, x, what)
            drift = d if drift is None else drift + d
    drift = np.zeros_like(x) if drift is None else np.ascontiguousarray(drift)
    if z is not None:
        z = np.ascontiguousarray(z, dtype=float)
        if z.shape != ((1, 2) if noise == "per_cell" else (cell.n_nodes, 2)):
            raise ValueError(f"z for noise {noise!r} must have shape "
                             f"{(1, 2) if noise == 'per_cell' else (cell.n_nodes, 2)}; got {z.shape}")
    elif rng is not None:     # one row shared by the nodes (per cell) or one row per node
        z = noise_block(rng, noise, cell.n_nodes)
    elif sigma_rw != 0.0:
        raise ValueError("node_step with sigma_rw != 0 needs a numpy.random.Generator rng")
    else:
        z, sigma_rw = np.zeros((1, 2)), 0.0
    dx = np.empty_like(x)
    _euler_step(x, cell.xhat, float(cell.E_c), math.nan if phi is None else float(phi),
                drift, z, float(sigma_rw), float(dt), dx)
    if cell.k_A != 0.0:
        _area_step(x, float(cell.k_A), float(cell.area_0), float(dt), dx)
    return dx


@kernel
def _area_step(x, k_A, area_0, dt, dx):
    """The linearly implicit area term of :func:`node_step`, added to dx in place:
    dx_j += -k_A dt (A* - A_0) / (1 + k_A dt |grad A*|^2) dA*/dx_j at x* = x + dx."""
    n = x.shape[0]
    a = 0.0
    g2 = 0.0
    for j in range(n):
        h = j - 1 if j > 0 else n - 1
        k = j + 1 if j + 1 < n else 0
        a += (x[j, 0] + dx[j, 0]) * (x[k, 1] + dx[k, 1]) - (x[k, 0] + dx[k, 0]) * (x[j, 1] + dx[j, 1])
        gx = 0.5 * ((x[k, 1] + dx[k, 1]) - (x[h, 1] + dx[h, 1]))
        gy = 0.5 * ((x[h, 0] + dx[h, 0]) - (x[k, 0] + dx[k, 0]))
        g2 += gx * gx + gy * gy
    c = -k_A * dt * (0.5 * a - area_0) / (1.0 + k_A * dt * g2)
    g = np.empty((n, 2))
    for j in range(n):
        h = j - 1 if j > 0 else n - 1
        k = j + 1 if j + 1 < n else 0
        g[j, 0] = 0.5 * ((x[k, 1] + dx[k, 1]) - (x[h, 1] + dx[h, 1]))
        g[j, 1] = 0.5 * ((x[h, 0] + dx[h, 0]) - (x[k, 0] + dx[k, 0]))
    for j in range(n):
        dx[j, 0] += c * g[j, 0]
        dx[j, 1] += c * g[j, 1]


@kernel
def _euler_step(x, xhat, E_c, phi, drift, z, sigma, dt, dx):
    """dx_j = (E_c (x_c + B(phi) xhat_j - x_j) + drift_j) dt + sigma sqrt(dt) z_j (Eq 7.12),
    the spring term of :func:`_spring`; phi = NaN: fitted to x (Eq 7.11); z (1, 2): one z
    for all j."""
    n = x.shape[0]
    shared = z.shape[0] == 1
    _spring(x, xhat, E_c, phi, dx)
    sq = math.sqrt(dt)
    for j in range(n):
        k = 0 if shared else j
        dx[j, 0] = (dx[j, 0] + drift[j, 0]) * dt + sigma * (sq * z[k, 0])
        dx[j, 1] = (dx[j, 1] + drift[j, 1]) * dt + sigma * (sq * z[k, 1])


def apply(cell: Cell, dx) -> None:
    """Move the nodes in place: x_j <- x_j + dx_j (um)."""
    dx = np.asarray(dx, dtype=float)
    if dx.shape != cell.nodes.shape:
        raise ValueError(f"dx must have shape {cell.nodes.shape}; got {dx.shape}")
    cell.nodes += dx
