"""A Simulation's parts built from its scenario: the mesh, the field solvers (shared by
Simulations of the same fields), the channel, the cells with their states, the motility
mechanism, the wound markers and the cells' draw order.

Units: um, min.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..cells import cell as cellmod
from ..fields.mesh import GridMesh, graded_grid, uniform_grid
from ..fields.solvers import FieldSolvers
from ..geometry import channel as channelmod
from ..geometry import shapes
from .state import CellState

if TYPE_CHECKING:
    from ..scenario.schema import Scenario

__all__ = ["build_cells", "build_channel", "build_mechanism", "build_mesh", "canonical_order",
           "field_solvers", "wound_markers"]


def build_mesh(s: Scenario) -> GridMesh:
    """The scenario's mesh: uniform, or graded towards a band (given, or along the channel)."""
    m = s.mesh
    if m.h_coarse is None:
        return uniform_grid(s.domain.width, s.domain.height, m.h)
    x_band, y_band = m.x_band, m.y_band
    if s.channel is not None and (x_band is None or y_band is None):
        c = s.channel
        reach = max(c.max_width, 2 * _largest_cell_radius(s)) + 5.0
        x_band = x_band or (max(0.0, c.x_start - reach - 5.0), min(s.domain.width, c.x_end + 10.0))
        half = max(c.max_width / 2, _largest_cell_radius(s)) + 5.0
        y_band = y_band or (max(0.0, c.y_axis - half), min(s.domain.height, c.y_axis + half))
    return graded_grid(s.domain.width, s.domain.height, m.h, m.h_coarse,
                       x_band=x_band, y_band=y_band, ratio=m.ratio)


def _largest_cell_radius(s: Scenario) -> float:
    radii = [float(np.abs(_template(s, i)).max()) for i in range(len(s.cells))]
    return max(radii, default=0.0)


def _template(s: Scenario, i: int) -> np.ndarray:
    return shapes.from_spec(s.cells[i].shape, s.cell_param(i, "n_nodes"))


#: Field solvers at rest, by what defines their operators (the grid lines, the parameters,
#: dt): assembling and factorising them is ~90 ms of a SNB10 sample's ~0.5 s, and a Monte
#: Carlo worker runs hundreds of samples on the same mesh.  Each Simulation gets a `fresh`
#: copy (state at rest, operators shared and never changed in place).
_SOLVERS: dict[tuple, tuple] = {}
_SOLVERS_KEPT = 4


def field_solvers(s: Scenario, mesh: GridMesh, solvers: FieldSolvers, signal: bool = True):
    """(signal, substrate) at rest for scenario s on mesh, built by `solvers` (None where
    disabled, and the signal None unless `signal`: not built when nothing reads it)."""
    from ..fields.signal import Signal
    from ..fields.substrate import Substrate, SubstrateParams

    sg, sb = s.signal, s.substrate
    with_signal = sg.enabled and signal
    key = (mesh.xs.tobytes(), mesh.ys.tobytes(), s.time.dt, solvers,
           (sg.D, sg.kappa_s) if with_signal else None,
           (sb.E_s, sb.nu_s, sb.mu_1, sb.mu_2, sb.rho, sb.alpha, sb.scheme, sb.rtol)
           if sb.enabled else None)
    cached = _SOLVERS.pop(key, None)
    if cached is None:
        cached = (
            Signal(mesh, sg.D, sg.kappa_s, s.time.dt, solver=solvers.signal)
            if with_signal else None,
            Substrate(mesh, SubstrateParams(E=sb.E_s, nu=sb.nu_s, mu_1=sb.mu_1, mu_2=sb.mu_2,
                                            rho=sb.rho, alpha=sb.alpha), s.time.dt,
                      solver=solvers.substrate, scheme=sb.scheme, rtol=sb.rtol)
            if sb.enabled else None)
    _SOLVERS[key] = cached                       # most recently used last
    while len(_SOLVERS) > _SOLVERS_KEPT:
        del _SOLVERS[next(iter(_SOLVERS))]
    return tuple(None if x is None else x.fresh() for x in cached)


def build_channel(s: Scenario) -> channelmod.Channel | None:
    """The scenario's microtube channel (`geometry.channel.Channel`), or None."""
    c = s.channel
    if c is None:
        return None
    return channelmod.Channel(x_start=c.x_start, y_axis=c.y_axis, sections=c.sections())


def canonical_order(cells: list[cellmod.Cell]) -> list[int]:
    """The cells' indices sorted by their initial centre (x, then y; um): the order in
    which a step draws their random-walk increments, so that a cell's noise follows the
    cell and not its place in the scenario file (two cells cannot start at one centre)."""
    centres = [c.nodes.mean(axis=0) for c in cells]
    return sorted(range(len(cells)), key=lambda i: (float(centres[i][0]), float(centres[i][1])))


def wound_markers(s: Scenario, per_side: int = 40) -> np.ndarray | None:
    """Markers on the wound's rectangle, `per_side` a side counter-clockwise (um; carried
    by the substrate), or None without a wound."""
    w = s.wound
    if w is None:
        return None
    x0, x1, y0, y1 = w.x - w.width / 2, w.x + w.width / 2, w.y - w.height / 2, w.y + w.height / 2
    u = np.linspace(0.0, 1.0, per_side, endpoint=False)
    sides = [np.c_[x0 + u * (x1 - x0), np.full_like(u, y0)],
             np.c_[np.full_like(u, x1), y0 + u * (y1 - y0)],
             np.c_[x1 - u * (x1 - x0), np.full_like(u, y1)],
             np.c_[np.full_like(u, x0), y1 - u * (y1 - y0)]]
    return np.concatenate(sides)


def build_mechanism(s: Scenario):
    """The scenario's motility mechanism (`cells.Chemotaxis` or `cells.FixedVelocity`)."""
    mot = s.motility
    if mot.mechanism == "chemotaxis":
        return cellmod.Chemotaxis(beta_0=mot.beta_0, gamma=s.signal.gamma)
    return cellmod.FixedVelocity(V=mot.V, direction=tuple(mot.direction))


def build_cells(s: Scenario) -> tuple[list[cellmod.Cell], list[CellState]]:
    """The scenario's cells (`cells.Cell`, at their centres and angles) and, beside each,
    its `state.CellState` (traction, phenotype, unstretched template, initial area)."""
    cells, states = [], []
    for i, spec in enumerate(s.cells):
        xhat = _template(s, i)
        cell = cellmod.Cell.from_template(spec.centre, xhat, spec.angle,
                                          E_c=s.cell_param(i, "E_c"), nu_c=s.cell_param(i, "nu_c"),
                                          phenotype=s.cell_param(i, "phenotype"),
                                          mu_m=s.motility.mu_m,
                                          k_A=s.cell_param(i, "area_stiffness"))
        cells.append(cell)
        states.append(CellState(traction=s.cell_param(i, "traction"), phenotype=cell.phenotype,
                                base=cell.xhat.copy(), area_initial=cell.area))
    return cells, states
