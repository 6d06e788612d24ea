"""The channel walls' rules as numpy statements: the oracle of the compiled kernels.

* :func:`channel_constrain_step`: the walls on a step's nodes (thesis Eq 7.13-7.14), the
  oracle of :func:`cellshape.geometry.channel.constrain_step`;
* :func:`channel_wall_forces`: the Hertz wall load (Eq 7.6-7.8), the oracle of
  :func:`cellshape.contact.walls.wall_forces` (its compiled pass
  :mod:`cellshape.contact.wall_kernels`).

Each states the rule in whole-array numpy with its own copy of the Hertz formula
Q = (pi/4) d E* / |l_m|; the tests (tests/test_channel_kernels.py, tests/test_membrane.py)
compare the kernels with them at a relative tolerance.  Only tests import this module.
Units: um, min, kg.
"""
from __future__ import annotations

import numpy as np

from cellshape.contact.walls import NU_WALL, WallLoad, _wall_load, wall_inputs
from cellshape.geometry.channel.constraints import _corner_mask
from cellshape.geometry.channel.profile import Channel, _in_contact, _norm, _points
from cellshape.support.tolerances import WALL_CONTACT_TOL

__all__ = ["channel_constrain_step", "channel_wall_forces"]


def channel_constrain_step(channel: Channel, x, dx, forces_mag, mu_f,
                           tol: float = WALL_CONTACT_TOL, corner=None) -> np.ndarray:
    """:func:`cellshape.geometry.channel.constrain_step` in numpy (Eq 7.13-7.14)."""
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


def channel_wall_forces(channel: Channel, nodes, xhat_rot, centre, E_c: float, nu_c: float,
                        E_wall: float = np.inf, nu_wall: float = NU_WALL,
                        tol: float = WALL_CONTACT_TOL, corner=None) -> WallLoad:
    """:func:`cellshape.contact.walls.wall_forces` in numpy (Eq 7.6-7.8)."""
    x, xh, xc, e_star = wall_inputs(nodes, xhat_rot, centre, E_c, nu_c, E_wall, nu_wall)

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
