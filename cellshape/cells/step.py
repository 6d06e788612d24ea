"""A cell's membrane step in compiled passes: the node step with the walls on its nodes,
then each proposal's placement and acceptance checks (`membrane.move`).

- :func:`walled_node_step`: the active rate (chemotaxis in the same pass, any other
  mechanism through its ``rate``), the Euler-Maruyama step of Eq 7.12
  (:func:`cells.spring.node_step`) and the walls on the nodes, Eq 7.13-7.14
  (:func:`channel.constrain_step`), in one call.
- :func:`propose`: x + f dx (f the back-off fraction of each node), clamped to the channel
  when backed off (:func:`channel.clamp`) and with the edges held off the wall corners
  (:func:`channel.hold_edges`).
- :func:`check`: the acceptance test of a proposal: positive area (counter-clockwise,
  :func:`geometry.extent`), simple (:func:`geometry.is_simple`), clear of the walls if the
  contact resolution moved it (:func:`channel.edges_clear`), and the nodes whose turning
  angle a step sharpened past the limit (:func:`geometry.sharpened`) with their neighbours.

- :func:`step_alone`: all of it for a cell that touches no other (one cell, or the contact
  off: nothing acts between a proposal and its check): the node step with the walls, then
  proposals and checks with the back-off of the failing nodes, until one is accepted.

Each calls the kernels of those functions, in their order, so the results are theirs bit
for bit (tests/test_cell_step.py); what is saved is the Python between them (argument
checks, conversions, a dispatch per kernel, the back-off loop).  Units: um, min.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..support.jit import kernel
from .cell import Cell
from .spring import _area_step, _euler_step
from ..geometry.channel import Channel
from ..geometry.channel.kernels import (_clamp_node, _constrain_kernel, _edges_clear_kernel,
                                        _hold_edges_kernel)
from ..geometry.intersections import _ring_simple
from ..geometry.polygon import _extent, _sharpened
from .motility import Chemotaxis, _chemotaxis_rate, _sample, active_rate
from ..support.tolerances import WALL_CLEAR_TOL, WALL_CONTACT_TOL

_NONE_F = np.zeros(1)
_NONE_2 = np.zeros((1, 2))
_NONE_B = np.zeros(1, dtype=np.bool_)
_NONE_I = np.zeros(1, dtype=np.int64)

#: `hold_edges`'s default number of sweeps.
MAX_SWEEPS = 64


def _walls(channel: Channel | None) -> tuple:
    """(walled, y_axis, edges, half_pad, half_end) of a channel (dummies without one)."""
    if channel is None:
        return False, 0.0, _NONE_F, _NONE_F, _NONE_F
    return True, float(channel.y_axis), channel._edges, channel._half_pad, channel._half_pad_end


def walled_node_step(cell: Cell, mechanism, grad_c, substrate_velocity, dt: float,
                     sigma_rw: float, noise: str, z: np.ndarray, channel: Channel | None = None,
                     wall_force=None, mu_f: float = 0.0, corner=None) -> np.ndarray:
    """dx of one step of Eq 7.12 for `cell` (um, (N, 2)), with the walls of `channel` on
    its nodes (Eq 7.13-7.14) if given.

    The value of ``constrain_step(channel, x, node_step(cell, dt, active_rate(cell,
    mechanism, grad_c), substrate_velocity, sigma_rw, None, noise, z=z), wall_force, mu_f,
    corner=corner)`` (or the node step alone without a channel), bit for bit.  grad_c and
    substrate_velocity: (N, 2) arrays at the nodes or None; z: the standard-normal block,
    (1, 2) for ``noise="per_cell"``, (N, 2) per node; wall_force: |f_j| (N,) or a scalar
    (kg/min^2); mu_f: the friction coefficient; corner: the segments resting on a wall
    corner (N,) bool or None.
    """
    args = _node_args(cell, mechanism, grad_c, substrate_velocity, dt, sigma_rw, noise, z,
                      channel, wall_force, mu_f, corner)
    dx = np.empty_like(cell.nodes)
    _walled_step(*args, dx)
    return dx


def _node_args(cell: Cell, mechanism, grad_c, substrate_velocity, dt: float, sigma_rw: float,
               noise: str, z: np.ndarray, channel: Channel | None, wall_force, mu_f: float,
               corner) -> tuple:
    """The arguments of `_walled_step` before dx, checked and converted."""
    if not dt > 0.0:
        raise ValueError(f"dt must be positive (min); got {dt!r}")
    x = cell.nodes
    n = x.shape[0]
    z = np.ascontiguousarray(z, dtype=float)
    if z.shape != ((1, 2) if noise == "per_cell" else (n, 2)):
        raise ValueError(f"z for noise {noise!r} must have shape "
                         f"{(1, 2) if noise == 'per_cell' else (n, 2)}; got {z.shape}")
    g, active, kind, beta_mu, gamma = _NONE_2, _NONE_2, 2, 0.0, 0.0
    if type(mechanism) is Chemotaxis:
        if grad_c is None:
            raise ValueError("chemotaxis needs grad_c at the cell's nodes (array or callable)")
        if not mechanism.gamma > 0.0:
            raise ValueError(f"gamma must be a small positive constant; got {mechanism.gamma!r}")
        g = np.ascontiguousarray(_sample(grad_c, x, "grad_c"))
        kind, beta_mu, gamma = 1, float(mechanism.beta_0 * cell.mu_m), float(mechanism.gamma)
    else:
        active = np.ascontiguousarray(_sample(active_rate(cell, mechanism, grad_c), x, "active"))
    has_v = substrate_velocity is not None
    v = np.ascontiguousarray(_sample(substrate_velocity, x, "substrate_velocity")) if has_v \
        else _NONE_2
    walled, y_axis, edges, half_pad, half_end = _walls(channel)
    if walled:
        f = wall_force
        if not (type(f) is np.ndarray and f.shape == (n,) and f.dtype == np.float64
                and f.flags.c_contiguous):     # the time loop's |f_j| needs no conversion
            f = np.ascontiguousarray(np.broadcast_to(np.asarray(f, dtype=float), (n,)))
        c = np.zeros(n, dtype=np.bool_) if corner is None else np.ascontiguousarray(corner, np.bool_)
    else:
        f, c = _NONE_F, _NONE_B
    return (x, cell.xhat, float(cell.E_c), float(cell.k_A), float(cell.area_0),
            float(cell.csi_0), kind, g, beta_mu, gamma, active, v, has_v, z, float(sigma_rw),
            float(dt), walled, f, float(mu_f), y_axis, float(WALL_CONTACT_TOL), edges, half_pad,
            half_end, c)


@kernel
def _walled_step(x, xhat, E_c, k_A, area_0, csi_0, kind, g, beta_mu, gamma, active, v, has_v,
                 z, sigma, dt, walled, forces_mag, mu_f, y_axis, tol, edges, half_pad,
                 half_end, corner, dx):
    """drift = a + v (kind 1: a of chemotaxis from g, 2: the given active rate), then
    `_euler_step`, `_area_step` (k_A != 0) and `_constrain_kernel` (walled) on dx."""
    n = x.shape[0]
    drift = np.empty((n, 2))
    if kind == 1:
        _chemotaxis_rate(x, g, beta_mu, csi_0, area_0, gamma, drift)
    else:
        for j in range(n):
            drift[j, 0] = active[j, 0]
            drift[j, 1] = active[j, 1]
    if has_v:
        for j in range(n):
            drift[j, 0] = drift[j, 0] + v[j, 0]
            drift[j, 1] = drift[j, 1] + v[j, 1]
    _euler_step(x, xhat, E_c, math.nan, drift, z, sigma, dt, dx)
    if k_A != 0.0:
        _area_step(x, k_A, area_0, dt, dx)
    if walled:
        mu = np.empty(1)
        mu[0] = mu_f
        _constrain_kernel(x, dx, forces_mag, mu, y_axis, tol, edges, half_pad, half_end, corner)


def propose(start: np.ndarray, dx: np.ndarray, levels: np.ndarray | None,
            fractions: np.ndarray, channel: Channel | None) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """(x, corner, held): the proposal x = start + f dx (f = fractions[levels], 1 if
    levels is None), clamped to the channel if backed off and held off its corners
    (``hold_edges``; corner None and held True without a channel)."""
    walled, y_axis, edges, half_pad, half_end = _walls(channel)
    x = np.empty_like(start)
    corner = np.zeros(start.shape[0], dtype=np.bool_) if walled else _NONE_B
    use = levels is not None
    held = _propose(start, dx, levels if use else _NONE_I, fractions, use, walled, y_axis,
                    float(WALL_CONTACT_TOL), edges, half_pad, half_end, MAX_SWEEPS, x, corner)
    return x, (corner if walled else None), bool(held)


@kernel
def _propose(start, dx, levels, fractions, use_levels, walled, y_axis, tol, edges, half_pad,
             half_end, max_sweeps, x, corner):
    n = start.shape[0]
    for j in range(n):
        if use_levels:
            f = fractions[levels[j]]
            x[j, 0] = start[j, 0] + f * dx[j, 0]
            x[j, 1] = start[j, 1] + f * dx[j, 1]
        else:
            x[j, 0] = start[j, 0] + dx[j, 0]
            x[j, 1] = start[j, 1] + dx[j, 1]
    if not walled:
        return True
    if use_levels:                  # channel.clamp: the nodes in the channel
        x_lo = edges[0]
        x_hi = edges[edges.shape[0] - 1]
        for j in range(n):
            if x[j, 0] >= x_lo and x[j, 0] <= x_hi:
                _clamp_node(x, j, y_axis, edges, half_pad, half_end)
    return _hold_edges_kernel(x, corner, y_axis, tol, edges, half_pad, half_end, max_sweeps)


#: `check`'s verdicts.
ACCEPTED, BAD_CELL, BAD_NODES = 0, 1, 2


def check(start: np.ndarray, x: np.ndarray, template: np.ndarray, max_turn_deg: float,
          channel: Channel | None, moved: bool) -> tuple[int, np.ndarray | None]:
    """(verdict, nodes): BAD_CELL if the proposal x of the polygon `start` is not
    counter-clockwise, not simple or (if `moved` after hold_edges, with a channel) not
    clear of the walls; else BAD_NODES with the nodes to back off (those where the step
    sharpened the turning angle past `max_turn_deg` or the template's, and their two
    neighbours), or ACCEPTED (nodes None).  A non-finite node raises ValueError (as
    ``geometry.is_simple``)."""
    walled, y_axis, edges, half_pad, half_end = _walls(channel)
    grow = np.empty(start.shape[0], dtype=np.bool_)
    code = _check(start, x, template, math.radians(max_turn_deg), walled and moved, y_axis,
                  float(WALL_CLEAR_TOL), edges, half_pad, half_end, grow)
    if code < 0:
        raise ValueError("is_simple: node positions must be finite (got NaN or inf)")
    return code, (grow if code == BAD_NODES else None)


@kernel
def _check(start, x, template, limit, clear, y_axis, tol, edges, half_pad, half_end, grow):
    ext = np.empty(7)
    _extent(x, ext)
    if not ext[4] > 0.0:
        return 1
    simple = _ring_simple(x)
    if simple < 0:
        return -1
    if simple == 0:
        return 1
    if clear and not _edges_clear_kernel(x, y_axis, tol, edges, half_pad, half_end):
        return 1
    n = x.shape[0]
    sharp = np.empty(n, dtype=np.bool_)
    _sharpened(start, x, template, limit, True, sharp)
    anything = False
    for j in range(n):
        h = j - 1 if j > 0 else n - 1
        k = j + 1 if j + 1 < n else 0
        grow[j] = sharp[j] or sharp[h] or sharp[k]
        anything = anything or sharp[j]
    return 2 if anything else 0


#: `step_alone`'s codes: the full step taken, a backed-off one, the previous polygon kept
#: though it fails the checks (the time loop warns), dx not finite (nothing moved; the
#: caller moves every cell by its dx, and the step's node check stops the run), a
#: non-finite proposal (``geometry.is_simple`` raises).
FULL, BACKED_OFF, KEPT_INVALID, DX_NOT_FINITE, NOT_FINITE = 0, 1, 2, -1, -2


class Moved(NamedTuple):
    """What `step_alone` did to one cell: `code` (FULL, ...), the new nodes x (N, 2) um,
    the corner segments (None without a channel; not set if `kept`), `kept` (x is the
    start polygon: the cell sat the step out and keeps its corner marks) and the
    (wall-constrained) node step dx (N, 2) um."""
    code: int
    x: np.ndarray
    corner: np.ndarray | None
    kept: bool
    dx: np.ndarray


def step_alone(cell: Cell, mechanism, grad_c, substrate_velocity, dt: float, sigma_rw: float,
               noise: str, z: np.ndarray, fractions: np.ndarray, max_turn_deg: float,
               channel: Channel | None = None, wall_force=None, mu_f: float = 0.0,
               corner=None) -> Moved:
    """A cell's whole membrane step in one compiled pass, for a cell that touches no other
    (no contact resolution between the proposal and its checks): the node step with the
    walls (:func:`walled_node_step`), then the proposals x_j + f_j dx_j (:func:`propose`,
    f_j = fractions[level_j]) and their checks (:func:`check`, ``moved=False``), the nodes
    of a failed check going to the next level of `fractions` (all nodes for a bad cell),
    until one passes; when no level changes, the whole cell goes to the last level (0: the
    start polygon), and if that fails too it is kept (KEPT_INVALID).

    The loop of `membrane.move` for one cell, in the same order and with the
    same kernels, so the result is its bit for bit; the arguments are those of
    :func:`walled_node_step` plus `fractions` (the back-off fractions, the last 0) and
    `max_turn_deg` (the turning-angle limit of :func:`check`, deg).
    """
    args = _node_args(cell, mechanism, grad_c, substrate_velocity, dt, sigma_rw, noise, z,
                      channel, wall_force, mu_f, corner)
    code, kept, dx, out, out_corner = _step_alone(*args, cell.xhat, math.radians(max_turn_deg),
                                                  float(WALL_CLEAR_TOL), fractions, MAX_SWEEPS)
    return Moved(int(code), out, out_corner if args[16] else None, bool(kept), dx)


@kernel
def _step_alone(x, xhat, E_c, k_A, area_0, csi_0, kind, g, beta_mu, gamma, active, v, has_v,
                z, sigma, dt, walled, forces_mag, mu_f, y_axis, tol, edges, half_pad,
                half_end, corner, template, limit, clear_tol, fractions, max_sweeps):
    """`_walled_step` into dx, then the back-off loop of :func:`step_alone` into out and
    out_corner; returns (code, kept, dx, out, out_corner)."""
    n = x.shape[0]
    dx = np.empty((n, 2))
    out = np.empty((n, 2))
    out_corner = np.zeros(n, dtype=np.bool_)
    levels = np.zeros(n, dtype=np.int64)
    grow = np.empty(n, dtype=np.bool_)
    _walled_step(x, xhat, E_c, k_A, area_0, csi_0, kind, g, beta_mu, gamma, active, v, has_v,
                 z, sigma, dt, walled, forces_mag, mu_f, y_axis, tol, edges, half_pad,
                 half_end, corner, dx)
    for j in range(n):
        if not (math.isfinite(dx[j, 0]) and math.isfinite(dx[j, 1])):
            return -1, False, dx, out, out_corner
    last = fractions.shape[0] - 1
    use = False                       # levels in use (a back-off needed)
    while True:
        kept = use and _lowest(levels) == last
        if kept:                      # the start polygon (its corner marks stay)
            for j in range(n):
                out[j, 0] = x[j, 0]
                out[j, 1] = x[j, 1]
            held = True
        else:
            for j in range(n):
                out_corner[j] = False
            held = _propose(x, dx, levels, fractions, use, walled, y_axis, tol, edges,
                            half_pad, half_end, max_sweeps, out, out_corner)
        bad_cell = not held
        bad_nodes = False
        if held:
            verdict = _check(x, out, template, limit, False, y_axis, clear_tol, edges,
                             half_pad, half_end, grow)
            if verdict < 0:
                return -2, kept, dx, out, out_corner
            bad_cell = verdict == 1
            bad_nodes = verdict == 2
        if not (bad_cell or bad_nodes):
            return (1 if use else 0), kept, dx, out, out_corner
        if not use:
            for j in range(n):
                levels[j] = 0
            use = True
        stuck = True
        if not (bad_cell and _lowest(levels) == last):
            for j in range(n):
                if bad_cell or grow[j]:
                    up = levels[j] + 1 if levels[j] < last else last
                    if up != levels[j]:
                        stuck = False
                        levels[j] = up
        if stuck:
            if _lowest(levels) < last:
                for j in range(n):
                    levels[j] = last
            else:
                return 2, kept, dx, out, out_corner


@kernel(inline=True)
def _lowest(levels):
    m = levels[0]
    for j in range(1, levels.shape[0]):
        if levels[j] < m:
            m = levels[j]
    return m
