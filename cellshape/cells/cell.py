"""Cell state: the spring-boundary cell and its template (thesis section 7.2.3; docs/model.md 1).

A cell is a polygon of N boundary nodes (um), held to an equilibrium template xhat by
springs from its centre x_c (the node mean).  :class:`Cell` holds the nodes, the
template (stored centred, read-only, with its area A_0 and shape index CSI_0) and the
parameters of Eq 7.6 and 7.12: E_c, the cell elasticity (in Eq 7.12 a relaxation rate in
1/min, in the Hertz law of Eq 7.6 the Young's modulus, Table 7.1: 5 kg/(um min^2)),
nu_c, mu_m and the optional area stiffness k_A.

Here too: the cell's frame (x_c, the orientation phi of Eq 7.11 and B(phi) xhat,
:func:`frame`) and the template carried by the tissue's stretching
(:func:`stretch_matrix`, :func:`carry_stretch`, :func:`carry_template`).  The node step
of Eq 7.12 is :mod:`cellshape.cells.spring`, the active rate :mod:`cellshape.cells.motility`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import polygon as geometry
from ..params import model as _params
from ..geometry.polygon import _area_perimeter, _centre_orientation, _node_mean, _rotate
from .motility import (Chemotaxis, FixedVelocity, active_chemotaxis, active_rate,
                       active_velocity, mobility, shape_factor)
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
    "frame",
    "stretch_matrix",
    "carry_template",
    "carry_stretch",
]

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
def _frame(x, xhat, centre, rotated):
    cx, cy, phi = _centre_orientation(x, xhat)
    cs = math.cos(phi)
    sn = math.sin(phi)
    for j in range(x.shape[0]):
        rotated[j, 0], rotated[j, 1] = _rotate(cs, sn, xhat[j, 0], xhat[j, 1])
    centre[0] = cx
    centre[1] = cy
    return phi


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
