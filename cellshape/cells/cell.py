"""Cell state and the stochastic node step of Eq 7.12 (thesis section 7.2.3; docs/model.md 1).

A cell is a polygon of N boundary nodes (um), held to an equilibrium template by
springs from its centre.  One Euler-Maruyama step of Eq 7.12 moves node j by

    dx_j = a_j dt + E_c (x_c + B(phi) xhat_j - x_j) dt + v(x_j) dt + sigma_rw dW,

with

- a_j the active displacement rate (um/min): chemotaxis, beta grad c / (|grad c| + gamma)
  at each node, or a fixed velocity V mu_m (CSI/CSI_0 + A/A_0)/2 e shared by all nodes;
- E_c the cell elasticity.  In Eq 7.12 it multiplies a length to give a velocity, so
  there it acts as a relaxation rate in 1/min; the thesis uses the same number
  (Table 7.1: 5, listed in kg/(um min^2)) as the cell's Young's modulus in the Hertz
  contact law (Eq 7.6), which is why it lives on the cell;
- x_c the centre (mean of the nodes), xhat_j the template offsets, B(phi) the rotation
  of Eq 7.10 with phi the least-squares orientation of Eq 7.11;
- v(x_j) the substrate velocity at the node (um/min), supplied by the caller;
- dW a Wiener increment, N(0, dt I): variance dt (min) per component, so sigma_rw is
  in um/min^(1/2).  By default one 2-vector per cell shared by all its nodes, or
  independent per node.

No finite-element code lives here: fields arrive as arrays sampled at the nodes or as
callables ``f(points (N, 2)) -> (N, 2)``.  :func:`node_step` returns the displacement
without applying it, so that the caller can resolve contacts (Eq 7.13-7.14) first and
then call :func:`apply`.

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
from dataclasses import dataclass, field

import numpy as np

from ..geometry import polygon as geometry
from ..params import model as _params
from ..geometry.polygon import _area_perimeter
from .motility import Chemotaxis, FixedVelocity, NodeField, _sample, active_chemotaxis, active_rate, active_velocity, mobility, shape_factor
from ..support.jit import kernel

__all__ = [
    "Cell",
    "shape_factor",
    "mobility",
    "active_chemotaxis",
    "active_velocity",
    "Chemotaxis",
    "FixedVelocity",
    "active_rate",
    "equilibrium_nodes",
    "frame",
    "spring_rate",
    "wiener_increment",
    "node_step",
    "apply",
    "stretch_matrix",
    "carry_template",
    "carry_stretch",
    "NOISE_MODES",
]

NOISE_MODES = ("per_cell", "per_node")
"""Wiener increment modes of :func:`node_step`: one 2-vector per cell (default) or one
per node."""


def _as_template(xhat, n_nodes: int | None) -> np.ndarray:
    """Validate a template, return it centred, as a read-only float copy."""
    return _template_measures(xhat, n_nodes)[0]


def _template_measures(xhat, n_nodes: int | None) -> tuple[np.ndarray, float, float]:
    """(centred read-only template, its area A_0 (um^2), its CSI_0), validated."""
    xhat = np.array(xhat, dtype=float)
    if xhat.ndim != 2 or xhat.shape[1] != 2 or xhat.shape[0] < 3:
        raise ValueError(f"a template must have shape (N, 2) with N >= 3; got {xhat.shape}")
    if n_nodes is not None and xhat.shape[0] != n_nodes:
        raise ValueError(
            f"template has {xhat.shape[0]} nodes but the cell has {n_nodes}; "
            "a template must have one offset per boundary node"
        )
    return _checked_measures(xhat, *_centre_in_place(xhat))   # node mean subtracted


def _checked_measures(xhat: np.ndarray, a: float, p: float) -> tuple[np.ndarray, float, float]:
    """(xhat read-only, A_0, CSI_0) of a centred template with signed area a and perimeter p."""
    if not (math.isfinite(a) and math.isfinite(p)):
        raise ValueError("template contains non-finite offsets")
    if not a > 0.0:
        raise ValueError(
            "template must be a counter-clockwise polygon of positive area "
            f"(signed area {a:.6g} um^2); reverse its node order"
        )
    xhat.setflags(write=False)
    return xhat, float(a), float(4.0 * np.pi * a / p ** 2)


@kernel
def _node_mean(x):
    """(x_c, y_c): the mean of the nodes x (N, 2)."""
    cx = 0.0
    cy = 0.0
    for j in range(x.shape[0]):
        cx += x[j, 0]
        cy += x[j, 1]
    return cx / x.shape[0], cy / x.shape[0]


@kernel
def _centre_in_place(xhat):
    """Subtract the node mean from xhat (N, 2); return its signed area and perimeter (um^2,
    um), NaN or inf if an offset is not finite."""
    n = xhat.shape[0]
    cx, cy = _node_mean(xhat)
    for j in range(n):
        xhat[j, 0] -= cx
        xhat[j, 1] -= cy
    return _area_perimeter(xhat)


@dataclass(eq=False)
class Cell:
    """One spring-boundary cell (thesis section 7.2.3, Fig 7.1).

    Parameters
    ----------
    nodes : array_like, shape (N, 2)
        Current boundary node positions (um), counter-clockwise.  Mutable state: assign
        a new array or update in place (see :func:`apply`).
    xhat : array_like, shape (N, 2)
        Equilibrium template: offsets of the nodes from the centre in the cell's own
        frame (um), counter-clockwise.  Stored centred (its node mean subtracted, so that
        the equilibrium positions x_c + B(phi) xhat_j have mean x_c) and read-only;
        change it by assignment or :meth:`set_template`, which refresh ``area_0`` and
        ``csi_0``.
    E_c : float
        Cell elasticity (Table 7.1: 5).  Spring rate in Eq 7.12 (1/min) and Young's
        modulus in Eq 7.6 (kg/(um min^2)).
    nu_c : float
        Cell Poisson ratio (Table 7.1: 0.32; dimensionless), used by the Hertz contact.
    phenotype : str
        Label, e.g. "fibroblast", "myofibroblast", "cancer".
    mu_m : float
        Mobility reduction coefficient mu_m of Eq 7.12's beta (Table 7.1: 1;
        dimensionless; U(0.6, 1) in the Monte Carlo of Table 7.5).
    k_A : float
        Area (cytoplasm) stiffness, 1/(um^2 min); 0 (the default) is the thesis model.
        A model extension the thesis names in its outlook: Eq 7.12 gains the gradient
        flow of (k_A/2)(A - A_0)^2, -k_A (A - A_0) dA/dx_j dt (see :func:`node_step`).

    The defaults are the scenario schema's (``cell_defaults``, ``motility.mu_m``;
    :func:`cellshape.params.model.default`), stated there once.

    Attributes
    ----------
    area_0 : float
        A_0, area of the template polygon (um^2).
    csi_0 : float
        CSI_0, shape index of the template polygon (dimensionless).
    """

    nodes: np.ndarray = field(repr=False)
    xhat: np.ndarray = field(repr=False)
    E_c: float = _params.default(_params.CellDefaults, "E_c")
    nu_c: float = _params.default(_params.CellDefaults, "nu_c")
    phenotype: str = _params.default(_params.CellDefaults, "phenotype")
    mu_m: float = _params.default(_params.Motility, "mu_m")
    k_A: float = _params.default(_params.CellDefaults, "area_stiffness")
    area_0: float = field(init=False)
    csi_0: float = field(init=False)

    def __repr__(self) -> str:
        c = self.centre
        return (
            f"Cell(phenotype={self.phenotype!r}, N={self.n_nodes}, "
            f"centre=({c[0]:.4g}, {c[1]:.4g}), area={self.area:.4g}, area_0={self.area_0:.4g}, "
            f"csi={self.csi:.4g}, csi_0={self.csi_0:.4g}, E_c={self.E_c}, nu_c={self.nu_c}, "
            f"mu_m={self.mu_m})"
        )

    def __setattr__(self, name, value):
        if name == "nodes":
            value = np.array(value, dtype=float)
            if value.ndim != 2 or value.shape[1] != 2 or value.shape[0] < 3:
                raise ValueError(f"cell nodes must have shape (N, 2), N >= 3; got {value.shape}")
            xhat = self.__dict__.get("xhat")
            if xhat is not None and xhat.shape != value.shape:
                raise ValueError(
                    f"cell nodes have shape {value.shape} but its template {xhat.shape}"
                )
        elif name == "xhat":
            nodes = self.__dict__.get("nodes")
            value, area_0, csi_0 = _template_measures(value, None if nodes is None else nodes.shape[0])
            object.__setattr__(self, "area_0", area_0)
            object.__setattr__(self, "csi_0", csi_0)
        elif name in ("area_0", "csi_0"):
            raise AttributeError(f"{name} is derived from the template; use set_template")
        object.__setattr__(self, name, value)

    @classmethod
    def from_template(cls, centre, xhat, angle: float = 0.0, **params) -> "Cell":
        """A cell at rest: nodes x_j = centre + B(angle) xhat_j.

        Parameters
        ----------
        centre : array_like, shape (2,)
            Cell centre x_c (um).
        xhat : array_like, shape (N, 2)
            Template offsets (um), counter-clockwise, e.g. from :mod:`cellshape.geometry.shapes`.
        angle : float
            Orientation phi (rad), counter-clockwise.
        **params
            Other :class:`Cell` fields: ``E_c``, ``nu_c``, ``phenotype``, ``mu_m``, ``k_A``.
        """
        xhat = _as_template(xhat, None)
        c = np.asarray(centre, dtype=float)
        if c.shape != (2,):
            raise ValueError(f"centre must have shape (2,); got {c.shape}")
        return cls(nodes=c + geometry.rotate(xhat, angle), xhat=xhat, **params)

    def set_template(self, xhat) -> None:
        """Replace the equilibrium template (um, (N, 2)); refreshes ``area_0``, ``csi_0``."""
        self.xhat = xhat

    def _adopt_template(self, xhat: np.ndarray, area_0: float, csi_0: float) -> None:
        """set_template for a template already centred and measured (`_checked_measures`)."""
        if xhat.shape != self.nodes.shape:
            raise ValueError(f"template has {xhat.shape[0]} nodes but the cell has "
                             f"{self.nodes.shape[0]}")
        object.__setattr__(self, "xhat", xhat)
        object.__setattr__(self, "area_0", area_0)
        object.__setattr__(self, "csi_0", csi_0)

    def copy(self) -> "Cell":
        """An independent copy (node array copied; the read-only template shared)."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        object.__setattr__(new, "nodes", self.nodes.copy())
        return new

    @property
    def n_nodes(self) -> int:
        """N, the number of boundary nodes."""
        return self.nodes.shape[0]

    @property
    def centre(self) -> np.ndarray:
        """x_c, the mean of the nodes (um), shape (2,)."""
        return geometry.centre(self.nodes)

    @property
    def area(self) -> float:
        """A, the current polygon area (um^2)."""
        return float(geometry.area(self.nodes))

    @property
    def perimeter(self) -> float:
        """l, the current perimeter (um)."""
        return float(geometry.perimeter(self.nodes))

    @property
    def csi(self) -> float:
        """CSI = 4 pi A / l^2 of the current polygon (dimensionless)."""
        return float(geometry.csi(self.nodes))

    @property
    def orientation(self) -> float:
        """phi of Eq 7.11 (rad, in (-pi, pi]): best rotation of the template onto the nodes."""
        return float(geometry.orientation(self.xhat, self.nodes))

    @property
    def shape_factor(self) -> float:
        """(CSI/CSI_0 + A/A_0)/2 of the current polygon (dimensionless); 1 at rest."""
        a, csi = self.area_csi()
        return float(shape_factor(csi, a, self.csi_0, self.area_0))

    def area_csi(self) -> tuple[float, float]:
        """(A, CSI) of the current polygon in one pass (um^2, dimensionless)."""
        a, p = geometry.area_perimeter(self.nodes)
        return float(a), float(4.0 * np.pi * a / p ** 2)


# --------------------------------------------------------------------------------------
# Springs, noise and the step of Eq 7.12
# --------------------------------------------------------------------------------------


def equilibrium_nodes(cell: Cell, phi: float | None = None) -> np.ndarray:
    """Equilibrium positions x_c + B(phi) xhat_j (um), shape (N, 2).

    phi defaults to the least-squares orientation (Eq 7.11) of the current nodes.
    """
    if phi is None:
        phi = geometry.orientation(cell.xhat, cell.nodes)
    return cell.centre + geometry.rotate(cell.xhat, phi)


def frame(cell: Cell) -> tuple[np.ndarray, float, np.ndarray]:
    """(x_c, phi, B(phi) xhat): the centre (um, (2,)), the orientation of Eq 7.11 (rad)
    and the rotated template (um, (N, 2)) of the current nodes, in one compiled pass
    (the values of :func:`geometry.centre`, :func:`geometry.orientation` and
    :func:`geometry.rotate`, up to rounding)."""
    centre = np.empty(2)
    rotated = np.empty_like(cell.xhat)
    phi = _frame(cell.nodes, cell.xhat, centre, rotated)
    return centre, phi, rotated


@kernel
def _centre_orientation(x, xhat):
    """(x_c, y_c, phi): the node mean and the orientation of Eq 7.11 (as
    geometry.centre and geometry.orientation)."""
    cx, cy = _node_mean(x)
    d = 0.0
    c = 0.0
    for j in range(x.shape[0]):
        yx = x[j, 0] - cx
        yy = x[j, 1] - cy
        d += xhat[j, 0] * yx + xhat[j, 1] * yy
        c += xhat[j, 0] * yy - xhat[j, 1] * yx
    return cx, cy, math.atan2(c, d)


@kernel
def _frame(x, xhat, centre, rotated):
    cx, cy, phi = _centre_orientation(x, xhat)
    cs = math.cos(phi)
    sn = math.sin(phi)
    for j in range(x.shape[0]):
        rotated[j, 0] = cs * xhat[j, 0] - sn * xhat[j, 1]
        rotated[j, 1] = sn * xhat[j, 0] + cs * xhat[j, 1]
    centre[0] = cx
    centre[1] = cy
    return phi


def spring_rate(cell: Cell, phi: float | None = None) -> np.ndarray:
    """Spring term of Eq 7.12, E_c (x_c + B(phi) xhat_j - x_j) (um/min), shape (N, 2).

    Its node sum is zero for any phi (centred template), so it changes the shape and
    never the centre.
    """
    return cell.E_c * (equilibrium_nodes(cell, phi) - cell.nodes)


def wiener_increment(rng: np.random.Generator, dt: float, n_nodes: int, noise: str = "per_cell"):
    """A Wiener increment dW ~ N(0, dt I) for one cell, shape (N, 2) (min^1/2).

    ``"per_cell"`` draws one standard-normal 2-vector (shared by all nodes: the cell
    translates rigidly); ``"per_node"`` draws an (N, 2) block (row j for node j).  Exactly
    that many numbers are drawn per call, in that order, so a run is reproducible from
    its generator.
    """
    if noise == "per_cell":
        z = np.broadcast_to(rng.standard_normal(2), (n_nodes, 2))
    elif noise == "per_node":
        z = rng.standard_normal((n_nodes, 2))
    else:
        raise ValueError(f"noise must be one of {NOISE_MODES}; got {noise!r}")
    return np.sqrt(dt) * z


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
        z = rng.standard_normal((1, 2) if noise == "per_cell" else (cell.n_nodes, 2))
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
    """dx_j = (E_c (x_c + B(phi) xhat_j - x_j) + drift_j) dt + sigma sqrt(dt) z_j (Eq 7.12);
    phi = NaN: fitted to x (Eq 7.11, as geometry.orientation); z (1, 2): one z for all j."""
    n = x.shape[0]
    shared = z.shape[0] == 1
    cx, cy, fitted = _centre_orientation(x, xhat)
    if math.isnan(phi):
        phi = fitted
    cs = math.cos(phi)
    sn = math.sin(phi)
    sq = math.sqrt(dt)
    for j in range(n):
        ex = cx + (cs * xhat[j, 0] - sn * xhat[j, 1])
        ey = cy + (sn * xhat[j, 0] + cs * xhat[j, 1])
        k = 0 if shared else j
        dx[j, 0] = (E_c * (ex - x[j, 0]) + drift[j, 0]) * dt + sigma * (sq * z[k, 0])
        dx[j, 1] = (E_c * (ey - x[j, 1]) + drift[j, 1]) * dt + sigma * (sq * z[k, 1])


def apply(cell: Cell, dx) -> None:
    """Move the nodes in place: x_j <- x_j + dx_j (um)."""
    dx = np.asarray(dx, dtype=float)
    if dx.shape != cell.nodes.shape:
        raise ValueError(f"dx must have shape {cell.nodes.shape}; got {dx.shape}")
    cell.nodes += dx


def stretch_matrix(cell: Cell, grad_v, dt: float, phi: float | None = None) -> np.ndarray:
    """One step's template stretch in the cell's frame, M = I + dt B(phi)^T sym(L) B(phi).

    The template is carried as xhat_j <- M xhat_j (rows: ``xhat @ M.T``); see
    :func:`carry_template`.  Products of successive M compose the accumulated stretch of
    a template that is also changing for other reasons (differentiation blends).

    Parameters
    ----------
    cell : Cell
        Supplies the orientation when ``phi`` is None.
    grad_v : array_like, shape (2, 2)
        Velocity gradient L_ik = d v_i / d x_k at the cell centre (1/min).
    dt : float
        Time step (min).
    phi : float, optional
        Cell orientation (rad); default the Eq 7.11 fit of the current nodes.

    Returns
    -------
    ndarray, shape (2, 2)
        M (dimensionless), symmetric.
    """
    L = np.asarray(grad_v, dtype=float)
    if L.shape != (2, 2):
        raise ValueError(f"grad_v must be a 2x2 velocity gradient; got shape {L.shape}")
    if phi is None:
        phi = geometry.orientation(cell.xhat, cell.nodes)
    b = geometry.rotation(float(phi))
    return np.eye(2) + dt * (b.T @ (0.5 * (L + L.T)) @ b)


def carry_stretch(cell: Cell, base: np.ndarray, stretch: np.ndarray, grad_v, dt: float,
                  phi: float) -> np.ndarray:
    """One step of a template carried by the tissue on top of a base shape (Simulation).

    The accumulated stretch becomes ``M stretch`` with M = :func:`stretch_matrix` (grad_v
    (2, 2) at the centre, 1/min; dt, min; phi, the cell's orientation, rad) and the cell's
    template ``base @ (M stretch)^T`` (base (N, 2), um; centred, A_0 and CSI_0 refreshed,
    as :meth:`Cell.set_template`).  One compiled pass (:func:`_carry_stretch`); returns the
    new stretch (2, 2).
    """
    L = np.ascontiguousarray(grad_v, dtype=float)
    if L.shape != (2, 2):
        raise ValueError(f"grad_v must be a 2x2 velocity gradient; got shape {L.shape}")
    new = np.empty((2, 2))
    xhat = np.empty(base.shape)
    a, p = _carry_stretch(np.ascontiguousarray(base, dtype=float),
                          np.ascontiguousarray(stretch, dtype=float), L, float(dt), float(phi),
                          new, xhat)
    cell._adopt_template(*_checked_measures(xhat, a, p))
    return new


@kernel
def _carry_stretch(base, stretch, L, dt, phi, new, xhat):
    """new = (I + dt B^T sym(L) B) stretch, xhat = base new^T centred; (area, perimeter)."""
    c, s = math.cos(phi), math.sin(phi)
    s00, s01, s11 = L[0, 0], 0.5 * (L[0, 1] + L[1, 0]), L[1, 1]
    # B^T S B with B = [[c, -s], [s, c]]
    m00 = 1.0 + dt * (c * c * s00 + 2.0 * c * s * s01 + s * s * s11)
    m01 = dt * (c * s * (s11 - s00) + (c * c - s * s) * s01)
    m11 = 1.0 + dt * (s * s * s00 - 2.0 * c * s * s01 + c * c * s11)
    for j in range(2):
        new[0, j] = m00 * stretch[0, j] + m01 * stretch[1, j]
        new[1, j] = m01 * stretch[0, j] + m11 * stretch[1, j]
    for k in range(base.shape[0]):
        bx, by = base[k, 0], base[k, 1]
        xhat[k, 0] = bx * new[0, 0] + by * new[0, 1]
        xhat[k, 1] = bx * new[1, 0] + by * new[1, 1]
    return _centre_in_place(xhat)


def carry_template(cell: Cell, grad_v, dt: float, phi: float | None = None) -> np.ndarray:
    """Carry the equilibrium template with the substrate's stretching (docs/model.md 1).

    The template lives in the tissue: in the lab frame its offsets B(phi) xhat_j become
    (I + dt S) B(phi) xhat_j with S = sym(grad v(x_c)) (1/min), the rotation part of
    grad v being left to the orientation fit.  In the cell's own frame this is

        xhat_j <- (I + dt B(phi)^T S B(phi)) xhat_j        (:func:`stretch_matrix`),

    which is docs/model.md's xhat_j <- (I + dt S) xhat_j for an unrotated cell (phi = 0) and
    stretches the right axes of a rotated one.  A_0 scales by det(I + dt S) and, with
    CSI_0, is refreshed.  A permanently contracted substrate (alpha > 0) thus leaves a
    permanently smaller equilibrium cell (Fig 7.9).

    Parameters
    ----------
    cell : Cell
        Updated in place.
    grad_v : array_like, shape (2, 2)
        Velocity gradient L_ik = d v_i / d x_k at the cell centre (1/min).
    dt : float
        Time step (min).
    phi : float, optional
        Cell orientation (rad); default the Eq 7.11 fit of the current nodes.

    Returns
    -------
    ndarray, shape (N, 2)
        The new template.
    """
    if phi is None:
        phi = geometry.orientation(cell.xhat, cell.nodes)
    carry_stretch(cell, cell.xhat, np.eye(2), grad_v, dt, phi)
    return cell.xhat
