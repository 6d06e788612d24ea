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
                   tol: float = CONTACT_TOL) -> np.ndarray:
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

    Returns
    -------
    (n, 2) array
        The constrained displacement; x + result never lies inside a wall.
    """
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
    dx[:, 0] -= np.where(contact, damp, 0.0) * dx[:, 0]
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
                tol: float = CONTACT_TOL) -> WallLoad:
    """Repelling point forces of a cell on the channel walls (Eq 7.6-7.8, MODEL.md s.2).

    On every contact segment j the cell pushes the wall with the point force
    ``-Q_m n_j dGamma_j`` at the segment midpoint m_j, where

        Q_m = (pi/4) d_j E* / |l_m|,
        d_j = |B(phi) xhat_j| - |x_j - x_c|   (node compression, clipped at 0),

    n_j the inward unit normal, dGamma_j the segment length and E* from
    :func:`effective_modulus`.  Choices made here (the thesis leaves them open):

    * a segment is in contact when *either* of its end nodes is (so a single touching
      node already transmits force), and its d is the mean of its two end nodes' d;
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
    """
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

    seg_contact = contact | np.concatenate((contact[1:], contact[:1]))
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
    return WallLoad(
        segments=segs,
        points=mid[segs],
        forces=-(mag[segs])[:, None] * inward[segs],
        node_contact=contact,
        compression=d,
        node_force=density,
        node_force_lumped=lumped,
        contact_length=l_lower + l_upper,
        contact_length_sides=np.array([l_lower, l_upper]),
        total_force=float(np.sum(mag)),
        d_max=d_max,
        e_star=e_star,
        pressure=0.25 * np.pi * d_max * e_star * KPA_PER_STRESS_UNIT,
    )
