"""The time loop: sense, move, resolve contact, load, solve, carry, behave, record.

One step of length dt (thesis section 7.2, docs/model.md sections 1-5), data flowing one way:

1. sense: sample grad c and the substrate velocity v at every cell node;
2. move: the node step of Eq 7.12 for every cell (`cells.node_step`; with 3 in one
   compiled pass a cell, `cell_step`, when no two cells can touch);
3. contact (`_move_cells`): microtube walls on the nodes (`channel.constrain_step`,
   Eq 7.13-7.14, with last step's repelling node forces for the friction) and on the edges
   (`channel.hold_edges`: no edge cuts a wall corner), other cells together on shared flat
   interfaces (`contact.resolve_contacts`, Eq 7.13 for both cells at once, independent of
   their order), and a back-off of the displacement of nodes (or cells) whose result would
   fold, cut a wall or overlap: every accepted state is valid by construction;
4. load (`forces`): traction P n dGamma on free segments (Eq 7.4), Hertz repulsion on
   segments touching another cell (Eq 7.5-7.7) or a wall (Eq 7.8), as point forces on
   the mesh;
5. solve the substrate (Eq 7.2-7.3); carry each cell's equilibrium template and the
   wound markers with it;
6. solve the signal (Eq 7.1) with the new v;
7. behave (`behaviours`): engulfment switches touched sources off; differentiation
   (Eq 7.15);
8. record every `time.output_every` steps (the runner).

Each cell's state is its polygon (`cells.Cell`) and a `state.CellState` beside it
(`Simulation.states`); `Simulation.track` records the trajectory.

The fields live on a fixed Eulerian mesh (see `signal` and `substrate`), so nothing is
reassembled or refactorised in the loop.  One `numpy.random.Generator`, seeded from the
scenario (or the caller), drives all randomness; a step draws the cells' random-walk
increments in their canonical order (by initial centre, `_canonical_order`), so a cell's
noise follows the cell and not its place in the scenario file.

Cost: each step computes every cell's centre, orientation and rotated template
once (`state.Frame`) for the forces, the contact depth and the carry; locates all the points
it samples on the mesh in one call (nodes, force points, centres, wound markers); skips
pairs of cells whose bounding boxes do not meet (the contact functions would return at
once for them); and skips work whose result is exactly zero (the carry where v = 0, the
zero midpoint forces of a cell with P = 0 and no cell contact).  The per-node and per-element
work is done by compiled kernels in the modules that own it (`cellshape.support.jit`), and the
field solvers' set-up (assembly, factorisation) is shared by Simulations of the same mesh,
parameters and dt (`_field_solvers`): a Monte Carlo worker pays it once.
"""
from __future__ import annotations

import logging
import math
import time as wallclock

import numpy as np

from . import behaviours
from ..cells import cell as cellmod, spring
from ..cells import step as cell_step
from ..contact import cellcell as contact, forces
from ..fields import coupling
from ..geometry import polygon as geometry, shapes
from ..geometry import channel as channelmod
from ..contact import walls
from ..fields.mesh import GridMesh, graded_grid, uniform_grid
from ..observation.phases import PhaseTracker, detect_phases
from ..support.errors import SimulationError  # noqa: F401 (re-exported)
from ..scenario.schema import Scenario
from .state import CellState, Frame
from ..support.tolerances import CELL_CONTACT_TOL

log = logging.getLogger(__name__)

KPA = channelmod.KPA_PER_STRESS_UNIT


# ---------------------------------------------------------------------------------------
# Construction from a scenario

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


def build_channel(s: Scenario) -> channelmod.Channel | None:
    c = s.channel
    if c is None:
        return None
    return channelmod.Channel(x_start=c.x_start, y_axis=c.y_axis, sections=c.sections())


def _canonical_order(cells: list[cellmod.Cell]) -> list[int]:
    """The cells' indices sorted by their initial centre (x, then y; um): the order in
    which a step draws their random-walk increments, so that a cell's noise follows the
    cell and not its place in the scenario file (two cells cannot start at one centre)."""
    centres = [c.nodes.mean(axis=0) for c in cells]
    return sorted(range(len(cells)), key=lambda i: (float(centres[i][0]), float(centres[i][1])))


def _wound_markers(s: Scenario, per_side: int = 40) -> np.ndarray | None:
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


#: Field solvers at rest, by what defines their operators (the grid lines, the parameters,
#: dt): assembling and factorising them is ~90 ms of a SNB10 sample's ~0.5 s, and a Monte
#: Carlo worker runs hundreds of samples on the same mesh.  Each Simulation gets a `fresh`
#: copy (state at rest, operators shared and never changed in place).
_SOLVERS: dict[tuple, tuple] = {}
_SOLVERS_KEPT = 4


def _field_solvers(s: Scenario, mesh: GridMesh, fast: bool, signal: bool = True):
    """(signal, substrate) at rest for scenario s on mesh (None where disabled, and the
    signal None unless `signal`: not built when nothing reads it)."""
    from ..fields.signal import Signal
    from ..fields.substrate import Substrate, SubstrateParams

    sg, sb = s.signal, s.substrate
    with_signal = sg.enabled and signal
    key = (mesh.xs.tobytes(), mesh.ys.tobytes(), s.time.dt, fast,
           (sg.D, sg.kappa_s) if with_signal else None,
           (sb.E_s, sb.nu_s, sb.mu_1, sb.mu_2, sb.rho, sb.alpha, sb.scheme, sb.rtol)
           if sb.enabled else None)
    cached = _SOLVERS.pop(key, None)
    if cached is None:
        cached = (
            Signal(mesh, sg.D, sg.kappa_s, s.time.dt, fast=fast) if with_signal else None,
            Substrate(mesh, SubstrateParams(E=sb.E_s, nu=sb.nu_s, mu_1=sb.mu_1, mu_2=sb.mu_2,
                                            rho=sb.rho, alpha=sb.alpha), s.time.dt, fast=fast,
                      scheme=sb.scheme, rtol=sb.rtol) if sb.enabled else None)
    _SOLVERS[key] = cached                       # most recently used last
    while len(_SOLVERS) > _SOLVERS_KEPT:
        del _SOLVERS[next(iter(_SOLVERS))]
    return tuple(None if x is None else x.fresh() for x in cached)


class _Laps:
    """Adds the wall-clock time since the last call (or since creation) to timings[key] (s)."""

    def __init__(self, timings: dict[str, float]):
        self.timings = timings
        self.last = wallclock.perf_counter()

    def __call__(self, key: str) -> None:
        now = wallclock.perf_counter()
        self.timings[key] = self.timings.get(key, 0.0) + (now - self.last)
        self.last = now


# ---------------------------------------------------------------------------------------

class Simulation:
    """A scenario's cells and fields, advanced by `step`; `run` drives it to `t_end`.

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Seed of the run's generator; default `scenario.seed`.
    fast : bool
        Fast field solvers (default) or the straightforward reference path.
    fields_read : bool
        True (default): the caller reads the fields between steps (snapshots, VTK, the
        animation), so every field of the scenario is solved.  False: a field that no part
        of the step reads is not built (``signal`` is None): the signal when the cells
        move at a fixed velocity (no grad c) and none differentiates (no c at the
        centres); nothing else reads it (it does not act on the cells or the substrate),
        so the run is the same.  For a Monte Carlo sample, which keeps only the cells'
        records.
    """

    def __init__(self, scenario: Scenario, seed: int | None = None, fast: bool = True,
                 fields_read: bool = True):
        s = scenario
        self.scenario = s
        self.seed = s.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.dt = s.time.dt
        self.n_steps = int(round(s.time.t_end / s.time.dt))
        self.step_index = 0
        self.t = 0.0
        self.mesh = build_mesh(s)
        self.channel = build_channel(s)
        self.timings: dict[str, float] = {}

        signal_read = fields_read or s.motility.mechanism == "chemotaxis" or s.differentiation.enabled
        self.signal, self.substrate = _field_solvers(s, self.mesh, fast, signal=signal_read)
        self.sources = np.array([[src.x, src.y] for src in s.signal.sources], float).reshape(-1, 2)
        self.rates = np.array([src.k for src in s.signal.sources], float)
        self.engulfs = np.array([src.engulf for src in s.signal.sources], bool)

        mot = s.motility
        if mot.mechanism == "chemotaxis":
            self.mechanism = cellmod.Chemotaxis(beta_0=mot.beta_0, gamma=s.signal.gamma)
        else:
            self.mechanism = cellmod.FixedVelocity(V=mot.V, direction=tuple(mot.direction))

        self.cells: list[cellmod.Cell] = []
        self.states: list[CellState] = []      # per cell, beside its polygon (state.py)
        for i, spec in enumerate(s.cells):
            xhat = _template(s, i)
            cell = cellmod.Cell.from_template(spec.centre, xhat, spec.angle,
                                              E_c=s.cell_param(i, "E_c"), nu_c=s.cell_param(i, "nu_c"),
                                              phenotype=s.cell_param(i, "phenotype"), mu_m=mot.mu_m,
                                              k_A=s.cell_param(i, "area_stiffness"))
            self.cells.append(cell)
            self.states.append(CellState(traction=s.cell_param(i, "traction"),
                                         phenotype=cell.phenotype, base=cell.xhat.copy(),
                                         area_initial=cell.area,
                                         wall_node_force=np.zeros(cell.n_nodes)))
        self.wound = _wound_markers(s)
        self.wound_area_initial = float(geometry.area(self.wound)) if self.wound is not None else None
        self.backoffs = 0     # cell-steps that needed a smaller displacement (_move_cells)
        self._touching = s.contact.enabled and len(self.cells) > 1   # cell-cell contact on
        # per-step trajectory (for speeds and transit phases): t, centre x, y, front, rear
        self.track = np.full((self.n_steps + 1, len(self.cells), 5), np.nan)
        self._offsets = np.cumsum([0] + [c.n_nodes for c in self.cells])
        self._draw_order = _canonical_order(self.cells)
        self._located: tuple[np.ndarray, coupling.Located] | None = None  # nodes, their location
        self._trackers: list[PhaseTracker] = []   # per cell, fed lazily (`tracker`)
        self._track_now()

    # ---------------------------------------------------------------- per-cell views
    @property
    def extra(self) -> list[CellState]:
        """The per-cell states (`states`; the name the run records read)."""
        return self.states

    @property
    def wall(self) -> list[walls.WallLoad | None]:
        """Each cell's wall load of the last step (Eq 7.8); None before it or without walls."""
        return [st.wall for st in self.states]

    @property
    def contact_force(self) -> np.ndarray:
        """Each cell's total Hertz force from other cells in the last step (kg um/min^2)."""
        return np.array([st.contact_force for st in self.states], dtype=float)

    @property
    def penetration(self) -> np.ndarray:
        """Each cell's largest overlap depth with another cell in the last step (um)."""
        return np.array([st.penetration for st in self.states], dtype=float)

    # ---------------------------------------------------------------- the step
    def step(self) -> None:
        """One step of length dt: the stages of the module docstring, in their order (the
        wall-clock time of each is added to `timings`, s)."""
        lap = _Laps(self.timings)
        grad_c, v_nodes = self._sense()                                    # 1
        lap("sense")
        if self._touching:
            self._move_cells(self._node_steps(grad_c, v_nodes), True)        # 2, 3
        else:
            self._move_alone(grad_c, v_nodes)                                # 2, 3
        lap("cells_contact")
        frames = self._frames()
        self._check_nodes(frames)
        points, point_forces = self._load(frames)                          # 4
        gaussian = self.scenario.substrate.point_forces == "gaussian"
        loc_points, loc_centres, loc_wound = self._locate_step(frames, None if gaussian else points)
        lap("forces")
        v = self._solve_substrate(points, point_forces, loc_points)        # 5
        if v is not None:
            self._carry(v, frames, loc_centres, loc_wound)
        lap("substrate")
        self._solve_signal(v)                                              # 6
        lap("signal")
        self.step_index += 1
        self.t = round(self.step_index * self.dt, 12)
        self._behave(loc_centres)                                          # 7
        self._check_health()        # and the track row (8: the runner records)
        lap("behaviours")

    # ---------------------------------------------------------------- 1-2: sense, node steps
    def _sense(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """grad c and the substrate velocity v at every node (concatenated in cell order),
        or None where not needed (no chemotaxis, no signal, substrate at rest: v = 0 would
        add exact zeros)."""
        located = self._node_location()
        grad_c = v_nodes = None
        if located is not None and self.signal is not None and isinstance(self.mechanism, cellmod.Chemotaxis):
            grad_c = self.signal.gradient(located)
        if located is not None and self.substrate is not None and self.substrate.moving:
            v_nodes = self.substrate.velocity_at(located)
        return grad_c, v_nodes

    def _node_steps(self, grad_c: np.ndarray | None, v_nodes: np.ndarray | None) -> list[np.ndarray]:
        """Each cell's node step of Eq 7.12 with the walls on its nodes (Eq 7.13-7.14, last
        step's wall forces for the friction), one compiled pass a cell
        (`cell_step.walled_node_step`: `cells.node_step`, then `channel.constrain_step`)."""
        s, dt, mot, offsets = self.scenario, self.dt, self.scenario.motility, self._offsets
        z = [None] * len(self.cells)
        for i in self._draw_order:      # the random-walk blocks, in the cells' canonical order
            z[i] = spring.noise_block(self.rng, mot.noise, self.cells[i].n_nodes)
        single = len(self.cells) == 1
        displacements = []
        for i, cell in enumerate(self.cells):
            rows = slice(offsets[i], offsets[i + 1])
            g = None if grad_c is None else (grad_c if single else grad_c[rows])
            v = None if v_nodes is None else (v_nodes if single else v_nodes[rows])
            if self.channel is None:
                dx = cell_step.walled_node_step(cell, self.mechanism, g, v, dt, mot.sigma_rw,
                                                mot.noise, z[i])
            else:
                st = self.states[i]
                dx = cell_step.walled_node_step(cell, self.mechanism, g, v, dt, mot.sigma_rw,
                                                mot.noise, z[i], self.channel, st.wall_node_force,
                                                s.channel.mu_f, st.corner)
            displacements.append(dx)
        return displacements

    # ---------------------------------------------------------------- 5-6: the fields
    def _move_alone(self, grad_c: np.ndarray | None, v_nodes: np.ndarray | None) -> None:
        """`_node_steps` then `_move_cells` for cells that do not touch (one cell, or the
        contact off), one compiled pass a cell (`cell_step.step_alone`), with their result."""
        s, dt, mot, offsets = self.scenario, self.dt, self.scenario.motility, self._offsets
        z = [None] * len(self.cells)
        for i in self._draw_order:      # the random-walk blocks, in the cells' canonical order
            z[i] = spring.noise_block(self.rng, mot.noise, self.cells[i].n_nodes)
        single = len(self.cells) == 1
        fractions = np.array(self.BACKOFF)
        moves = []
        for i, cell in enumerate(self.cells):
            rows = slice(offsets[i], offsets[i + 1])
            g = None if grad_c is None else (grad_c if single else grad_c[rows])
            v = None if v_nodes is None else (v_nodes if single else v_nodes[rows])
            if self.channel is None:
                moves.append(cell_step.step_alone(cell, self.mechanism, g, v, dt, mot.sigma_rw,
                                                  mot.noise, z[i], fractions, self.MAX_TURN))
            else:
                st = self.states[i]
                moves.append(cell_step.step_alone(cell, self.mechanism, g, v, dt, mot.sigma_rw,
                                                  mot.noise, z[i], fractions, self.MAX_TURN,
                                                  self.channel, st.wall_node_force,
                                                  s.channel.mu_f, st.corner))
        codes = [m.code for m in moves]
        if cell_step.DX_NOT_FINITE in codes:    # as _move_cells: no back-off hides it
            for cell, m in zip(self.cells, moves):
                cell.nodes = cell.nodes + m.dx
            return
        if cell_step.NOT_FINITE in codes:
            raise ValueError("is_simple: node positions must be finite (got NaN or inf)")
        for cell, st, m in zip(self.cells, self.states, moves):
            if m.code == cell_step.KEPT_INVALID:
                log.warning("step %d: a cell's previous polygon is not valid", self.step_index + 1)
            if m.code != cell_step.FULL:
                self.backoffs += 1
            if not m.kept:
                cell.nodes = m.x
                st.corner = m.corner

    def _solve_substrate(self, points: np.ndarray, point_forces: np.ndarray,
                         loc_points: coupling.Located | None) -> np.ndarray | None:
        """The substrate's step (Eq 7.2-7.3) under the cells' point forces; its new nodal
        velocity v (um/min), or None without a substrate."""
        if self.substrate is None:
            return None
        sb = self.scenario.substrate
        if sb.point_forces == "gaussian":
            load = coupling.gaussian_load(self.mesh, points, point_forces, sb.gaussian_width)
        else:
            load = coupling.point_load(self.mesh, loc_points, point_forces)
        v = self.substrate.step(load)
        if not self.substrate.finite:
            raise SimulationError("the substrate velocity is not finite (NaN/inf)",
                                  self.step_index + 1, round((self.step_index + 1) * self.dt, 12))
        return v

    def _solve_signal(self, v: np.ndarray | None) -> None:
        """The signal's step (Eq 7.1) with the sources' rates and the substrate velocity v."""
        if self.signal is None:
            return
        c = self.signal.step(self.sources, self.rates, velocity=v)
        if not math.isfinite(float(c.sum())):   # NaN and inf reach the sum
            raise SimulationError("the concentration is not finite (NaN/inf)",
                                  self.step_index + 1, round((self.step_index + 1) * self.dt, 12))

    def _locate_step(self, frames: list["Frame"], points: np.ndarray | None):
        """One point location for all that is sampled on the mesh until the nodes move again:
        the force points (if given and the substrate is on), the cell centres (carry,
        differentiation), the wound markers and the nodes themselves (sensing at the start
        of the next step, see `_node_location`).  Returns (points, centres, wound) as
        Located (None where absent)."""
        nodes = np.concatenate([c.nodes for c in self.cells]) if self.cells else np.zeros((0, 2))
        centres = np.array([f.centre for f in frames]).reshape(-1, 2)
        with_points = points is not None and self.substrate is not None
        parts = [nodes, centres] + ([points] if with_points else [])
        if self.wound is not None:
            parts.append(self.wound)
        located = coupling.locate(self.mesh, np.concatenate(parts))
        where, start = [], 0
        for q in parts:
            where.append(located[start:start + len(q)])
            start += len(q)
        self._located = (nodes, where[0])
        return (where[2] if with_points else None, where[1],
                where[-1] if self.wound is not None else None)

    def _node_location(self) -> coupling.Located | None:
        """Located nodes of every cell (concatenated in cell order), or None without cells.

        The last step located the nodes it left (in its one `coupling.locate` call); that
        location is reused while the nodes are unchanged.
        """
        cells = self.cells
        if not cells:
            return None
        nodes = cells[0].nodes if len(cells) == 1 else np.concatenate([c.nodes for c in cells])
        cached = self._located
        if cached is not None and cached[0].shape == nodes.shape and np.array_equal(cached[0], nodes):
            return cached[1]
        return coupling.locate(self.mesh, nodes)

    def _boxes(self) -> np.ndarray:
        """Bounding boxes of the cells, (n, 2, 2): [i, 0] = (x_min, y_min), [i, 1] = maxima (um)."""
        return contact.boxes(np.concatenate([c.nodes for c in self.cells]), self._offsets)

    #: Fractions of a cell's displacement tried in turn until its new polygon is valid
    #: (`_move_cells`); 0 keeps the previous, valid, polygon (the cell sits the step out).
    BACKOFF = (1.0, 0.5, 0.25, 0.125, 0.0)

    #: Largest turning angle (deg) a step may create at a node (`geometry.sharpened`), or
    #: the template's own angle there if sharper (the cusps of a hypocycloid): a node whose
    #: edges would double back (a fold too flat for `is_simple`, a spike) backs off.
    MAX_TURN = 150.0

    def _move_cells(self, displacements: list[np.ndarray], touching: bool) -> None:
        """Move every cell by its (wall-constrained) displacement so that the new state is
        valid by construction: every polygon simple and counter-clockwise with no node
        turning sharper than `MAX_TURN` (or its template's angle there) unless it
        already did (no fold, not even a flat
        one that `is_simple` lets pass: two edges doubling back on each other), its
        edges clear of the walls (`channel.hold_edges`) and no two cells overlapping.

        1. Each node's proposal x_j + f_j dx_j (f_j = 1 first; dx the node step of Eq
           7.12 after `channel.constrain_step`, Eq 7.13-7.14 and the squeeze) is clamped
           to the channel and the cell's edges are held off the wall corners
           (`channel.hold_edges`).  (Re-applying constrain_step to the shorter step, so
           that a backed-off node is squeezed only if it still enters the narrower
           section, was measured worse: 6 of 30 E_c = 1 Monte Carlo samples jammed at the
           SNB entrance instead of 3; backing off only the nodes of crossing segments
           jammed 26-28 of 30; both measured with the least-norm lever rule of
           `hold_edges` that caused the jams, since replaced: 0 of 100 jam now.)
        2. Cells whose boxes meet are put on shared flat interfaces together
           (`contact.resolve_contacts`: symmetric, independent of the cells' order).
        3. The three nodes of a sharpened angle try again with the next fraction f_j of
           `BACKOFF` (1/2, 1/4, 1/8, then 0: the node stays); a cell that is not simple,
           inverted, not clear of the walls or still overlapping another does so with all
           its nodes.
           With f = 0 for all nodes the cell keeps its previous polygon, which was valid.
        The self-intersection check at output times (`check_polygons`) stays as a safety net.
        """
        cells, ch = self.cells, self.channel
        n = len(cells)
        if not all(np.isfinite(dx).all() for dx in displacements):
            for cell, dx in zip(cells, displacements):   # no back-off hides it: the check
                cell.nodes = cell.nodes + dx                 # of the step (_check_nodes) stops
            return                                           # the run before the fields
        starts = [c.nodes for c in cells]
        levels = [None] * n                   # per-node index into BACKOFF, once needed
        last = len(self.BACKOFF) - 1
        fractions = np.array(self.BACKOFF)
        compliances = [contact.compliance(c.E_c, c.nu_c) for c in cells] if touching else None
        while True:
            proposed, corners, ok = [], [], []
            for i in range(n):
                lv = levels[i]
                if lv is not None and lv.min() == last:
                    proposed.append(starts[i])
                    corners.append(self.states[i].corner)
                    ok.append(True)
                    continue
                # constrain_step clamped the full step; a backed-off one is clamped here
                x, corner, held = cell_step.propose(starts[i], displacements[i], lv, fractions, ch)
                proposed.append(x)
                corners.append(corner)
                ok.append(held)
            pairs = []
            if touching:
                pairs = contact.box_pairs(contact.boxes(np.concatenate(proposed), self._offsets), 0.0)
                if pairs:
                    fixed = [lv is not None and lv.min() == last for lv in levels]
                    proposed = contact.resolve_contacts(proposed, compliances, pairs, fixed=fixed)
            bad_cell = [False] * n
            bad_nodes = [None] * n
            for i in range(n):
                if not ok[i]:
                    bad_cell[i] = True
                    continue
                # simple (the compiled `geometry.is_simple`: 3.8 us for 40 nodes against
                # shapely's 10.6-19.9 us), counter-clockwise, clear of the walls if the
                # contact moved it; nodes j-1, j, j+1 of a sharpened angle at j
                verdict, grow = cell_step.check(starts[i], proposed[i], cells[i].xhat,
                                                self.MAX_TURN, ch, moved=bool(pairs))
                if verdict == cell_step.BAD_CELL:
                    bad_cell[i] = True
                elif verdict == cell_step.BAD_NODES:
                    bad_nodes[i] = grow
            for i, k in pairs:
                if not (bad_cell[i] or bad_cell[k]) and contact.overlap(proposed[i], proposed[k]):
                    bad_cell[i] = bad_cell[k] = True
            if not any(bad_cell) and all(b is None for b in bad_nodes):
                break
            stuck = True
            for i in range(n):
                if not bad_cell[i] and bad_nodes[i] is None:
                    continue
                lv = levels[i] if levels[i] is not None else np.zeros(len(starts[i]), int)
                grow = np.ones(len(lv), bool) if bad_cell[i] else bad_nodes[i]
                if bad_cell[i] and lv.min() == last:
                    continue                   # already its previous polygon
                new = np.where(grow, np.minimum(lv + 1, last), lv)
                if not np.array_equal(new, lv):
                    stuck = False
                levels[i] = new
            if stuck:       # what is left is moved by hold_edges/contact: keep the bad cells'
                done = True                 # previous polygons, the others adapt to them
                for i in range(n):
                    if (bad_cell[i] or bad_nodes[i] is not None) and levels[i].min() < last:
                        levels[i] = np.full(len(starts[i]), last)
                        done = False
                if done:
                    log.warning("step %d: a cell's previous polygon is not valid",
                                self.step_index + 1)
                    break
        self.backoffs += sum(1 for lv in levels if lv is not None)
        for i, cell in enumerate(cells):
            cell.nodes = proposed[i]
            self.states[i].corner = corners[i]

    # ---------------------------------------------------------------- forces
    def _frames(self) -> list["Frame"]:
        """Each cell's centre, orientation (Eq 7.11) and rotated template B(phi) xhat, once
        per step for the forces, the contact depth and the carry (the nodes do not move
        between them)."""
        return [Frame(*cellmod.frame(c)) for c in self.cells]

    def _forces(self, frames: list["Frame"] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The cells' point forces on the substrate, cell by cell (`forces.substrate_load`,
        Eq 7.4-7.8): (points (m, 2) um, forces (m, 2) kg um/min^2)."""
        frames = self._frames() if frames is None else frames
        near = contact.box_neighbours(self._boxes(), CELL_CONTACT_TOL) if self._touching else None
        c = self.scenario.channel
        if self.channel is None:
            return forces.substrate_load(self.cells, self.states, frames, near)
        return forces.substrate_load(self.cells, self.states, frames, near, self.channel,
                                     E_wall=np.inf if c.E_wall is None else c.E_wall,
                                     nu_wall=c.nu_wall)

    def _load(self, frames: list["Frame"]) -> tuple[np.ndarray, np.ndarray]:
        """`_forces`, with more than one cell in an order independent of the cells' order
        in the scenario (`forces.in_point_order`)."""
        points, point_forces = self._forces(frames)
        if len(self.cells) > 1:
            points, point_forces = forces.in_point_order(points, point_forces)
        return points, point_forces

    # ---------------------------------------------------------------- carried by the tissue
    def _carry(self, v: np.ndarray, frames: list["Frame"], loc_centres: coupling.Located,
               loc_wound: coupling.Located | None) -> None:
        """Carry the templates (stretch by sym grad v at the centre) and the wound markers.

        Where grad v = 0 the stretch is exactly I (templates unchanged) and where v = 0 the
        markers do not move, so those cases are skipped.
        """
        dt = self.dt
        if not self.substrate.moving:
            return
        if self.cells:
            grads = self.substrate.velocity_gradient_at(loc_centres)
            for cell, extra, L, frame in zip(self.cells, self.states, grads, frames):
                if not L.any():
                    continue
                extra.stretch = cellmod.carry_stretch(cell, extra.base, extra.stretch, L, dt,
                                                      frame.phi)
        if self.wound is not None:
            self.wound = self.wound + dt * coupling.interpolate(self.mesh, v, loc_wound)

    # ---------------------------------------------------------------- behaviours
    def _behave(self, loc_centres: coupling.Located | None = None) -> None:
        """Engulfment, passage memory and differentiation (Eq 7.15) on the state the step
        left (`behaviours`)."""
        s = self.scenario
        if self.channel is not None and s.cell_defaults.softening_per_passage != 1.0:
            self._soften(s.cell_defaults.softening_per_passage)
        if len(self.sources) and self.engulfs.any():
            behaviours.engulf(self.sources, self.rates, self.engulfs, self.cells,
                              s.signal.engulf_distance, self.t)
        d = s.differentiation
        if not d.enabled or self.signal is None:
            return
        centres = np.array([c.centre for c in self.cells])
        if loc_centres is None or len(loc_centres) != len(centres):
            loc_centres = coupling.locate(self.mesh, centres)
        behaviours.differentiate(self.cells, self.states, [c.differentiates for c in s.cells], d,
                                 self.signal.sample(loc_centres), self.t)

    def _soften(self, factor: float) -> None:
        """Passage memory (a hypothesis, `cell_defaults.softening_per_passage`): E_c <-
        factor E_c once for each barrier whose end the cell's rear has been observed past
        (`phases.PhaseTracker.complete`, on the trajectory up to the previous step: this
        step's track row is written after the behaviours)."""
        for i, cell in enumerate(self.cells):
            st = self.states[i]
            passed = sum(t.complete for t in self.trackers(i, upto=self.step_index - 1))
            while st.passages < passed:
                cell.E_c = cell.E_c * factor
                st.passages += 1

    # ---------------------------------------------------------------- health
    def _check_nodes(self, frames: list["Frame"]) -> None:
        """Refuse non-finite node positions before they reach the fields: a NaN or
        infinite node makes the cell's centre (the node mean) NaN or infinite."""
        for i, frame in enumerate(frames):
            x, y = frame.centre
            if not (math.isfinite(x) and math.isfinite(y)):
                raise SimulationError("a node position is not finite (NaN/inf)", self.step_index + 1,
                                      self.t + self.dt, i)

    def _check_health(self) -> None:
        """Every node finite and in the domain, every polygon of positive area; records
        the step's track row (t, centre, front, rear) from the same pass (`_track_now`)."""
        W, H = self.scenario.domain.width, self.scenario.domain.height
        row = self.track[self.step_index]
        for i, cell in enumerate(self.cells):
            x0, y0, x1, y1, area, cx, cy = geometry.extent(cell.nodes)
            if not (math.isfinite(x0 + y0) and math.isfinite(x1 + y1)):
                raise SimulationError("a node position is not finite (NaN/inf)", self.step_index, self.t, i)
            if x0 < 0 or x1 > W or y0 < 0 or y1 > H:
                raise SimulationError("a node left the domain", self.step_index, self.t, i)
            if area <= 0:
                raise SimulationError("the cell polygon inverted (area <= 0)", self.step_index, self.t, i)
            row[i] = (self.t, cx, cy, x1, x0)

    def check_polygons(self) -> None:
        """Self-intersection check of every cell (shapely; run at output times)."""
        for i, cell in enumerate(self.cells):
            if not geometry.is_simple(cell.nodes):
                raise SimulationError("the cell polygon self-intersects", self.step_index, self.t, i)

    # ---------------------------------------------------------------- records
    def _track_now(self) -> None:
        row = self.track[self.step_index]
        for i, cell in enumerate(self.cells):
            x = cell.nodes
            row[i, 0] = self.t
            row[i, 1:3] = x.sum(axis=0) / x.shape[0]   # the centre (node mean)
            row[i, 3] = x[:, 0].max()
            row[i, 4] = x[:, 0].min()

    def barrier_stretches(self) -> list[tuple[float, float, float, float]]:
        """Per barrier b (`channel.Channel.barriers`, entrance to exit) the geometry of its
        phases (um): (x_from, s0, s1, x_to), x_from the start of the LC before it (x_start
        for b = 0, else barrier b-1's s1) and x_to the end of the LC after it (barrier
        b+1's s0, x_end for the last).  With one barrier: (x_start, s0, s1, x_end)."""
        ch = self.channel
        spans = ch.barriers
        out = []
        for b, (s0, s1) in enumerate(spans):
            x_from = ch.x_start if b == 0 else spans[b - 1][1]
            x_to = ch.x_end if b == len(spans) - 1 else spans[b + 1][0]
            out.append((x_from, s0, s1, x_to))
        return out

    def barrier_phases(self, i: int = 0) -> list | None:
        """Transit phases of cell i so far as observed, one `phases.Phases` per barrier
        (docs/model.md 6: each barrier's phases 1-4 on its stretch `barrier_stretches`),
        or None without a channel."""
        if self.channel is None:
            return None
        tr = self.track[: self.step_index + 1, i]
        ph = self.scenario.phases
        return [detect_phases(tr[:, 0], tr[:, 1], tr[:, 3], tr[:, 4], x_start=a, s0=s0, s1=s1,
                              x_end=z, tolerance=ph.tolerance, observe_every=ph.observe_every)
                for a, s0, s1, z in self.barrier_stretches()]

    def phases(self, i: int = 0):
        """Transit phases of cell i at barrier 0 so far as observed (docs/model.md 6), or
        None without a channel (with one barrier: the whole channel's)."""
        if self.channel is None:
            return None
        return self.barrier_phases(i)[0]

    def trackers(self, i: int = 0, upto: int | None = None) -> list[PhaseTracker]:
        """Cell i's `phases.PhaseTracker` per barrier (channel only) fed the trajectory up
        to this step (or to step `upto`, whose track row must be written): barrier b's
        ``label`` is ``barrier_phases(i)[b].labels[-1]``."""
        ph = self.scenario.phases
        while len(self._trackers) < len(self.cells):
            self._trackers.append([PhaseTracker(x_start=a, s0=s0, s1=s1, x_end=z,
                                                tolerance=ph.tolerance,
                                                observe_every=ph.observe_every)
                                   for a, s0, s1, z in self.barrier_stretches()])
        mine = self._trackers[i]
        last = self.step_index if upto is None else upto
        if mine[0].samples <= last:        # rows not fed yet (none when asked again)
            for t, cx, _, front, rear in self.track[mine[0].samples: last + 1, i].tolist():
                for tracker in mine:
                    tracker.update(t, cx, front, rear)
        return mine

    def tracker(self, i: int = 0) -> PhaseTracker:
        """Cell i's barrier-0 `phases.PhaseTracker` (`trackers`): its ``label`` is
        ``phases(i).labels[-1]`` and ``front`` the latest observed front."""
        return self.trackers(i)[0]

    def current_barrier(self, i: int = 0) -> tuple[int, int]:
        """(b, label): the barrier whose phases cell i is in - the last one whose s0 its
        front has reached (0 before the first) - and its phase label there (0-5).  With
        one barrier: (0, ``phases(i).labels[-1]``)."""
        mine = self.trackers(i)
        b = 0
        for k, tracker in enumerate(mine):
            if tracker.reached_s0:
                b = k
        return b, mine[b].label

    def transit_done(self) -> bool:
        """True once every cell's front has been observed at the channel exit (at an
        observation time of ``phases.observe_every``; at this step if that is None)."""
        if self.channel is None:
            return False
        x_end = self.channel.x_end
        return all(self.tracker(i).front >= x_end for i in range(len(self.cells)))

    def max_fallback(self, i: int = 0) -> float:
        """Cell i's largest observed fall-back in the SNB so far (um; `phases.max_fallback`)."""
        return self.tracker(i).max_fallback

    def wound_area_ratio(self) -> float | None:
        if self.wound is None:
            return None
        return float(geometry.area(self.wound)) / self.wound_area_initial
