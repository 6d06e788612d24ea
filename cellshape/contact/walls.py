"""The cell's repelling point forces on the walls (Hertz, Eq 7.6-7.8): :class:`WallLoad`.

Units: um, min, kg; moduli kg/(um min^2); pressure kPa.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import model as _params
from ..support.tolerances import WALL_CONTACT_TOL
from ..geometry.channel.constraints import _corner_mask
from ..geometry.channel.profile import KPA_PER_STRESS_UNIT, Channel, _points
from . import law
from .wall_kernels import _wall_kernel

#: The wall's Poisson ratio when none is given: the scenario schema's ``channel.nu_wall``
#: (0.49, PDMS); it matters only for a finite E_wall.
NU_WALL: float = _params.default(_params.ChannelParams, "nu_wall")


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
                E_wall: float = np.inf, nu_wall: float = NU_WALL,
                tol: float = WALL_CONTACT_TOL, corner=None) -> WallLoad:
    """Repelling point forces of a cell on the channel walls (Eq 7.6-7.8, docs/model.md s.3).

    On every contact segment j the cell pushes the wall with the point force
    ``-Q_m n_j dGamma_j`` at the segment midpoint m_j, where

        Q_m = (pi/4) d_j E* / |l_m|,
        d_j = |B(phi) xhat_j| - |x_j - x_c|   (node compression, clipped at 0),

    n_j the inward unit normal, dGamma_j the segment length and E* of Eq 7.6 (E* and Q:
    :mod:`cellshape.contact.law`).  Choices made here (the thesis leaves them open):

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

    One compiled pass over the nodes and segments
    (:func:`cellshape.contact.wall_kernels._wall_kernel`); the tests compare it with a
    numpy statement of the same rule (tests/oracle_walls.py).
    """
    x, xh, xc, e_star = wall_inputs(nodes, xhat_rot, centre, E_c, nu_c, E_wall, nu_wall)
    corner = _corner_mask(corner, x.shape[0])
    (segs, points, forces, contact, d, density, lumped, l_lower, l_upper, total,
     d_max) = _wall_kernel(np.ascontiguousarray(x), np.ascontiguousarray(xh), float(xc[0]),
                           float(xc[1]), e_star, float(channel.y_axis), float(tol),
                           channel._edges, channel._half_pad, channel._half_pad_end, corner)
    return _wall_load(segs, points, forces, contact, d, density, lumped, l_lower, l_upper,
                      total, d_max, e_star)


def wall_inputs(nodes, xhat_rot, centre, E_c, nu_c, E_wall, nu_wall):
    """The checked inputs of a wall-force evaluation, shared by :func:`wall_forces` and its
    numpy oracle: nodes (N, 2) and B(phi) xhat (N, 2) (um), centre (2,) (um), E* of Eq 7.6
    (:func:`cellshape.contact.law.effective_modulus`)."""
    x = _points(nodes)
    xh = _points(xhat_rot)
    if xh.shape != x.shape:
        raise ValueError(f"xhat_rot shape {xh.shape} differs from nodes shape {x.shape}")
    xc = np.asarray(centre, dtype=float).reshape(2)
    return x, xh, xc, float(law.effective_modulus(E_c, nu_c, E_wall, nu_wall))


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
        pressure=law.hertz_stress(d_max, e_star) * KPA_PER_STRESS_UNIT,
    )
