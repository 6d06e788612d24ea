"""The microtube of Mak et al. (2013): a channel along x with a stepped width profile.

Thesis section 7.3.5 and MODEL.md sections 1-2.  The device is a large channel (LC,
15 um wide), a subnuclear barrier (SNB10: 3.3 um wide, 10 um long) and a second LC.
Its walls are the horizontal lines ``y = y_axis +- w(x)/2``; before ``x_start`` lies
the open reservoir the cell comes from and after ``x_end`` the open outlet, neither
with walls.

Wall rule (MODEL.md section 1, a decision of the project):

* a node is *in contact* when it lies in the channel (``x_start <= x <= x_end``) with
  ``|y - y_axis| >= w(x)/2`` (up to a small tolerance);
* the obstacle normal is ``n_ob = +-e_y`` (pointing from the channel axis into the
  nearer wall) and the tangent ``tau = e_x``;
* the vertical step faces where the width changes do **not** block nodes: a node whose
  step ends inside a narrower section is squeezed (clamped in y) to that section's
  width.  The same rule squeezes the nodes of a cell entering the channel mouth from
  the reservoir to the LC width.  Nearest-point projection onto the step faces is
  deliberately not used: with it a 9 um cell driven by beta_0 = 10 against springs
  E_c = 5 can never enter a 3.3 um gap.
* the walls hold the polygon's *edges*, not only its nodes (issue 13,
  :func:`hold_edges`): an edge whose end nodes are in the channel may still cross a
  section boundary farther from the axis than the narrower width allows, cutting the
  wall's corner (before this rule up to 6.3 um^2 of the cell lay inside the solid in
  ~35-45% of the frames of ``microtube_snb10.yaml``, seeds 1-4).  Such an edge is put on
  the corner by moving its end node on the *wider* side of the boundary towards the axis
  (the node inside the narrower section is held there by that section's walls and stays;
  the least-norm lever rule that moved both pushed it across the 3.3 um SNB onto the
  cell's far side, the polygon folded, and the cell sat out steps: SNB10 transit 17.7
  min instead of 14.2, 6 of 100 E_c = 1 samples jammed); the edge then rests on the
  corner ("corner-to-edge contact") and
  counts as a wall contact segment for the force of Eq 7.8 (:func:`wall_forces`,
  ``corner``) and, at its end nodes, for the friction of Eq 7.14 (:func:`constrain_step`,
  ``corner``).

Forces on the wall (Eq 7.8) follow the Hertz scaling of Eq 7.6-7.7; see
:func:`wall_forces`.

Friction (Eq 7.14), a decision of the project: ``|f_j|`` in
``dx_j -= min(1, mu_f |f_j|) (dx_j . tau) tau`` is **Q_m at node j, the repelling force
per unit membrane length** (kg/min^2, the units of the traction P of Eq 7.4;
:attr:`WallLoad.node_force`).  Eq 7.8 is the quadrature of a line force -Q_m n on the
contact part of the membrane, so the force "at" a membrane point x_j is the density Q_m n.  Three readings were measured on
``scenarios/microtube_snb10.yaml`` (chemotaxis; values over the contact nodes, N = 40):

====================================  =============  ==============  =================
|f_j|                                 LC (mean/max)  SNB (mean/max)  N = 80 vs N = 40
====================================  =============  ==============  =================
A  lumped point force Q_m dGamma_j    0.66 / 1.04    2.1 / 3.1       halves (1/N)
B  per-length force Q_m (chosen)      0.48 / 0.74    1.4 / 1.9       unchanged
C  node Hertz force (pi/4) d_j E*     4.9 / 7.5      24 / 34         unchanged
====================================  =============  ==============  =================

* A, the literal point force, scales with the segment length: with mu_f = 1 the mean
  speed wholly in the first LC is 4.15 um/min at N = 40 but 5.97 at N = 80 (3 seeds,
  substrate off) - the friction depends on the discretisation.  B gives 5.58 and 5.43.
* C makes mu_f |f_j| >= 1 in the SNB for mu_f >= ~0.04: the nodes on the barrier walls
  stop and the cell never leaves the SNB (0/3 seeds exit within 80 min at mu_f = 0.04
  and 0.06; at 0.03 the SNB passage takes 11.9 min instead of 6), which contradicts the
  thesis's Monte Carlo over mu_f ~ U(0.03, 0.06) in which cells transit.
* B is N-independent and makes the friction Amontons-Coulomb-like: the centre is slowed
  by ~(1/N) sum_contact mu_f Q_m = mu_f (Hertz total) / perimeter, independent of N and
  of the contact length.  At N = 40 it is 0.7 times A, so it keeps the thesis's magnitude.

With B the friction is weak in the thesis's range: on 10 paired seeds (default scenario,
substrate on) the transit (front entering the first LC to front at the exit) takes
13.57 / 13.62 / 13.73 / 13.88 / 14.83 min for mu_f = 0 / 0.03 / 0.06 / 0.1 / 0.3; every
pair is longer at 0.06 than at 0.03 (by +0.11 min on average), and the mean speed wholly
in the first LC goes from 7.67 (mu_f = 0) to 7.63 (0.03) and 7.30 um/min (0.3), inside the
thesis's 6-20 um/min.  The slowing in the SNB comes from the squeeze and the mobility
reduction (CSI/CSI_0 + A/A_0)/2 of Eq 7.12, not from friction (the SNB passage takes
about as long with mu_f = 0).

Units: um, min, kg.  Stress 1 kg/(um min^2) = 277.78 Pa (:data:`KPA_PER_STRESS_UNIT`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ._jit import kernel

__all__ = [
    "KPA_PER_STRESS_UNIT",
    "CONTACT_TOL",
    "Channel",
    "WallLoad",
    "in_contact",
    "wall_normal",
    "constrain_step",
    "clamp",
    "effective_modulus",
    "wall_forces",
    "hold_edges",
    "corner_segments",
    "edges_clear",
]

#: kPa per model stress unit: 1 kg/(um min^2) = 1 kg / (1e-6 m * 3600 s^2) = 277.78 Pa.
KPA_PER_STRESS_UNIT: float = 1.0 / (1.0e-6 * 3600.0) / 1000.0

#: Default contact tolerance (um): a node within this distance of a wall counts as
#: touching it (clamped nodes sit exactly on the wall up to rounding).
CONTACT_TOL: float = 1.0e-6

_SNB_FIELDS = ("lc_width", "snb_width", "snb_length", "lc_length_before", "lc_length_after")


@dataclass(frozen=True)
class Channel:
    """A straight channel along +x with a piecewise-constant width w(x).

    Default: the SNB10 device of Mak et al. 2013 as used in thesis section 7.3.5 -
    LC (``lc_length_before``) + SNB (``snb_length`` x ``snb_width``) + LC
    (``lc_length_after``), all ``lc_width`` wide.  The thesis does not state the LC
    lengths; the defaults here are 40 um before and 40 um after the barrier (a choice
    of this project, long enough for a R = 9 um cell to be fully inside an LC before
    and after the SNB).

    Parameters
    ----------
    x_start : float
        x of the channel entrance (um); for x < x_start is the reservoir (no walls).
    y_axis : float
        y of the channel's centre line (um).
    lc_width, snb_width : float
        Widths (um) of the large channel and of the subnuclear barrier.
    snb_length : float
        Barrier length (um) (10 for SNB10, 30 for SNB30, ...).
    lc_length_before, lc_length_after : float
        Lengths (um) of the LCs before and after the barrier (defaults 40, 40: not in the
        thesis, chosen here).
    sections : sequence of (length, width) pairs, optional
        A general profile, entrance to exit (um).  When given it *replaces* the SNB
        dimensions above, which must then be left at their defaults.  The "barrier"
        (``snb_start``, ``snb_end``) of a general profile is the first of its narrowest
        sections.

    Width convention at a section boundary: w takes the smaller of the two adjacent
    widths (the narrow section is a closed interval, e.g. the SNB is [s_0, s_1]), and the
    channel itself is the closed interval [x_start, x_end]; outside it w = inf.
    """

    x_start: float
    y_axis: float
    lc_width: float = 15.0
    snb_width: float = 3.3
    snb_length: float = 10.0
    lc_length_before: float = 40.0
    lc_length_after: float = 40.0
    sections: tuple[tuple[float, float], ...] | None = None
    _edges: np.ndarray = field(init=False, repr=False, compare=False)
    _widths: np.ndarray = field(init=False, repr=False, compare=False)
    _half_pad: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.sections is None:
            secs = (
                (float(self.lc_length_before), float(self.lc_width)),
                (float(self.snb_length), float(self.snb_width)),
                (float(self.lc_length_after), float(self.lc_width)),
            )
        else:
            defaults = {f.name: f.default for f in fields(self) if f.name in _SNB_FIELDS}
            changed = [k for k, v in defaults.items() if getattr(self, k) != v]
            if changed:
                raise ValueError(
                    "Channel: pass either `sections` or the SNB dimensions, not both "
                    f"(also given: {', '.join(changed)})"
                )
            secs = tuple((float(length), float(width)) for length, width in self.sections)
            if not secs:
                raise ValueError("Channel: `sections` must hold at least one (length, width)")
        lengths = np.array([s[0] for s in secs])
        widths = np.array([s[1] for s in secs])
        if np.any(~np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError(f"Channel: section lengths must be finite and > 0, got {lengths}")
        if np.any(~np.isfinite(widths)) or np.any(widths <= 0):
            raise ValueError(f"Channel: section widths must be finite and > 0, got {widths}")
        edges = float(self.x_start) + np.concatenate([[0.0], np.cumsum(lengths)])
        if self.sections is not None:
            object.__setattr__(self, "sections", secs)  # normalise lists to tuples
        object.__setattr__(self, "_edges", edges)
        object.__setattr__(self, "_widths", widths)
        # half widths padded with inf for the reservoir and the outlet (see `half_width`)
        object.__setattr__(self, "_half_pad", 0.5 * np.concatenate([[np.inf], widths, [np.inf]]))

    # ----------------------------------------------------------------- constructors
    @classmethod
    def snb(cls, length: float = 10.0, *, x_start: float = 0.0, y_axis: float = 0.0,
            **kwargs) -> "Channel":
        """LC + SNB of the given ``length`` (um) + LC: SNB10, SNB30, SNB50 ..."""
        return cls(x_start=x_start, y_axis=y_axis, snb_length=length, **kwargs)

    @classmethod
    def periodic(cls, n_barriers: int, *, x_start: float = 0.0, y_axis: float = 0.0,
                 lc_length: float = 40.0, snb_length: float = 10.0,
                 lc_width: float = 15.0, snb_width: float = 3.3) -> "Channel":
        """A periodic device LC, (SNB, LC) x n_barriers, as in Mak et al.'s chips (um)."""
        if n_barriers < 1:
            raise ValueError(f"Channel.periodic: n_barriers must be >= 1, got {n_barriers}")
        secs = [(lc_length, lc_width)] + [(snb_length, snb_width), (lc_length, lc_width)] * n_barriers
        return cls(x_start=x_start, y_axis=y_axis, sections=tuple(secs))

    # ----------------------------------------------------------------- geometry
    @property
    def profile(self) -> tuple[tuple[float, float], ...]:
        """The width profile as (length, width) sections (um), entrance to exit."""
        return tuple(zip(np.diff(self._edges).tolist(), self._widths.tolist()))

    @property
    def edges(self) -> np.ndarray:
        """Section boundaries x (um), shape (n_sections + 1,), from x_start to x_end."""
        return self._edges.copy()

    @property
    def widths(self) -> np.ndarray:
        """Section widths (um), shape (n_sections,)."""
        return self._widths.copy()

    @property
    def x_end(self) -> float:
        """x of the channel exit (um)."""
        return float(self._edges[-1])

    @property
    def length(self) -> float:
        """Total channel length (um)."""
        return float(self._edges[-1] - self._edges[0])

    @property
    def _barrier(self) -> int:
        return int(np.argmin(self._widths))  # first narrowest section

    @property
    def snb_start(self) -> float:
        """s_0: x where the (first narrowest) barrier begins (um)."""
        return float(self._edges[self._barrier])

    @property
    def snb_end(self) -> float:
        """s_1: x where the (first narrowest) barrier ends (um)."""
        return float(self._edges[self._barrier + 1])

    def contains(self, x) -> np.ndarray:
        """True where the x-coordinate lies in the channel, x_start <= x <= x_end."""
        x = np.asarray(x, dtype=float)
        return (x >= self._edges[0]) & (x <= self._edges[-1])

    def width(self, x) -> np.ndarray:
        """Channel width w(x) (um) at x-coordinates ``x`` (any shape); inf outside.

        At a section boundary the smaller adjacent width applies (closed narrow sections).
        """
        x = np.asarray(x, dtype=float)
        wpad = np.concatenate([[np.inf], self._widths, [np.inf]])
        right = np.searchsorted(self._edges, x, side="right")  # section [e_i, e_i+1)
        left = np.searchsorted(self._edges, x, side="left")    # section (e_i, e_i+1]
        w = np.minimum(wpad[right], wpad[left])
        return w if w.ndim else float(w)

    def half_width(self, x) -> np.ndarray:
        """w(x)/2 (um); inf outside the channel."""
        x = np.asarray(x, dtype=float)
        hpad = self._half_pad
        e = self._edges
        w = np.minimum(hpad[np.searchsorted(e, x, side="right")],
                       hpad[np.searchsorted(e, x, side="left")])
        return w if w.ndim else float(w)


# --------------------------------------------------------------------------- walls
def _norm(t: np.ndarray) -> np.ndarray:
    """Row norms of (n, 2) vectors (``np.linalg.norm(t, axis=1)``, same arithmetic)."""
    return np.sqrt(t[:, 0] * t[:, 0] + t[:, 1] * t[:, 1])


def _points(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"expected node positions of shape (n, 2), got {x.shape}")
    return x


def in_contact(channel: Channel, x, tol: float = CONTACT_TOL) -> np.ndarray:
    """Nodes touching a wall: in the channel and ``|y - y_axis| >= w(x)/2 - tol``.

    x : (n, 2) node positions (um); tol (um).  Returns bool (n,).  Nodes in the reservoir
    or past the exit never touch (no walls there).
    """
    x = _points(x)
    return _in_contact(channel, x[:, 0], x[:, 1], tol)


def _in_contact(channel: Channel, x: np.ndarray, y: np.ndarray, tol: float) -> np.ndarray:
    # outside [x_start, x_end] the half width is inf, so the comparison is False there:
    # the channel test is implied
    return np.abs(y - channel.y_axis) >= channel.half_width(x) - tol


def wall_normal(channel: Channel, x) -> np.ndarray:
    """Outward obstacle normal n_ob (Eq 7.13) of the nearer wall: +e_y above the axis,
    -e_y below (on the axis, +e_y).  x : (n, 2) um.  Returns (n, 2)."""
    x = _points(x)
    n = np.zeros_like(x)
    n[:, 1] = np.where(x[:, 1] >= channel.y_axis, 1.0, -1.0)
    return n


def clamp(channel: Channel, x) -> np.ndarray:
    """Put nodes that lie inside a wall back on it: for nodes in the channel,
    y <- clip(y, y_axis - w(x)/2, y_axis + w(x)/2).  x : (n, 2) um.  Returns a copy."""
    x = _points(x).copy()
    hw = channel.half_width(x[:, 0])
    inside = channel.contains(x[:, 0])
    y = np.clip(x[:, 1], channel.y_axis - hw, channel.y_axis + hw)
    x[:, 1] = np.where(inside, y, x[:, 1])
    return x


def constrain_step(channel: Channel, x, dx, forces_mag, mu_f,
                   tol: float = CONTACT_TOL, corner=None) -> np.ndarray:
    """Apply the microtube wall to one Euler-Maruyama step (Eq 7.13-7.14, MODEL.md s.1).

    For nodes in contact with a wall at the start of the step (:func:`in_contact`):

    1. Eq 7.13: remove the normal component of dx when it points into the wall,
       dx <- dx - (dx . n_ob) n_ob if dx . n_ob > 0 (motion away from the wall is kept);
    2. Eq 7.14: friction, dx <- dx - min(1, mu_f |f_j|) (dx . tau) tau, tau = e_x.

    Then every node whose end point x + dx lies in the channel is clamped to
    |y - y_axis| <= w(x_new)/2, the width at its *new* x: a node crossing into a narrower
    section, or from the reservoir into the mouth, is squeezed, never blocked in x.
    Nodes whose end point is in the reservoir or past the exit move freely.

    Parameters
    ----------
    channel : Channel
    x : (n, 2) array
        Node positions at the start of the step (um).
    dx : (n, 2) array
        Unconstrained displacements (um).
    forces_mag : (n,) array or float
        |f_j|, the node's repelling force on the wall per unit membrane length
        (kg/min^2, like the traction P): :attr:`WallLoad.node_force` (the module
        docstring says why the per-length force and not the lumped point force).
    mu_f : float or (n,) array
        Friction coefficient (thesis Table 7.1: 0.03).
    tol : float
        Contact tolerance (um).
    corner : (n,) bool array, optional
        Segments j (nodes j, j+1) resting on a wall corner at the start of the step
        (:func:`hold_edges`).  Their end nodes feel the friction of Eq 7.14 (the wall
        touches the membrane between them); Eq 7.13 is not applied to them (they are off
        the wall, the corner holds the edge, and :func:`hold_edges` keeps it so).

    Returns
    -------
    (n, 2) array
        The constrained displacement; x + result never lies inside a wall (its
        edges may still cut a corner: :func:`hold_edges` takes care of those).

    One compiled pass over the nodes (:func:`_constrain_kernel`), with the arithmetic of
    the numpy statement :func:`_constrain_step_reference`.
    """
    x = np.ascontiguousarray(_points(x))
    dx = np.array(dx, dtype=float, order="C")
    if dx.shape != x.shape:
        raise ValueError(f"dx shape {dx.shape} differs from x shape {x.shape}")
    n = x.shape[0]
    _constrain_kernel(x, dx, _per_node(forces_mag, n, "forces_mag"), _per_node(mu_f, n, "mu_f"),
                      float(channel.y_axis), float(tol), channel._edges, channel._half_pad,
                      _corner_mask(corner, n))
    return dx


def _per_node(a, n: int, name: str) -> np.ndarray:
    """``a`` (a scalar or an array broadcastable to (n,)) as a contiguous float array of
    length 1 or n, for a kernel that reads entry ``j`` or entry 0."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 0:
        return a.reshape(1)
    if a.ndim == 1 and (a.shape[0] == 1 or a.shape[0] == n):
        return np.ascontiguousarray(a)
    raise ValueError(f"{name} of shape {a.shape} does not broadcast to the {n} nodes")


def _constrain_step_reference(channel: Channel, x, dx, forces_mag, mu_f,
                              tol: float = CONTACT_TOL, corner=None) -> np.ndarray:
    """:func:`constrain_step` in numpy (Eq 7.13-7.14): the oracle of the kernel's tests."""
    x = _points(x)
    dx = np.array(dx, dtype=float)
    if dx.shape != x.shape:
        raise ValueError(f"dx shape {dx.shape} differs from x shape {x.shape}")
    x0, y0 = x[:, 0], x[:, 1]
    contact = _in_contact(channel, x0, y0, tol)
    # n_ob = (0, +-1) (wall_normal): dx . n_ob = +-dx_y, and removing (dx . n_ob) n_ob where
    # it points into the wall changes dx_y only
    sign = np.where(y0 >= channel.y_axis, 1.0, -1.0)
    dn = dx[:, 1] * sign
    dx[:, 1] -= np.where(contact & (dn > 0.0), dn, 0.0) * sign
    damp = np.minimum(1.0, np.asarray(mu_f, dtype=float) * np.abs(np.asarray(forces_mag, dtype=float)))
    seg = _corner_mask(corner, x.shape[0])
    rubbing = contact | seg | np.concatenate((seg[-1:], seg[:-1]))   # segments j and j-1
    dx[:, 0] -= np.where(rubbing, damp, 0.0) * dx[:, 0]
    x_new = x0 + dx[:, 0]
    hw = channel.half_width(x_new)
    y_new = y0 + dx[:, 1]
    y_clamped = np.minimum(np.maximum(y_new, channel.y_axis - hw), channel.y_axis + hw)
    e = channel._edges
    dx[:, 1] = np.where((x_new >= e[0]) & (x_new <= e[-1]), y_clamped - y0, dx[:, 1])
    return dx


# --------------------------------------------------------------------------- forces
def effective_modulus(E_c: float, nu_c: float, E_wall: float = np.inf,
                      nu_wall: float = 0.5) -> float:
    """Hertz contact modulus E* (Eq 7.6): 1/E* = (1-nu_c^2)/E_c + (1-nu_w^2)/E_w.

    A rigid wall (E_wall = inf, the default) gives E* = E_c / (1 - nu_c^2).  Moduli in
    kg/(um min^2); nu_wall (default 0.5, incompressible PDMS) matters only for finite E_wall.
    """
    compliance = (1.0 - nu_c**2) / E_c
    if np.isfinite(E_wall):
        compliance += (1.0 - nu_wall**2) / E_wall
    return float(1.0 / compliance)


@dataclass(frozen=True, eq=False)
class WallLoad:
    """Repelling forces of one cell on the microtube walls (Eq 7.8).

    Attributes
    ----------
    segments : (m,) int
        Contact segments j (joining nodes j and j+1 mod N).
    points : (m, 2)
        Their midpoints m_j (um): where the point forces act.
    forces : (m, 2)
        Point forces -Q_m n_j dGamma_j on the wall/substrate (kg um/min^2); n_j is the
        inward cell normal, so they push outwards, into the wall.
    node_contact : (N,) bool
        Nodes in contact (:func:`in_contact`).
    compression : (N,) float
        d_j = max(0, |B xhat_j| - |x_j - x_c|) (um), for every node.
    node_force : (N,) float
        |f_j| of the friction rule Eq 7.14 (kg/min^2, like P): the repelling force per
        unit membrane length Q_m at node j, the mean of its two adjacent segments' Q_m
        (0 on segments out of contact).  Independent of N; see :func:`wall_forces` for
        why this and not the lumped point force.
    node_force_lumped : (N,) float
        The point forces lumped to the nodes (kg um/min^2): half of each adjacent contact
        segment's |force|; sums to ``total_force``.  Scales with the segment length, 1/N.
    contact_length : float
        |l_m|, total length of the contact segments, both walls (um).
    contact_length_sides : (2,) float
        Contact length on the lower and the upper wall (um).
    total_force : float
        Sum of |forces| (kg um/min^2).
    d_max : float
        Largest compression among the contact nodes (um); 0 without contact.
    e_star : float
        E* used (kg/(um min^2)).
    pressure : float
        Hertz stress scale (pi/4) d_max E* in kPa.
    """

    segments: np.ndarray
    points: np.ndarray
    forces: np.ndarray
    node_contact: np.ndarray
    compression: np.ndarray
    node_force: np.ndarray
    node_force_lumped: np.ndarray
    contact_length: float
    contact_length_sides: np.ndarray
    total_force: float
    d_max: float
    e_star: float
    pressure: float


def wall_forces(channel: Channel, nodes, xhat_rot, centre, E_c: float, nu_c: float,
                E_wall: float = np.inf, nu_wall: float = 0.5,
                tol: float = CONTACT_TOL, corner=None) -> WallLoad:
    """Repelling point forces of a cell on the channel walls (Eq 7.6-7.8, MODEL.md s.2).

    On every contact segment j the cell pushes the wall with the point force
    ``-Q_m n_j dGamma_j`` at the segment midpoint m_j, where

        Q_m = (pi/4) d_j E* / |l_m|,
        d_j = |B(phi) xhat_j| - |x_j - x_c|   (node compression, clipped at 0),

    n_j the inward unit normal, dGamma_j the segment length and E* from
    :func:`effective_modulus`.  Choices made here (the thesis leaves them open):

    * a segment is in contact when *either* of its end nodes is (so a single touching
      node already transmits force), or when it rests on a wall corner (``corner``, from
      :func:`hold_edges`: corner-to-edge contact), and its d is the mean of its two end
      nodes' d;
    * |l_m| is taken per wall: the contact segments are split by the side of the axis
      their midpoint lies on, and each wall's segments share that wall's length.  Each
      wall then carries the Hertz total (pi/4) <d> E* with <d> the length-weighted mean
      compression of its segments, as a cell squeezed between two walls has two contacts.
    * the reported pressure is (pi/4) d_max E* (kPa) with d_max the largest compression
      among the contact nodes.

    Parameters
    ----------
    channel : Channel
    nodes : (N, 2) array
        Cell boundary nodes x_j, counter-clockwise (orientation is checked; a clockwise
        polygon is handled too) (um).
    xhat_rot : (N, 2) array
        B(phi) xhat_j: the equilibrium offsets in the current orientation (um).
    centre : (2,) array
        Cell centre x_c (um).
    E_c, nu_c : float
        Cell Young's modulus (kg/(um min^2)) and Poisson ratio.
    E_wall, nu_wall : float
        Wall modulus (default inf, rigid) and Poisson ratio.
    tol : float
        Contact tolerance (um).
    corner : (N,) bool array, optional
        Segments resting on a wall corner (:func:`hold_edges`); default none.

    One compiled pass over the nodes and segments (:func:`_wall_kernel`), with the
    arithmetic of the numpy statement :func:`_wall_forces_reference` (its sums in numpy's
    pairwise order).
    """
    x = _points(nodes)
    xh = _points(xhat_rot)
    if xh.shape != x.shape:
        raise ValueError(f"xhat_rot shape {xh.shape} differs from nodes shape {x.shape}")
    xc = np.asarray(centre, dtype=float).reshape(2)
    e_star = effective_modulus(E_c, nu_c, E_wall, nu_wall)

    corner = _corner_mask(corner, x.shape[0])
    (segs, points, forces, contact, d, density, lumped, l_lower, l_upper, total,
     d_max) = _wall_kernel(np.ascontiguousarray(x), np.ascontiguousarray(xh), float(xc[0]),
                           float(xc[1]), e_star, float(channel.y_axis), float(tol),
                           channel._edges, channel._half_pad, corner)
    return _wall_load(segs, points, forces, contact, d, density, lumped, l_lower, l_upper,
                      total, d_max, e_star)


def _corner_mask(corner, n: int) -> np.ndarray:
    """The corner-segment mask as a contiguous bool array of length n (False if None)."""
    if corner is None:
        return np.zeros(n, dtype=np.bool_)
    corner = np.ascontiguousarray(corner, dtype=np.bool_)
    if corner.shape != (n,):
        raise ValueError(f"corner mask of shape {corner.shape}, expected ({n},)")
    return corner


def _wall_load(segs, points, forces, contact, d, density, lumped, l_lower: float,
               l_upper: float, total: float, d_max: float, e_star: float) -> WallLoad:
    """The WallLoad of the per-segment and per-node arrays and the sums (both paths)."""
    return WallLoad(
        segments=segs,
        points=points,
        forces=forces,
        node_contact=contact,
        compression=d,
        node_force=density,
        node_force_lumped=lumped,
        contact_length=l_lower + l_upper,
        contact_length_sides=np.array([l_lower, l_upper]),
        total_force=total,
        d_max=d_max,
        e_star=e_star,
        pressure=0.25 * np.pi * d_max * e_star * KPA_PER_STRESS_UNIT,
    )


def _wall_forces_reference(channel: Channel, nodes, xhat_rot, centre, E_c: float, nu_c: float,
                           E_wall: float = np.inf, nu_wall: float = 0.5,
                           tol: float = CONTACT_TOL, corner=None) -> WallLoad:
    """:func:`wall_forces` in numpy (Eq 7.6-7.8): the oracle of the kernel's tests."""
    x = _points(nodes)
    xh = _points(xhat_rot)
    if xh.shape != x.shape:
        raise ValueError(f"xhat_rot shape {xh.shape} differs from nodes shape {x.shape}")
    xc = np.asarray(centre, dtype=float).reshape(2)
    e_star = effective_modulus(E_c, nu_c, E_wall, nu_wall)

    d = np.maximum(0.0, _norm(xh) - _norm(x - xc))
    contact = _in_contact(channel, x[:, 0], x[:, 1], tol)

    x_next = np.concatenate((x[1:], x[:1]))            # x_{j+1 mod N}
    tvec = x_next - x
    seg_len = _norm(tvec)
    mid = 0.5 * (x + x_next)
    signed_area = 0.5 * np.sum(x[:, 0] * x_next[:, 1] - x_next[:, 0] * x[:, 1])
    orient = 1.0 if signed_area >= 0.0 else -1.0
    inward = np.empty_like(tvec)
    inward[:, 0] = -tvec[:, 1]
    inward[:, 1] = tvec[:, 0]
    inward *= orient
    inward = np.divide(inward, seg_len[:, None], out=np.zeros_like(inward),
                       where=seg_len[:, None] > 0.0)

    seg_contact = (contact | np.concatenate((contact[1:], contact[:1]))
                   | _corner_mask(corner, x.shape[0]))
    d_seg = 0.5 * (d + np.concatenate((d[1:], d[:1])))
    upper = mid[:, 1] >= channel.y_axis
    l_lower = float(np.sum(seg_len[seg_contact & ~upper]))
    l_upper = float(np.sum(seg_len[seg_contact & upper]))
    l_side = np.where(upper, l_upper, l_lower)
    q = np.divide(0.25 * np.pi * d_seg * e_star, l_side, out=np.zeros_like(d_seg),
                  where=seg_contact & (l_side > 0.0))
    mag = q * seg_len                                   # |force| per segment
    lumped = 0.5 * (mag + np.concatenate((mag[-1:], mag[:-1])))  # segments j-1 and j share node j
    density = 0.5 * (q + np.concatenate((q[-1:], q[:-1])))       # Q_m at node j (friction, Eq 7.14)
    d_max = float(np.max(d[contact])) if contact.any() else 0.0

    segs = np.flatnonzero(seg_contact)
    return _wall_load(segs, mid[segs], -(mag[segs])[:, None] * inward[segs], contact, d,
                      density, lumped, l_lower, l_upper, float(np.sum(mag)), d_max, e_star)


# --------------------------------------------------------------------------- kernels
# Plain loops with the arithmetic of the numpy references above, operation for operation
# (numba does not contract a*b + c into an FMA without fastmath), so the results agree
# bit for bit (tests/test_channel_kernels.py).  ``_maximum``/``_minimum`` are
# np.maximum/np.minimum (NaN propagates; of two equal values the second is returned) and
# ``_sum`` is np.sum's pairwise summation, so even the sign of a near-zero polygon area
# (the orientation) and the sums |l_m| and the total force are numpy's.

@kernel
def _maximum(a, b):
    return a if (a > b or a != a) else b


@kernel
def _minimum(a, b):
    return a if (a < b or a != a) else b


@kernel
def _pairwise_block(a, lo, n):
    # numpy's pairwise_sum on a[lo:lo + n], n <= 128: < 8 terms in order, else 8
    # interleaved partial sums combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    # and then the remainder in order
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        k = lo + i
        r0 += a[k]
        r1 += a[k + 1]
        r2 += a[k + 2]
        r3 += a[k + 3]
        r4 += a[k + 4]
        r5 += a[k + 5]
        r6 += a[k + 6]
        r7 += a[k + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@kernel
def _sum(a, n):
    """np.sum(a[:n]) bit for bit: numpy's pairwise summation (runs longer than 128 split
    at a multiple of 8 near the half, recursively), added to the identity 0.0.

    The recursion is unrolled onto an explicit stack: numba's on-disk cache crashes on
    recursive functions (numba issue #6061).
    """
    if n <= 128:
        return 0.0 + _pairwise_block(a, 0, n)
    los = np.empty(256, dtype=np.int64)     # pending runs (lo, length, children pushed?)
    lens = np.empty(256, dtype=np.int64)
    split = np.empty(256, dtype=np.bool_)
    vals = np.empty(256)                    # sums of finished runs, left below right
    top = 0
    nv = 0
    los[0] = 0
    lens[0] = n
    split[0] = False
    while top >= 0:
        lo = los[top]
        m = lens[top]
        if m <= 128:
            vals[nv] = _pairwise_block(a, lo, m)
            nv += 1
            top -= 1
        elif split[top]:                    # both halves done: left + right
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
        else:
            h = m // 2
            h -= h % 8
            split[top] = True
            los[top + 1] = lo + h           # right half, done second
            lens[top + 1] = m - h
            split[top + 1] = False
            los[top + 2] = lo               # left half, done first
            lens[top + 2] = h
            split[top + 2] = False
            top += 2
    return 0.0 + vals[0]


@kernel
def _half_width_at(x, edges, half_pad):
    """:meth:`Channel.half_width` at one x: min(half_pad[right], half_pad[left]) with
    right/left = np.searchsorted(edges, x, side="right"/"left") (NaN sorts last)."""
    ne = edges.shape[0]
    if x != x:
        return half_pad[ne]
    lo, hi = 0, ne                 # left: the number of edges < x
    while lo < hi:
        mid = (lo + hi) >> 1
        if edges[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    left = lo
    hi = ne                        # right: the number of edges <= x
    while lo < hi:
        mid = (lo + hi) >> 1
        if edges[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return _minimum(half_pad[lo], half_pad[left])


@kernel
def _constrain_kernel(x, dx, forces_mag, mu_f, y_axis, tol, edges, half_pad, corner):
    """:func:`_constrain_step_reference` in one pass; ``dx`` (n, 2) is overwritten with
    the result.  forces_mag, mu_f : length 1 (one value for all nodes) or n."""
    n = x.shape[0]
    f_step = 1 if forces_mag.shape[0] > 1 else 0
    mu_step = 1 if mu_f.shape[0] > 1 else 0
    x_lo = edges[0]
    x_hi = edges[edges.shape[0] - 1]
    for j in range(n):
        x0 = x[j, 0]
        y0 = x[j, 1]
        contact = abs(y0 - y_axis) >= _half_width_at(x0, edges, half_pad) - tol
        sign = 1.0 if y0 >= y_axis else -1.0
        dn = dx[j, 1] * sign
        dy = dx[j, 1] - (dn if (contact and dn > 0.0) else 0.0) * sign          # Eq 7.13
        damp = _minimum(1.0, mu_f[j * mu_step] * abs(forces_mag[j * f_step]))
        rubbing = contact or corner[j] or corner[j - 1 if j > 0 else n - 1]
        ddx = dx[j, 0] - (damp if rubbing else 0.0) * dx[j, 0]                  # Eq 7.14
        x_new = x0 + ddx
        if x_new >= x_lo and x_new <= x_hi:                 # squeeze to the new width
            hw = _half_width_at(x_new, edges, half_pad)
            y_new = y0 + dy
            dy = _minimum(_maximum(y_new, y_axis - hw), y_axis + hw) - y0
        dx[j, 0] = ddx
        dx[j, 1] = dy


@kernel
def _wall_kernel(x, xhat_rot, xc0, xc1, e_star, y_axis, tol, edges, half_pad, corner):
    """:func:`_wall_forces_reference` in three passes over the N nodes/segments.

    Returns (segments, points, forces, node_contact, compression, node_force,
    node_force_lumped, l_lower, l_upper, total_force, d_max), as in :class:`WallLoad`.
    """
    n = x.shape[0]
    d = np.empty(n)
    contact = np.empty(n, dtype=np.bool_)
    seg_len = np.empty(n)
    seg_contact = np.empty(n, dtype=np.bool_)
    upper = np.empty(n, dtype=np.bool_)
    buf = np.empty(n)
    d_max = 0.0
    touching = False
    for j in range(n):             # nodes: compression, contact, d_max; area terms
        k = j + 1 if j + 1 < n else 0
        a = np.sqrt(xhat_rot[j, 0] * xhat_rot[j, 0] + xhat_rot[j, 1] * xhat_rot[j, 1])
        rx = x[j, 0] - xc0
        ry = x[j, 1] - xc1
        d[j] = _maximum(0.0, a - np.sqrt(rx * rx + ry * ry))
        c = abs(x[j, 1] - y_axis) >= _half_width_at(x[j, 0], edges, half_pad) - tol
        contact[j] = c
        if c:
            d_max = _maximum(d_max, d[j]) if touching else d[j]
            touching = True
        buf[j] = x[j, 0] * x[k, 1] - x[k, 0] * x[j, 1]
    orient = 1.0 if 0.5 * _sum(buf, n) >= 0.0 else -1.0
    m = 0
    for j in range(n):             # segments j -> j+1: length, contact, side
        k = j + 1 if j + 1 < n else 0
        tx = x[k, 0] - x[j, 0]
        ty = x[k, 1] - x[j, 1]
        seg_len[j] = np.sqrt(tx * tx + ty * ty)
        seg_contact[j] = contact[j] or contact[k] or corner[j]
        upper[j] = 0.5 * (x[j, 1] + x[k, 1]) >= y_axis
        if seg_contact[j]:
            m += 1
    nb = 0                         # |l_m| of each wall: np.sum over the compacted lengths
    for j in range(n):
        if seg_contact[j] and not upper[j]:
            buf[nb] = seg_len[j]
            nb += 1
    l_lower = _sum(buf, nb)
    nb = 0
    for j in range(n):
        if seg_contact[j] and upper[j]:
            buf[nb] = seg_len[j]
            nb += 1
    l_upper = _sum(buf, nb)
    q = np.empty(n)
    mag = np.empty(n)
    segs = np.empty(m, dtype=np.int64)
    points = np.empty((m, 2))
    forces = np.empty((m, 2))
    i = 0
    for j in range(n):             # Q_m (Eq 7.7), |force| and the contact segments' forces
        k = j + 1 if j + 1 < n else 0
        l_side = l_upper if upper[j] else l_lower
        if seg_contact[j] and l_side > 0.0:
            q[j] = 0.25 * np.pi * (0.5 * (d[j] + d[k])) * e_star / l_side
        else:
            q[j] = 0.0
        mag[j] = q[j] * seg_len[j]
        if seg_contact[j]:
            segs[i] = j
            points[i, 0] = 0.5 * (x[j, 0] + x[k, 0])
            points[i, 1] = 0.5 * (x[j, 1] + x[k, 1])
            length = seg_len[j]
            if length > 0.0:       # inward unit normal n_j
                nx = (-(x[k, 1] - x[j, 1]) * orient) / length
                ny = ((x[k, 0] - x[j, 0]) * orient) / length
            else:
                nx = 0.0
                ny = 0.0
            forces[i, 0] = -mag[j] * nx                                          # Eq 7.8
            forces[i, 1] = -mag[j] * ny
            i += 1
    total = _sum(mag, n)
    density = np.empty(n)
    lumped = np.empty(n)
    for j in range(n):             # node j shares segments j-1 and j
        h = j - 1 if j > 0 else n - 1
        lumped[j] = 0.5 * (mag[j] + mag[h])
        density[j] = 0.5 * (q[j] + q[h])
    return (segs, points, forces, contact, d, density, lumped, l_lower, l_upper, total,
            d_max)


# --------------------------------------------------------------------------- edges on the walls
def hold_edges(channel: Channel, x, max_sweeps: int = 64,
               tol: float = CONTACT_TOL) -> tuple[np.ndarray, np.ndarray, bool]:
    """Keep a polygon's *edges*, not only its nodes, out of the wall solids (MODEL.md s.1).

    The free region at abscissa x is the interval |y - y_axis| <= w(x)/2, w piecewise
    constant between the section boundaries x_k (inf outside the channel).  With both
    end nodes of an edge (a, b) in it (:func:`clamp`), the edge lies in it unless it
    crosses a boundary x_k strictly between x_a and x_b farther than h_k =
    min(w_left, w_right)/2 from the axis: it cuts the wall corner there.  A cut by delta
    at parameter s along the edge (s = 0 at a) is removed exactly by moving the end node
    on the wider side of x_k towards the axis (along the wall normal -n_ob = -+e_y),

        d_b = delta / s   (a in the narrower section),   d_a = delta / (1 - s)   (b in it),

    which pivots the edge about the narrower-section node onto the corner
    ("corner-to-edge contact").  The node in the narrower section stays: that section's
    walls hold it, and moving it towards the axis (the least-norm lever rule d_a = delta
    (1 - s)/q, d_b = delta s/q, q = (1 - s)^2 + s^2, measured and rejected) pushes it
    across a gap a few um wide into the cell's own far side, so the polygon folds and
    the whole cell must sit the step out.  Each moved node is clamped into its own
    section's interval again, and the sweep over the edges is repeated until no edge
    cuts a corner.

    Parameters
    ----------
    x : (N, 2) array
        Polygon nodes (um), each in the free region.
    max_sweeps : int
        Sweeps over the edges before giving up.

    Returns
    -------
    (x_new (N, 2), corner (N,) bool, held)
        The moved nodes; the segments j (nodes j, j+1) that rest on a corner (within
        ``tol`` of it, or moved onto it), which count as wall contact for Eq 7.8/7.14;
        and whether every edge is clear of the walls (False only if ``max_sweeps`` did
        not suffice: the caller then must not accept x_new).
    """
    x = np.array(_points(x), dtype=float, order="C")
    corner = np.zeros(x.shape[0], dtype=np.bool_)
    held = _hold_edges_kernel(x, corner, float(channel.y_axis), float(tol), channel._edges,
                              channel._half_pad, int(max_sweeps))
    return x, corner, bool(held)


def corner_segments(channel: Channel, x, tol: float = CONTACT_TOL) -> np.ndarray:
    """Segments j (nodes j, j+1) of polygon x (N, 2) that cross a section boundary within
    ``tol`` (um) of its wall corner or beyond it: bool (N,)."""
    x = np.ascontiguousarray(_points(x), dtype=float)
    corner = np.zeros(x.shape[0], dtype=np.bool_)
    _corner_scan(x, corner, float(channel.y_axis), float(tol), channel._edges,
                 channel._half_pad)
    return corner


def edges_clear(channel: Channel, x, tol: float = 1e-9) -> bool:
    """True if every node and every edge of polygon x (N, 2) lies in the free region
    (up to ``tol`` um): no part of the polygon inside a wall solid."""
    x = np.ascontiguousarray(_points(x), dtype=float)
    return bool(_edges_clear_kernel(x, float(channel.y_axis), float(tol), channel._edges,
                                    channel._half_pad))


@kernel
def _cut(x, j, k, y_axis, edges, half_pad):
    """Deepest corner cut of edge j -> k: (delta > 0 or 0, s, sign of the wall side)."""
    xa = x[j, 0]
    xb = x[k, 0]
    lo = xa if xa < xb else xb
    hi = xb if xa < xb else xa
    best = 0.0
    best_s = 0.0
    best_sign = 0.0
    best_left = 0.0
    if hi <= lo:
        return best, best_s, best_sign, best_left
    ne = edges.shape[0]
    for m in range(ne):
        e = edges[m]
        if e <= lo or e >= hi:
            continue
        h = _minimum(half_pad[m], half_pad[m + 1])
        s = (e - xa) / (xb - xa)
        r = (x[j, 1] + s * (x[k, 1] - x[j, 1])) - y_axis
        cut = abs(r) - h
        if cut > best:
            best = cut
            best_s = s
            best_sign = 1.0 if r > 0.0 else -1.0
            best_left = 1.0 if half_pad[m] < half_pad[m + 1] else 0.0
    return best, best_s, best_sign, best_left


@kernel
def _clamp_node(x, j, y_axis, edges, half_pad):
    hw = _half_width_at(x[j, 0], edges, half_pad)
    x[j, 1] = _minimum(_maximum(x[j, 1], y_axis - hw), y_axis + hw)


@kernel
def _hold_edges_kernel(x, corner, y_axis, tol, edges, half_pad, max_sweeps):
    """:func:`hold_edges` in place on x (N, 2); corner (N,) is set; returns held."""
    n = x.shape[0]
    for sweep in range(max_sweeps):
        moved = False
        for j in range(n):
            k = j + 1 if j + 1 < n else 0
            delta, s, sign, left = _cut(x, j, k, y_axis, edges, half_pad)
            if delta > 0.0:
                # the node in the narrower section is held there by its walls: the node
                # on the wide side, which has room, takes the corner contact
                j_narrow = (x[j, 0] < x[k, 0]) == (left > 0.5)
                if j_narrow:
                    x[k, 1] -= sign * delta / s
                else:
                    x[j, 1] -= sign * delta / (1.0 - s)
                _clamp_node(x, j, y_axis, edges, half_pad)
                _clamp_node(x, k, y_axis, edges, half_pad)
                corner[j] = True
                moved = True
        if not moved:
            break
    _corner_scan(x, corner, y_axis, tol, edges, half_pad)
    for j in range(n):
        k = j + 1 if j + 1 < n else 0
        delta, s, sign, left = _cut(x, j, k, y_axis, edges, half_pad)
        if delta > 1e-9:
            return False
    return True


@kernel
def _corner_scan(x, corner, y_axis, tol, edges, half_pad):
    """Mark the segments within tol of a corner (or cutting it)."""
    n = x.shape[0]
    for j in range(n):
        k = j + 1 if j + 1 < n else 0
        delta, s, sign, _ = _cut(x, j, k, y_axis, edges, half_pad)
        if delta > 0.0:
            corner[j] = True
            continue
        xa = x[j, 0]
        xb = x[k, 0]
        lo = xa if xa < xb else xb
        hi = xb if xa < xb else xa
        if hi <= lo:
            continue
        for m in range(edges.shape[0]):
            e = edges[m]
            if e <= lo or e >= hi:
                continue
            h = _minimum(half_pad[m], half_pad[m + 1])
            s = (e - xa) / (xb - xa)
            r = (x[j, 1] + s * (x[k, 1] - x[j, 1])) - y_axis
            if abs(r) >= h - tol:
                corner[j] = True


@kernel
def _edges_clear_kernel(x, y_axis, tol, edges, half_pad):
    n = x.shape[0]
    for j in range(n):
        if abs(x[j, 1] - y_axis) > _half_width_at(x[j, 0], edges, half_pad) + tol:
            return False
        k = j + 1 if j + 1 < n else 0
        delta, s, sign, _ = _cut(x, j, k, y_axis, edges, half_pad)
        if delta > tol:
            return False
    return True
