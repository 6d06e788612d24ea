"""The compiled pass of the walls' Hertz loads (Eq 7.6-7.8): :func:`_wall_kernel`.

A plain loop over a cell's nodes and segments (numba, :mod:`cellshape.support.jit`) with
the contact law of :mod:`cellshape.contact.law` inlined and the channel's point queries of
:mod:`cellshape.geometry.channel.kernels`; :func:`cellshape.contact.walls.wall_forces`
checks its inputs and wraps its results.  Units: um, min, kg.
"""
from __future__ import annotations

import numpy as np

from ..geometry.channel.kernels import _half_width_at, _maximum
from ..support.jit import kernel
from .law import hertz_q


@kernel
def _wall_kernel(x, xhat_rot, xc0, xc1, e_star, y_axis, tol, edges, half_pad, half_end,
                 corner):
    """:func:`cellshape.contact.walls.wall_forces` in three passes over the N nodes/segments
    (sums in node order).

    Returns (segments, points, forces, node_contact, compression, node_force,
    node_force_lumped, l_lower, l_upper, total_force, d_max), as in :class:`WallLoad`.
    """
    n = x.shape[0]
    d = np.empty(n)
    contact = np.empty(n, dtype=np.bool_)
    seg_len = np.empty(n)
    seg_contact = np.empty(n, dtype=np.bool_)
    upper = np.empty(n, dtype=np.bool_)
    d_max = 0.0
    touching = False
    area2 = 0.0
    for j in range(n):             # nodes: compression, contact, d_max; area terms
        k = j + 1 if j + 1 < n else 0
        a = np.sqrt(xhat_rot[j, 0] * xhat_rot[j, 0] + xhat_rot[j, 1] * xhat_rot[j, 1])
        rx = x[j, 0] - xc0
        ry = x[j, 1] - xc1
        d[j] = _maximum(0.0, a - np.sqrt(rx * rx + ry * ry))
        c = abs(x[j, 1] - y_axis) >= _half_width_at(x[j, 0], edges, half_pad, half_end) - tol
        contact[j] = c
        if c:
            d_max = _maximum(d_max, d[j]) if touching else d[j]
            touching = True
        area2 += x[j, 0] * x[k, 1] - x[k, 0] * x[j, 1]
    orient = 1.0 if 0.5 * area2 >= 0.0 else -1.0
    m = 0
    l_lower = 0.0                  # |l_m| of each wall
    l_upper = 0.0
    for j in range(n):             # segments j -> j+1: length, contact, side
        k = j + 1 if j + 1 < n else 0
        tx = x[k, 0] - x[j, 0]
        ty = x[k, 1] - x[j, 1]
        seg_len[j] = np.sqrt(tx * tx + ty * ty)
        seg_contact[j] = contact[j] or contact[k] or corner[j]
        upper[j] = 0.5 * (x[j, 1] + x[k, 1]) >= y_axis
        if seg_contact[j]:
            m += 1
            if upper[j]:
                l_upper += seg_len[j]
            else:
                l_lower += seg_len[j]
    q = np.empty(n)
    mag = np.empty(n)
    segs = np.empty(m, dtype=np.int64)
    points = np.empty((m, 2))
    forces = np.empty((m, 2))
    i = 0
    total = 0.0
    for j in range(n):             # Q_m (Eq 7.7), |force| and the contact segments' forces
        k = j + 1 if j + 1 < n else 0
        l_side = l_upper if upper[j] else l_lower
        if seg_contact[j] and l_side > 0.0:
            q[j] = hertz_q(0.5 * (d[j] + d[k]), e_star, l_side)
        else:
            q[j] = 0.0
        mag[j] = q[j] * seg_len[j]
        total += mag[j]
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
    density = np.empty(n)
    lumped = np.empty(n)
    for j in range(n):             # node j shares segments j-1 and j
        h = j - 1 if j > 0 else n - 1
        lumped[j] = 0.5 * (mag[j] + mag[h])
        density[j] = 0.5 * (q[j] + q[h])
    return (segs, points, forces, contact, d, density, lumped, l_lower, l_upper, total,
            d_max)
