"""The time loop: sense, move, resolve contact, load, solve, carry, behave, record.

One step of length dt (thesis section 7.2, docs/model.md sections 1-5), data flowing one way:

1. sense: sample grad c and the substrate velocity v at every cell node;
2. move: the node step of Eq 7.12 for every cell (`cells.node_step`; with 3 in one
   compiled pass a cell, `membrane.move_alone`, when no two cells can touch);
3. contact (`cells.membrane.move`): microtube walls on the nodes (`channel.constrain_step`,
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
8. observe and record (the runner: `TransitObserver.collect`, every `time.output_every` steps).

Each cell's state is its polygon (`cells.Cell`) and a `state.CellState` beside it
(`Simulation.states`); the trajectory and the transit phases are observed from outside
(`observation.transit.TransitObserver`).

The fields live on a fixed Eulerian mesh (see `signal` and `substrate`), so nothing is
reassembled or refactorised in the loop.  One `numpy.random.Generator`, seeded from the
scenario (or the caller), drives all randomness; a step draws the cells' random-walk
increments in their canonical order (by initial centre, `setup.canonical_order`), so a
cell's noise follows the cell and not its place in the scenario file.

Cost: each step computes every cell's centre, orientation and rotated template once
(`state.Frame`); locates all the points it samples on the mesh in one call (`sensing`);
skips pairs of cells whose bounding boxes do not meet and work whose result is exactly
zero (the carry where v = 0, the zero midpoint forces of a cell with P = 0 and no cell
contact).  Compiled kernels in the modules that own them do the per-node and
per-element work, and the field solvers' set-up (assembly, factorisation) is shared by
Simulations of the same mesh, parameters and dt (`setup.field_solvers`).
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time as wallclock
from typing import TYPE_CHECKING

import numpy as np

from . import behaviours, health, sensing
from ..cells import cell as cellmod, membrane, spring, step as cell_step
from ..contact import cellcell as contact, forces, law
from ..fields import coupling
from ..geometry import channel as channelmod, polygon as geometry
from ..fields.solvers import FieldSolvers
from ..support.errors import SimulationError  # noqa: F401 (re-exported)
from .contacts import CellContacts
from .setup import (build_cells, build_channel, build_mechanism, build_mesh,  # noqa: F401
                    canonical_order, field_solvers, wound_markers)
from .state import Frame
from ..support.tolerances import CELL_CONTACT_TOL

if TYPE_CHECKING:
    from ..scenario.schema import Scenario

log = logging.getLogger(__name__)

KPA = channelmod.KPA_PER_STRESS_UNIT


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
    """A scenario's cells and fields, advanced by `step` (`runs.runner.run` drives it to `t_end`).

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Seed of the run's generator; default `scenario.seed`.
    solvers : FieldSolvers, optional
        The solver of each field (:class:`cellshape.fields.solvers.FieldSolvers`); default
        the production solvers.
    fields_read : bool
        True (default): the caller reads the fields between steps (snapshots, VTK, the
        animation), so every field of the scenario is solved.  False: a field that no part
        of the step reads is not built (``signal`` is None): the signal when the cells
        move at a fixed velocity (no grad c) and none differentiates (no c at the
        centres); nothing else reads it (it does not act on the cells or the substrate),
        so the run is the same.  For a Monte Carlo sample, which keeps only the cells'
        records.
    passages : callable, optional
        ``passages(i, step)``: the barriers cell i has been observed to pass on the
        trajectory up to `step` (`observation.transit.TransitObserver.passages`, collected
        after every step); needed by ``cell_defaults.softening_per_passage`` with a channel.
    """

    def __init__(self, scenario: Scenario, seed: int | None = None,
                 solvers: FieldSolvers | None = None,
                 fields_read: bool = True, passages=None):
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
        self.signal, self.substrate = field_solvers(s, self.mesh, solvers or FieldSolvers(),
                                                     signal=signal_read)
        self.sources = np.array([[src.x, src.y] for src in s.signal.sources], float).reshape(-1, 2)
        self.rates = np.array([src.k for src in s.signal.sources], float)
        self.engulfs = np.array([src.engulf for src in s.signal.sources], bool)

        self.mechanism = build_mechanism(s)
        self.cells, self.states = build_cells(s)   # per cell: its polygon, its state (state.py)
        self.loads = forces.at_rest(self.cells)   # last step's (`forces.Loads`)
        self.wound = wound_markers(s)
        self.wound_area_initial = float(geometry.area(self.wound)) if self.wound is not None else None
        self.backoffs = 0     # cell-steps that needed a smaller displacement (_move_cells)
        self._touching = s.contact.enabled and len(self.cells) > 1   # cell-cell contact on
        self.passages = passages    # observed barriers passed, for the passage memory
        if passages is None and self.channel is not None and s.cell_defaults.softening_per_passage != 1:
            raise ValueError("cell_defaults.softening_per_passage needs the observed passages "
                             "(Simulation(..., passages=TransitObserver().passages))")
        self._offsets = np.cumsum([0] + [c.n_nodes for c in self.cells])
        self._draw_order = canonical_order(self.cells)
        self._sampler = sensing.Sampler(self.mesh)    # the step's point locations

    # ---------------------------------------------------------------- the step
    def step(self) -> None:
        """One step of length dt: the stages of the module docstring, in their order, each
        a call into the layer that owns it (the wall-clock time of each is added to
        `timings`, s)."""
        lap = _Laps(self.timings)
        grad_c, v_nodes = self._sense()                                  # 1 sense
        lap("sense")
        self._move(grad_c, v_nodes)                                      # 2-3 move, contact
        lap("cells_contact")
        frames = self._frames()
        health.check_centres(frames, self.step_index + 1, self.t + self.dt)
        self.loads = self._load(frames)                                  # 4 load
        loc_points, loc_centres, loc_wound = self._locate(frames)
        lap("forces")
        v = self._solve_substrate(self.loads.points, self.loads.forces, loc_points)  # 5 substrate
        self._carry(v, frames, loc_centres, loc_wound)
        lap("substrate")
        self._solve_signal(v)                                            # 6 signal
        lap("signal")
        self.step_index += 1
        self.t = round(self.step_index * self.dt, 12)
        self._behave(loc_centres)                                        # 7 behave
        health.check_cells(self.cells, self.scenario.domain.width, self.scenario.domain.height,
                           self.step_index, self.t)     # 8: the runner observes and records
        lap("behaviours")

    # ---------------------------------------------------------------- 1-2: sense, node steps
    def _sense(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """grad c and v at every node, concatenated in cell order (`sensing.sense`)."""
        return sensing.sense(self._sampler.nodes(self.cells), self.signal, self.substrate,
                             isinstance(self.mechanism, cellmod.Chemotaxis))

    def _draws(self) -> list[np.ndarray]:
        """Each cell's random-walk block of this step, drawn in the cells' canonical order."""
        noise = self.scenario.motility.noise
        z = [None] * len(self.cells)
        for i in self._draw_order:
            z[i] = spring.noise_block(self.rng, noise, self.cells[i].n_nodes)
        return z

    def _per_cell(self, values: np.ndarray | None) -> list:
        """Per-node values concatenated in cell order, split by cell (None: None each)."""
        if values is None:
            return [None] * len(self.cells)
        if len(self.cells) == 1:
            return [values]
        return [values[self._offsets[i]:self._offsets[i + 1]] for i in range(len(self.cells))]

    def _node_steps(self, grad_c: np.ndarray | None, v_nodes: np.ndarray | None) -> list[np.ndarray]:
        """Each cell's node step of Eq 7.12 with the walls on its nodes (Eq 7.13-7.14, last
        step's wall forces for the friction), one compiled pass a cell
        (`cell_step.walled_node_step`: `cells.node_step`, then `channel.constrain_step`)."""
        dt, mot, ch = self.dt, self.scenario.motility, self.channel
        z, grads, vs = self._draws(), self._per_cell(grad_c), self._per_cell(v_nodes)
        if ch is None:
            return [cell_step.walled_node_step(cell, self.mechanism, grads[i], vs[i], dt,
                                               mot.sigma_rw, mot.noise, z[i])
                    for i, cell in enumerate(self.cells)]
        return [cell_step.walled_node_step(cell, self.mechanism, grads[i], vs[i], dt, mot.sigma_rw,
                                           mot.noise, z[i], ch, self.loads.wall_node_force[i],
                                           self.scenario.channel.mu_f, self.states[i].corner)
                for i, cell in enumerate(self.cells)]

    def _move(self, grad_c: np.ndarray | None, v_nodes: np.ndarray | None) -> None:
        """Stages 2-3 (`cells.membrane`): the cells that may touch all at once, else cell
        by cell in one compiled pass."""
        if self._touching:
            self._move_cells(self._node_steps(grad_c, v_nodes))
        else:
            self._move_alone(grad_c, v_nodes)

    def _move_alone(self, grad_c: np.ndarray | None, v_nodes: np.ndarray | None) -> None:
        """`_node_steps` then `_move_cells` for cells that do not touch (one cell, or the
        contact off), one compiled pass a cell (`cells.membrane.move_alone`)."""
        mot, ch = self.scenario.motility, self.channel
        self._accept(membrane.move_alone(
            self.cells, self.mechanism, self._per_cell(grad_c), self._per_cell(v_nodes), self.dt,
            mot.sigma_rw, mot.noise, self._draws(), [st.corner for st in self.states], ch,
            self.loads.wall_node_force, 0.0 if ch is None else self.scenario.channel.mu_f))

    def _move_cells(self, displacements: list[np.ndarray]) -> None:
        """Move the cells that may touch by their (wall-constrained) displacements under
        the membrane's acceptance rule (`cells.membrane.move`, with the contact
        resolution of `contacts.CellContacts`): every accepted state is valid by
        construction.  The self-intersection check at output times (`check_polygons`)
        stays as a safety net."""
        cells = self.cells
        contacts = CellContacts(self._offsets, [law.compliance(c.E_c, c.nu_c) for c in cells])
        self._accept(membrane.move([c.nodes for c in cells], displacements,
                                   [st.corner for st in self.states], [c.xhat for c in cells],
                                   self.channel, contacts))

    def _accept(self, moved: membrane.Moved) -> None:
        """The cells' new polygons and corner segments (`cells.membrane.Moved`)."""
        if moved.kept_invalid:
            log.warning("step %d: a cell's previous polygon is not valid", self.step_index + 1)
        self.backoffs += moved.backed_off
        for cell, st, x, corner in zip(self.cells, self.states, moved.nodes, moved.corners):
            cell.nodes = x
            st.corner = corner

    # ---------------------------------------------------------------- 5-6: the fields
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

    def _locate(self, frames: list["Frame"]):
        """The step's point locations (`sensing.Sampler.locate_step`): (force points, when
        the substrate is on and takes point loads; centres; wound markers)."""
        at_points = self.substrate is not None and self.scenario.substrate.point_forces != "gaussian"
        return self._sampler.locate_step(self.cells, frames,
                                         self.loads.points if at_points else None, self.wound)

    def _boxes(self) -> np.ndarray:
        """Bounding boxes of the cells, (n, 2, 2): [i, 0] = (x_min, y_min), [i, 1] = maxima (um)."""
        return contact.boxes(np.concatenate([c.nodes for c in self.cells]), self._offsets)

    # ---------------------------------------------------------------- forces
    def _frames(self) -> list["Frame"]:
        """Each cell's centre, orientation (Eq 7.11) and rotated template B(phi) xhat, once
        per step for the forces, the contact depth and the carry (the nodes do not move
        between them)."""
        return [Frame(*cellmod.frame(c)) for c in self.cells]

    def _forces(self, frames: list["Frame"] | None = None) -> forces.Loads:
        """The cells' loads, cell by cell (`forces.substrate_load`, Eq 7.4-7.8)."""
        frames = self._frames() if frames is None else frames
        near = contact.box_neighbours(self._boxes(), CELL_CONTACT_TOL) if self._touching else None
        c = self.scenario.channel
        if self.channel is None:
            return forces.substrate_load(self.cells, self.states, frames, near)
        return forces.substrate_load(self.cells, self.states, frames, near, self.channel,
                                     E_wall=np.inf if c.E_wall is None else c.E_wall,
                                     nu_wall=c.nu_wall)

    def _load(self, frames: list["Frame"]) -> forces.Loads:
        """`_forces`, the point forces of more than one cell in an order independent of
        the cells' order in the scenario (`forces.in_point_order`)."""
        loads = self._forces(frames)
        if len(self.cells) > 1:
            points, point_forces = forces.in_point_order(loads.points, loads.forces)
            loads = dataclasses.replace(loads, points=points, forces=point_forces)
        return loads

    # ---------------------------------------------------------------- carried by the tissue
    def _carry(self, v: np.ndarray | None, frames: list["Frame"], loc_centres: coupling.Located,
               loc_wound: coupling.Located | None) -> None:
        """Carry the templates (stretch by sym grad v at the centre) and the wound markers.

        Where grad v = 0 the stretch is exactly I (templates unchanged) and where v = 0 the
        markers do not move, so those cases are skipped.
        """
        dt = self.dt
        if v is None or not self.substrate.moving:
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
        """Passage memory (barriers observed passed up to the previous step: this step's is
        observed after it), engulfment and differentiation (Eq 7.15) on the state the step
        left (`behaviours`)."""
        s = self.scenario
        if self.channel is not None and s.cell_defaults.softening_per_passage != 1.0:
            passed = [self.passages(i, self.step_index - 1) for i in range(len(self.cells))]
            behaviours.soften(self.cells, self.states, passed, s.cell_defaults.softening_per_passage)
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

    def check_polygons(self) -> None:
        """Self-intersection check of every cell (run at output times; `health`)."""
        health.check_polygons(self.cells, self.step_index, self.t)
