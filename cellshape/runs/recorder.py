"""What a run records: timeseries rows (`Recorder`), output-time checks, summary.json."""
from __future__ import annotations

import math

import numpy as np

from ..support.jit import kernel
from .._version import __version__
from ..geometry.polygon import area_perimeter
from ..output.files import RunWriter, package_versions
from ..output.snapshots import SnapshotWriter
from ..scenario.schema import Scenario
from ..observation.transit import TransitObserver, wound_area_ratio
from ..simulation.loop import KPA, Simulation, SimulationError


#: The `speed` column is the centre's displacement over this trailing window (min) divided
#: by its length: a per-step speed would mostly show the random walk (sigma_rw/sqrt(dt)
#: ~ 3.8 um/min per component for dt = 0.07), a one-minute window sigma_rw/1 um/min.
#: Before one window of track the speed is undefined (NaN, "nan" in timeseries.csv).
SPEED_WINDOW = 1.0


def wall_stress_kpa(total_force: float, contact_length: float) -> float:
    """Mean wall contact stress (kPa): the cell's total repelling force on the walls per
    unit depth over its contact length, ``total_force / contact_length`` (Eq 7.8's Q_m).

    In the 2D model every force on the substrate is a force per unit depth (the weak form
    integral sigma : grad w dA over the plane has units kg/min^2), and the Hertz line
    contact (pi/4) d E* of Eq 7.7-7.8 is a force per unit length of contact along the
    depth, so the stress needs no depth: a deeper channel pressed as far carries
    proportionally more force over proportionally more area.

    total_force : `channel.WallLoad.total_force`, read as kg/min^2 per unit depth (the
    point forces' kg um/min^2 at the model's implicit 1 um); contact_length :
    ``WallLoad.contact_length`` (um, both walls).  kg/(um min^2) -> kPa by
    `channel.KPA_PER_STRESS_UNIT` (277.78 Pa).  0 without contact.
    """
    if contact_length <= 0.0:
        return 0.0
    return total_force / contact_length * KPA


#: 1 kg um/min^2 in nanonewton: 1e-6 kg m / (60 s)^2 = 2.7778e-10 N.
NN_PER_FORCE_UNIT = 1e-6 / 3600.0 * 1e9


def wall_force_nn(total_force: float, depth: float) -> float:
    """The wall force of a channel `depth` (um) deep, in nN: the per-depth force
    ``total_force`` (kg/min^2) times the depth (kg um/min^2, 0.27778 nN each)."""
    return total_force * depth * NN_PER_FORCE_UNIT


def columns_for(s: Scenario) -> list[str]:
    """The timeseries.csv columns of a scenario (units: README, "Outputs").

    In a channel: ``hertz_load`` = (pi/4) d_max E* (Eq 7.7 with the largest compression,
    `channel.WallLoad.pressure`), the thesis's "pressure" of Fig 7.13: a force per unit
    length (kg/min^2), written in kPa um (the thesis's kPa read at a depth of 1 um);
    ``contact_length`` (um); ``wall_force`` (kg/min^2: the total repelling force per unit
    depth); ``wall_stress`` (kPa), the mean contact stress `wall_stress_kpa` (no depth).
    """
    cols = ["t", "cell", "phenotype", "x", "y", "area", "perimeter", "csi", "area_ratio",
            "speed", "traction", "contact_force"]
    if s.channel is not None:
        cols += ["hertz_load", "contact_length", "wall_force", "wall_stress", "front", "rear",
                 "phase", "barrier"]
    if s.wound is not None:
        cols += ["wound_area_ratio"]
    return cols


class Recorder:
    """Rows, node arrays and field snapshots at output times, streamed to a RunWriter.

    A row's centre, front and rear are those of the step's trajectory row
    (``observer.track``: node mean, largest and smallest node x of the final nodes of
    the step), its area, perimeter and CSI come from one `geometry.area_perimeter` call,
    and the phase column from ``observer.tracker(0)`` (a `phases.PhaseTracker` fed the
    trajectory rows since it was last asked): the same values as ``cell.centre``, ``cell.area``, ``cell.perimeter``,
    ``cell.csi`` and ``observer.phases(0).labels[-1]``, without re-detecting the phases over
    the whole trajectory at every output (O(n) an output, O(n^2) a run).  `observer`
    (`transit.TransitObserver`, a new one by default) has collected step 0 on return.
    """

    def __init__(self, sim: Simulation, writer: RunWriter | None, keep_fields: bool,
                 snapshots: SnapshotWriter | None = None, vtk=None,
                 observer: TransitObserver | None = None):
        self.sim, self.writer, self.keep_fields = sim, writer, keep_fields
        self.observer = TransitObserver() if observer is None else observer
        self.observer.collect(sim)
        self.snapshots, self.vtk = snapshots, vtk
        self.columns = columns_for(sim.scenario)
        self.rows: list[list] = []
        self.times: list[float] = []
        self.nodes: list[list[np.ndarray]] = []
        self.fields: list[dict[str, np.ndarray]] = []
        self.wound: list[np.ndarray] = []
        self.sources_on: list[np.ndarray] = []

    def _phase(self) -> tuple[int | None, int | None]:
        """(phase label, barrier index) of cell 0 at the current step
        (`TransitObserver.current_barrier`; one barrier: ``phases(0).labels[-1]``, 0)."""
        sim = self.sim
        if sim.channel is None or not sim.cells:
            return None, None
        b, label = self.observer.current_barrier(0)
        return label, b

    def __call__(self) -> None:
        sim = self.sim
        t = sim.t
        k = sim.step_index
        check_output_fields(sim)
        phase, barrier = self._phase()
        wound_ratio = wound_area_ratio(sim)
        channel = sim.channel is not None
        track = self.observer.track
        now = track[k].tolist()                 # per cell: t, centre x, centre y, front, rear
        back = k - int(round(SPEED_WINDOW / sim.dt))     # < 0: under a minute of track
        then = track[max(back, 0)].tolist()
        loads = sim.loads
        rows = []
        for i, (cell, extra) in enumerate(zip(sim.cells, sim.states)):
            _, cx, cy, front, rear = now[i]
            speed = float("nan")
            if 0 <= back < k:
                t0, x0, y0 = then[i][:3]
                speed = math.hypot(cx - x0, cy - y0) / (t - t0)
            a, p = area_perimeter(cell.nodes)      # the arithmetic of cell.area, .perimeter, .csi
            area = float(a)
            row = [t, i, extra.phenotype, cx, cy, area, float(p), float(4.0 * np.pi * a / p ** 2),
                   area / extra.area_initial, speed, extra.traction,
                   np.float64(loads.contact_force[i])]
            if channel:
                wall = loads.wall[i]
                if wall is None:
                    row += [0.0, 0.0, 0.0, 0.0]
                else:
                    row += [wall.pressure, wall.contact_length, wall.total_force,
                            wall_stress_kpa(wall.total_force, wall.contact_length)]
                row += [front, rear, phase, barrier]
            if wound_ratio is not None:
                row.append(wound_ratio)
            rows.append(row)
        nodes = [c.nodes.copy() for c in sim.cells]
        if self.writer is not None:
            self.writer.record(t, rows, nodes)
        self.rows.extend(rows)
        self.times.append(t)
        self.nodes.append(nodes)
        self.sources_on.append(sim.rates > 0)
        if sim.wound is not None:
            self.wound.append(sim.wound.copy())
        if self.snapshots is not None:
            self.snapshots.record(t, self._snapshot())
        if self.vtk is not None:
            self.vtk.record(t, [row[7] for row in rows])
        if self.keep_fields:
            snap = {}
            if sim.signal is not None:
                snap["c"] = sim.signal.c.copy()
            if sim.substrate is not None:
                snap["v"] = sim.substrate.v.copy()
                snap["u"] = sim.substrate.u.copy()
            self.fields.append(snap)


    def _snapshot(self) -> dict[str, np.ndarray]:
        """This output time's arrays for `snapshots.SnapshotWriter` (c, u, sources, wound)."""
        sim = self.sim
        snap = {"sources_on": sim.rates > 0}
        if sim.signal is not None:
            snap["c"] = sim.signal.c
        if sim.substrate is not None:
            snap["u"] = sim.substrate.u
        if sim.wound is not None:
            snap["wound"] = sim.wound
        return snap


#: The largest magnitude a field may reach at an output time: the snapshots store float32
FIELD_MAX = float(np.finfo(np.float32).max)


def check_output_fields(sim: Simulation) -> None:
    """At an output time: the concentration c, the substrate velocity v and displacement u
    and every node position finite and within float32's range (the snapshots' and the VTK
    files' type), else a SimulationError naming the quantity and its largest magnitude.
    The step already refuses NaN and inf in c, v and the nodes; this also catches values
    that only overflow when stored (a source of k = 1e308)."""
    quantities = []
    if sim.signal is not None:
        quantities.append(("the concentration c", sim.signal.c))
    if sim.substrate is not None:
        quantities += [("the substrate velocity v", sim.substrate.v),
                       ("the substrate displacement u", sim.substrate.u)]
    quantities += [(f"cell {i}'s node positions", c.nodes) for i, c in enumerate(sim.cells)]
    for name, values in quantities:
        if not np.size(values):
            continue
        if not _within(np.ascontiguousarray(values, dtype=float).reshape(-1), FIELD_MAX):
            largest = float(np.max(np.abs(values)))
            raise SimulationError(f"{name} is not finite in float32 at the output (largest "
                                  f"magnitude {largest:.3g}, at most {FIELD_MAX:.3g}): the "
                                  "parameters drive the fields out of range",
                                  sim.step_index, sim.t)


@kernel
def _within(values, bound):
    """Every value in [-bound, bound] (a NaN is not): one pass, no copy."""
    for v in values:
        if not (-bound <= v <= bound):
            return False
    return True


def after_step(sim: Simulation, rec: Recorder) -> bool:
    """What a run does after each step: observe (``rec.observer.collect``); at an output
    time, check and record.

    An output time is every ``time.output_every`` steps, the last step, and the step at
    which every cell's front reached the channel exit when ``channel.stop_at_exit``
    (`TransitObserver.stop`; the run then ends: the return value is True).  At an output time the cell polygons
    are checked for self-intersection (`Simulation.check_polygons`, raising
    SimulationError) and `rec` records the state.  `run` and ``cellshape bench`` both
    call this, so the bench times what a run does.
    """
    s = sim.scenario
    rec.observer.collect(sim)
    done = rec.observer.stop()
    k = sim.step_index
    if k % s.time.output_every == 0 or done or k == sim.n_steps:
        sim.check_polygons()
        rec()
    return done


def summarise(sim: Simulation, rec: Recorder, status: str, reason: str | None, wall: float) -> dict:
    s = sim.scenario
    observer = rec.observer
    summary = {
        "status": status,
        "reason": reason,
        "scenario": s.name,
        "seed": sim.seed,
        "cellshape_version": __version__,
        "versions": package_versions(),
        "steps": sim.step_index,
        "steps_planned": sim.n_steps,
        "t_end": sim.t,
        "dt": sim.dt,
        "wall_time_s": wall,
        "mesh": {"vertices": sim.mesh.n_vertices, "elements": sim.mesh.n_elements},
        "timings_s": dict(sim.timings),
        "cells": [],
    }
    for i, (cell, extra) in enumerate(zip(sim.cells, sim.states)):
        mine = [r for r in rec.rows if r[1] == i]
        csis = [r[7] for r in mine]
        summary["cells"].append({
            "cell": i,
            "phenotype": extra.phenotype,
            "centre": cell.centre.tolist(),
            "area": cell.area,
            "area_ratio": cell.area / extra.area_initial,
            "csi": cell.csi,
            "csi_min": min(csis) if csis else None,
            "E_c": cell.E_c,
            "barriers_passed": (observer.passages(i) if sim.channel is not None else None),
            "differentiation_weight": extra.w,
            "differentiation_started": extra.t_w,
        })
    if sim.wound is not None:
        summary["wound_area_ratio"] = wound_area_ratio(sim)
    summary["sources_on"] = (sim.rates > 0).tolist()
    if sim.channel is not None and sim.cells:
        per_barrier = observer.barrier_phases(0)
        ph = per_barrier[0]           # the single-barrier keys are barrier 0's
        summary["phase3"] = bool(ph.phase3)
        summary["phase_durations"] = ph.durations
        summary["phase_intervals"] = ph.intervals
        summary["phase_events"] = ph.events
        summary["phase3_tolerance"] = s.phases.tolerance
        summary["max_fallback"] = observer.max_fallback(0)
        summary["transit_complete"] = per_barrier[-1].events.get("exit") is not None
        summary["barriers"] = [
            {"barrier": b, "x_from": a, "s0": s0, "s1": s1, "x_to": z,
             "phase3": bool(p.phase3), "phase_durations": p.durations,
             "phase_intervals": p.intervals, "phase_events": p.events,
             "max_fallback": p.max_fallback, "complete": bool(p.complete)}
            for b, ((a, s0, s1, z), p) in enumerate(zip(observer.barrier_stretches(), per_barrier))]
        loads = [r[rec.columns.index("hertz_load")] for r in rec.rows]
        stresses = [r[rec.columns.index("wall_stress")] for r in rec.rows]
        # (pi/4) d_max E*, a force per length in kPa um: the thesis's "pressure" (kPa)
        summary["hertz_load_max_kpa_um"] = max(loads) if loads else None
        summary["wall_stress_max_kpa"] = max(stresses) if stresses else None
        forces = [r[rec.columns.index("wall_force")] for r in rec.rows]
        summary["channel_depth_um"] = s.channel.depth
        summary["wall_force_max_nN"] = (wall_force_nn(max(forces), s.channel.depth)
                                        if forces else None)
    return summary
