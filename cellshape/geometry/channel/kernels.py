"""The compiled kernels of the channel walls as geometry (numba, :mod:`cellshape.support.jit`).

The point queries on the width profile, the walls on a step's nodes and the edges held
off the corners; the walls' Hertz loads are :mod:`cellshape.contact.wall_kernels`.
Plain loops (numba does not contract a*b + c into an FMA without fastmath); the tests
compare them with the numpy statements of tests/oracle_walls.py at 1e-12
(tests/test_channel_kernels.py).  ``_maximum``/``_minimum`` are np.maximum/np.minimum
(NaN propagates; of two equal values the second is returned).
"""
from __future__ import annotations

import numpy as np

from ...support.jit import kernel
from ...support.tolerances import WALL_CLEAR_TOL


@kernel(inline=True)
def _maximum(a, b):
    return a if (a > b or a != a) else b


@kernel(inline=True)
def _minimum(a, b):
    return a if (a < b or a != a) else b


@kernel(inline=True)
def _piece_at(p, x, edges, half_pad, half_end):
    """Half width of padded section p at x (:meth:`Channel._piece`): half_pad[p] +
    (half_end[p] - half_pad[p]) t, t the fraction of the section, exact at its ends."""
    a = half_pad[p]
    b = half_end[p]
    if a == b:
        return a
    lo = edges[p - 1]
    hi = edges[p]
    t = (x - lo) / (hi - lo)
    if t <= 0.0:
        return a
    if t >= 1.0:
        return b
    return a + (b - a) * t


@kernel(inline=True)
def _sides(x, edges):
    """(right, left) = np.searchsorted(edges, x, side="right"/"left") (NaN sorts last)."""
    ne = edges.shape[0]
    if x != x:
        return ne, ne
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
    return lo, left


@kernel(inline=True)
def _half_width_at(x, edges, half_pad, half_end):
    """:meth:`Channel.half_width` at one x: the smaller of the two one-sided values."""
    if x != x:
        return half_pad[edges.shape[0]]
    right, left = _sides(x, edges)
    return _minimum(_piece_at(right, x, edges, half_pad, half_end),
                    _piece_at(left, x, edges, half_pad, half_end))


@kernel
def _constrain_kernel(x, dx, forces_mag, mu_f, y_axis, tol, edges, half_pad, half_end, corner):
    """:func:`~cellshape.geometry.channel.constrain_step` in one pass; ``dx`` (n, 2) is overwritten with
    the result.  forces_mag, mu_f : length 1 (one value for all nodes) or n.  n_ob = +-e_y and
    tau = e_x on every wall, sloped (tapered) ones included (the squeeze rule, cellshape.geometry.channel)."""
    n = x.shape[0]
    f_step = 1 if forces_mag.shape[0] > 1 else 0
    mu_step = 1 if mu_f.shape[0] > 1 else 0
    x_lo = edges[0]
    x_hi = edges[edges.shape[0] - 1]
    for j in range(n):
        x0 = x[j, 0]
        y0 = x[j, 1]
        contact = abs(y0 - y_axis) >= _half_width_at(x0, edges, half_pad, half_end) - tol
        sign = 1.0 if y0 >= y_axis else -1.0
        dn = dx[j, 1] * sign
        dy = dx[j, 1] - (dn if (contact and dn > 0.0) else 0.0) * sign          # Eq 7.13
        damp = _minimum(1.0, mu_f[j * mu_step] * abs(forces_mag[j * f_step]))
        rubbing = contact or corner[j] or corner[j - 1 if j > 0 else n - 1]
        ddx = dx[j, 0] - (damp if rubbing else 0.0) * dx[j, 0]                  # Eq 7.14
        x_new = x0 + ddx
        if x_new >= x_lo and x_new <= x_hi:                 # squeeze to the new width
            hw = _half_width_at(x_new, edges, half_pad, half_end)
            y_new = y0 + dy
            dy = _minimum(_maximum(y_new, y_axis - hw), y_axis + hw) - y0
        dx[j, 0] = ddx
        dx[j, 1] = dy


@kernel(inline=True)
def _cut(x, j, k, y_axis, edges, half_pad, half_end):
    """Deepest corner cut of edge j -> k: (delta > 0 or 0, s, sign of the wall side,
    1.0 if the side left of that boundary is the narrower one).

    Within a section the wall y = y_axis +- h(x) is a straight line (h linear), so a
    straight edge with both end nodes in the free region can leave it only at a section
    boundary x_k: there the bound is h_k = min(h_left(x_k), h_right(x_k)), the one-sided
    half widths.  At a continuous kink (equal one-sided values, e.g. a taper's end) the
    narrower side is the one whose end node has the smaller half width.
    """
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
        hl = half_end[m]
        hr = half_pad[m + 1]
        h = _minimum(hl, hr)
        s = (e - xa) / (xb - xa)
        r = (x[j, 1] + s * (x[k, 1] - x[j, 1])) - y_axis
        cut = abs(r) - h
        if cut > best:
            best = cut
            best_s = s
            best_sign = 1.0 if r > 0.0 else -1.0
            if hl == hr and half_pad[m] != half_end[m] or hl == hr and half_pad[m + 1] != half_end[m + 1]:
                h_lo = _half_width_at(lo, edges, half_pad, half_end)
                h_hi = _half_width_at(hi, edges, half_pad, half_end)
                best_left = 1.0 if h_lo < h_hi else 0.0
            else:
                best_left = 1.0 if hl < hr else 0.0
    return best, best_s, best_sign, best_left


@kernel(inline=True)
def _clamp_node(x, j, y_axis, edges, half_pad, half_end):
    hw = _half_width_at(x[j, 0], edges, half_pad, half_end)
    x[j, 1] = _minimum(_maximum(x[j, 1], y_axis - hw), y_axis + hw)


@kernel(inline=True)
def _differs(a, b):
    """a and b are not the same float bit for bit (signed zeros differ; NaN differs)."""
    return a != b or np.copysign(1.0, a) != np.copysign(1.0, b)


@kernel
def _hold_edges_kernel(x, corner, y_axis, tol, edges, half_pad, half_end, max_sweeps):
    """:func:`hold_edges` in place on x (N, 2); corner (N,) is set; returns held.

    The sweeps stop at the first one that moves no node by a bit: a cut left by
    rounding (delta ~1e-15 um) moves its node by less than an ulp, and every later
    sweep would repeat that sweep exactly (same x, same corner marks) up to
    ``max_sweeps``; stopping there gives the same x and corner (the saving measured:
    docs/decisions/wall-friction.md, "Costs").  The final check (no cut deeper than WALL_CLEAR_TOL) is read off the corner scan's pass.
    """
    n = x.shape[0]
    for sweep in range(max_sweeps):
        changed = False
        for j in range(n):
            k = j + 1 if j + 1 < n else 0
            delta, s, sign, left = _cut(x, j, k, y_axis, edges, half_pad, half_end)
            if delta > 0.0:
                # the node in the narrower section is held there by its walls: the node
                # on the wide side, which has room, takes the corner contact
                yj = x[j, 1]
                yk = x[k, 1]
                j_narrow = (x[j, 0] < x[k, 0]) == (left > 0.5)
                if j_narrow:
                    x[k, 1] -= sign * delta / s
                else:
                    x[j, 1] -= sign * delta / (1.0 - s)
                _clamp_node(x, j, y_axis, edges, half_pad, half_end)
                _clamp_node(x, k, y_axis, edges, half_pad, half_end)
                corner[j] = True
                changed = changed or _differs(x[j, 1], yj) or _differs(x[k, 1], yk)
        if not changed:
            break
    return _corner_scan(x, corner, y_axis, tol, edges, half_pad, half_end) <= WALL_CLEAR_TOL


@kernel
def _corner_scan(x, corner, y_axis, tol, edges, half_pad, half_end):
    """Mark the segments within tol of a corner (or cutting it); returns the deepest cut
    (0 if none): :func:`hold_edges`'s final check, from the same pass."""
    n = x.shape[0]
    deepest = 0.0
    for j in range(n):
        k = j + 1 if j + 1 < n else 0
        delta, s, sign, _ = _cut(x, j, k, y_axis, edges, half_pad, half_end)
        if delta > 0.0:
            corner[j] = True
            deepest = _maximum(deepest, delta)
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
            h = _minimum(half_end[m], half_pad[m + 1])
            s = (e - xa) / (xb - xa)
            r = (x[j, 1] + s * (x[k, 1] - x[j, 1])) - y_axis
            if abs(r) >= h - tol:
                corner[j] = True
    return deepest


@kernel
def _edges_clear_kernel(x, y_axis, tol, edges, half_pad, half_end):
    n = x.shape[0]
    for j in range(n):
        if abs(x[j, 1] - y_axis) > _half_width_at(x[j, 0], edges, half_pad, half_end) + tol:
            return False
        k = j + 1 if j + 1 < n else 0
        delta, s, sign, _ = _cut(x, j, k, y_axis, edges, half_pad, half_end)
        if delta > tol:
            return False
    return True
