"""Transport of the P0 strain by the substrate velocity: the (v . grad) eps term of Eq 7.2.

First-order upwind finite volumes across the interior element edges with the previous
velocity, ``(v . grad) eps ~ sum_f q_f (eps_upwind - eps_e) / |e|``, edge flux
``q_f = |f| n_f . (v_a + v_b)/2`` (exact for P1 v), sub-cycled when the Courant number
exceeds 0.9; as one compiled pass over a :class:`cellshape.fields.mesh.GridMesh`.  The
tests' oracle (edge by edge, any mesh) is ``SubstrateReference.convect`` in
``tests/oracle_fields.py``.
Units: um, min.
"""
from __future__ import annotations

import math

import numpy as np

from ...support.jit import kernel

__all__: list[str] = []


@kernel
def _grid_convect(E, v, nx, ny, dhx, dhy, dt_area, dt_area_max, out):
    """Upwind transport of the P0 components E (3, ne) by nodal v (flat, 2 nv) into out.

    Edge fluxes per family: diagonal q_d[j, i] (lower -> upper half of rectangle (i, j)),
    vertical q_v[j, i] at x_{i+1} (lower of i -> upper of i+1), horizontal q_h[j, i] at
    y_{j+1} (upper of j -> lower of j+1); 0 past the last column / row.  rate_e = sum
    over inflow edges |q_f| (E_e - E_upwind); sub-cycled when the Courant bound
    3 max|q| dt / min|e| <= 0.9 fails (then n = ceil(max_e inflow_e dt / |e| / 0.9)).
    Returns the number of sub-steps.
    """
    row = nx + 1
    qd = np.empty((ny, nx))
    qv = np.empty((ny, nx))
    qh = np.empty((ny, nx))
    qmax = 0.0
    for j in range(ny):
        for i in range(nx):
            a = i + row * j
            b = a + row + 1
            q = dhx[i] * (v[2 * a + 1] + v[2 * b + 1]) - dhy[j] * (v[2 * a] + v[2 * b])
            qd[j, i] = q
            qmax = max(qmax, abs(q))
            q = dhy[j] * (v[2 * (a + 1)] + v[2 * (a + 1 + row)]) if i < nx - 1 else 0.0
            qv[j, i] = q
            qmax = max(qmax, abs(q))
            q = dhx[i] * (v[2 * (a + row) + 1] + v[2 * (a + row + 1) + 1]) if j < ny - 1 else 0.0
            qh[j, i] = q
            qmax = max(qmax, abs(q))
    if qmax == 0.0:
        out[:] = E
        return 1
    nsub = 1
    if 3.0 * qmax * dt_area_max > 0.9:     # at most 3 inflow edges per element
        worst = 0.0
        for j in range(ny):
            for i in range(nx):
                lo = 2 * (i + nx * j)
                into_lo = max(-qd[j, i], 0.0) + max(-qv[j, i], 0.0)
                into_up = max(qd[j, i], 0.0) + max(-qh[j, i], 0.0)
                if i > 0:
                    into_up += max(qv[j, i - 1], 0.0)
                if j > 0:
                    into_lo += max(qh[j - 1, i], 0.0)
                worst = max(worst, into_lo * dt_area[lo], into_up * dt_area[lo + 1])
        nsub = max(1, int(math.ceil(worst / 0.9)))
    cur = E.copy() if nsub > 1 else E
    for _ in range(nsub):                  # convection sub-steps
        for j in range(ny):
            for i in range(nx):
                lo = 2 * (i + nx * j)
                up = lo + 1
                q = qd[j, i]
                pd = max(q, 0.0)
                md = pd - q                                   # max(-q, 0), exactly
                pv = max(qv[j, i - 1], 0.0) if i > 0 else 0.0  # left of the upper half
                q = qh[j, i]                                  # above the upper half
                mh = max(q, 0.0) - q
                q = qv[j, i]                                  # right of the lower half
                mv = max(q, 0.0) - q
                ph = max(qh[j - 1, i], 0.0) if j > 0 else 0.0  # below the lower half
                # neighbours across those edges (the element itself where the edge is
                # the domain's: its coefficient is 0 there)
                left = lo - 2 if i > 0 else lo
                above = lo + 2 * nx if j < ny - 1 else lo
                right = up + 2 if i < nx - 1 else up
                below = up - 2 * nx if j > 0 else up
                s_lo = dt_area[lo] / nsub
                s_up = dt_area[up] / nsub
                for c in range(3):
                    L = cur[c, lo]
                    U = cur[c, up]
                    jd = U - L
                    rate_up = pd * jd + pv * (U - cur[c, left]) - mh * (cur[c, above] - U)
                    rate_lo = md * jd + mv * (cur[c, right] - L) - ph * (L - cur[c, below])
                    out[c, lo] = L - s_lo * -rate_lo
                    out[c, up] = U - s_up * rate_up
        if nsub > 1:
            cur[:] = out
    return nsub


