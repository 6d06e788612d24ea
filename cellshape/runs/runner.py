"""Drive a `Simulation` to its end and write the result files (`cellshape run`).

Outputs (see `output`): scenario.yaml, timeseries.csv, cells.npz, summary.json, the field
snapshots of `snapshots` (float32 c and u of every output time, streamed to disk), then the
figures (`figures`) and animation.gif (`animation`) drawn from those files, and with
`vtk=True` a ParaView series fields.pvd + fields/*.vtu written as the run goes (`vtk`).

A run that fails (any exception: recorded as ``failed`` with its class and message) or is
interrupted (Ctrl-C, SIGTERM) still leaves every file consistent: the CSV holds every row
recorded so far, cells.npz the same output times, and summary.json, written last, says
``status: failed`` (with the reason) or ``status: interrupted``; a run killed outright
leaves ``status: running``, which ``cellshape status`` reports as ``killed``
(`output.RunWriter`, `output.run_status`).
"""
from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
import time as wallclock
import typing
from pathlib import Path

import numpy as np

from ..support.jit import kernel
from .._version import __version__
from ..geometry.polygon import area_perimeter
from ..support.errors import OutputError
from ..output.interrupts import call_interruptibly, signal_pending, signals_deferred
from ..output.files import RunWriter, output_error, package_versions
from ..output.progress import Progress
from ..output.snapshots import SnapshotWriter
from ..output.vtk import VtkWriter
from ..observation.transit import TransitObserver, wound_area_ratio
from ..scenario.schema import Scenario
from ..simulation.loop import KPA, Simulation, SimulationError

log = logging.getLogger(__name__)


#: The `speed` column is the centre's displacement over this trailing window (min) divided
#: by its length: a per-step speed would mostly show the random walk (sigma_rw/sqrt(dt)
#: ~ 3.8 um/min per component for dt = 0.07), a one-minute window sigma_rw/1 um/min.
#: Before one window of track the speed is undefined (NaN, "nan" in timeseries.csv).
SPEED_WINDOW = 1.0


class Interrupted(KeyboardInterrupt):
    """Raised inside a run when the user or the system asks it to stop (a KeyboardInterrupt:
    wherever it is raised, the CLI reports ``interrupted`` without a traceback)."""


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


class StopRequest:
    """What the first and the second SIGINT/SIGTERM do to a run (`handler`; `installed`).

    In the time loop the first signal asks the run to end after the step in progress
    (`is_set`, checked after every step: the files then end at a complete output time);
    outside it (`at_once`, set by `run`: the set-up, the deletion of a replaced run's
    files, the figures) and at a second signal the handler raises `Interrupted` at once.
    Either way `run` records ``interrupted`` and leaves a consistent directory (a figure
    cut off is discarded, never half-written).
    """

    def __init__(self) -> None:
        self._set = False
        self.at_once = False

    def is_set(self) -> bool:
        return self._set

    def set(self) -> None:
        self._set = True

    def handler(self, signum, frame) -> None:
        if self._set or self.at_once:
            self._set = True
            raise Interrupted()
        self._set = True

    @contextlib.contextmanager
    def installed(self):
        """Install `handler` for SIGINT and SIGTERM (main thread), restore them after."""
        previous = {sig: signal.signal(sig, self.handler) for sig in (signal.SIGTERM, signal.SIGINT)}
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def _at_once(stop, value: bool) -> None:
    if hasattr(stop, "at_once"):
        stop.at_once = value


def _stopped(stop) -> bool:
    return stop is not None and bool(stop.is_set())


def _advance(sim: Simulation, rec: Recorder, bar: Progress, stop,
             writer: RunWriter | None = None) -> tuple[str, str | None, OutputError | None]:
    """The time loop: (status, reason, output error); records any exception, never raises.

    First the files of a run `writer` replaced are deleted (a signal meanwhile stops at
    once)."""
    try:
        if writer is not None:
            _at_once(stop, True)
            if _stopped(stop):             # noted while the directory was set up
                raise Interrupted()
            writer.empty_trash()
            _at_once(stop, False)
        if _stopped(stop):
            raise Interrupted()
        rec()
        while sim.step_index < sim.n_steps:
            sim.step()
            done = after_step(sim, rec)
            bar.update(sim.step_index)
            if done:
                if sim.step_index < sim.n_steps:
                    return "completed", (f"stopped at the channel exit at t = {sim.t:.4g} min "
                                         f"(step {sim.step_index})"), None
                break
            if stop is not None and stop.is_set():
                raise Interrupted()
    except OutputError as err:       # the directory, not the run: the CLI exits 3
        return "failed", f"OutputError: {err}", err
    except SimulationError as err:
        log.info("run failed: %s", err)
        return "failed", str(err), None
    except KeyboardInterrupt:        # Ctrl-C, and Interrupted (a stop request)
        return "interrupted", "interrupted by signal", None
    except Exception as err:     # any other failure (a solver, a bug): never "completed"
        reason = f"{type(err).__name__}: {err}"
        log.info("run failed: %s", reason, exc_info=log.isEnabledFor(logging.INFO))
        return "failed", reason, None
    return "completed", None, None


def write_figures(run_dir: Path, out: Path, *, plots: bool = True, gif: bool = True,
                  gif_every: int = 1, fps: float = 10.0, gif_substrate: bool = False,
                  progress: bool | None = None, should_stop=None,
                  figure_options=None) -> None:
    """The figures (in the formats and dpi of `figure_options`, a `figures.FigureOptions`;
    default png) and animation.gif of the run in `run_dir`, drawn from its files
    (`figures`, `animation`) into `out`.

    `run` passes the run directory's staging folder: each file is renamed into place
    once every figure is complete.  The one place the figures of a run are made.
    Meanwhile SIGINT/SIGTERM only note the request, acted on (KeyboardInterrupt) after the
    figure or the part of the animation in progress (<~1 s): raised asynchronously inside
    matplotlib's or multiprocessing's bookkeeping (a weakref callback) a handler's exception
    would be lost, with a traceback printed.
    """
    noted: list[int] = []

    def stop_now() -> bool:
        return bool(noted) or (should_stop is not None and bool(should_stop()))

    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, lambda signum, frame: noted.append(signum))
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    figures_process = None
    try:
        if plots:
            from ..output.figures import write_figures as figures

            if gif and _can_fork():       # drawn beside the animation, on an idle core
                figures_process = _FiguresProcess(run_dir, out, figure_options)
            else:
                figures(run_dir, out, should_stop=stop_now, options=figure_options)
        if stop_now():
            raise KeyboardInterrupt
        if gif:
            from ..output.animation import write_animation

            write_animation(run_dir, Path(out) / "animation.gif", every=gif_every, fps=fps,
                            substrate=gif_substrate, progress=progress, should_stop=stop_now)
        if figures_process is not None:
            figures_process.result(stop_now)
    finally:
        if figures_process is not None:
            figures_process.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _can_fork() -> bool:
    """Whether the figures are drawn by a forked process: a core is idle (`idle_cores`)
    and this is the main thread of a system that forks."""
    import multiprocessing

    from ..output.animation import idle_cores

    return (threading.current_thread() is threading.main_thread()
            and "fork" in multiprocessing.get_all_start_methods() and idle_cores() >= 2)


class _FiguresProcess:
    """`figures.write_figures(run_dir, out, options=options)` in a forked process, while
    this one draws the animation (the simulation is over: the machine's second core is
    free).  `result` waits for it and raises what it raised; `close` ends it if it still
    runs."""

    def __init__(self, run_dir, out, options=None):
        import multiprocessing

        import matplotlib.figure  # noqa: F401  (imported once, before the fork, for both)
        from matplotlib.backends import backend_agg  # noqa: F401

        ctx = multiprocessing.get_context("fork")
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self.process = ctx.Process(target=self._main, args=(run_dir, out, options, child_conn),
                                   daemon=True)
        self.process.start()
        child_conn.close()

    @staticmethod
    def _main(run_dir, out, options, conn) -> None:
        # the parent handles Ctrl-C and SIGTERM and ends this process
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        from ..output.figures import write_figures as figures

        try:
            figures(run_dir, out, options=options)
            error = None
        except BaseException as err:          # noqa: BLE001 (sent to the parent, raised there)
            error = err
        try:
            conn.send(error)
        except Exception as err:              # an exception that cannot be pickled
            conn.send(RuntimeError(f"{type(error).__name__}: {error} ({err})"))
        conn.close()

    def result(self, should_stop) -> None:
        while not self._conn.poll(0.1):
            if should_stop():
                raise KeyboardInterrupt
            if not self.process.is_alive() and not self._conn.poll(0):
                raise RuntimeError(f"the figures' process ended with exit code "
                                   f"{self.process.exitcode}")
        error = self._conn.recv()
        self.process.join()
        if error is not None:
            raise error

    def close(self) -> None:
        if self.process.is_alive():
            self.process.terminate()
        self.process.join()
        self._conn.close()


def run(scenario: Scenario, out_dir: str | Path | None = None, *, seed: int | None = None,
        gif: bool = True, plots: bool = True, vtk: bool = False, progress: bool | None = None,
        solvers=None, stop=None, gif_every: int = 1, fps: float = 10.0,
        gif_substrate: bool = False, vtk_every: int = 1,
        provenance: typing.Sequence[str] = (),
        fields_read: bool = True, figure_options=None, overwrite: bool = False
        ) -> tuple[dict, Recorder]:
    """Run `scenario` to its end, writing the result files into `out_dir` (if given).

    Returns (summary, recorder).  Never raises for a failure of the run or an interrupt:
    the summary's ``status`` says what happened (``completed``, ``failed`` with the
    exception's class and message for any exception, ``interrupted``).  An output
    directory that cannot be used or written (locked by another run, not a run,
    permission, disk full) raises `OutputError`, after recording ``failed`` in its
    summary.json when that can still be written; a directory that holds a run is
    replaced only with `overwrite` (`output.RunWriter`).

    The directory is a transactional store (`output.RunWriter`): summary.json says
    ``running`` from before the first step, every file is written under a temporary name
    and renamed into place when complete, and summary.json is written last with the true
    status.  `stop` (e.g. a `StopRequest` installed as the signal handler, or a
    `threading.Event`) is checked after every step: the run then ends there, between two
    complete output times.  With a `StopRequest`, a signal outside the time loop stops
    the run at once; an interrupted run draws no figures.

    The field snapshots (`snapshots`) and, with `vtk`, the VTK series (`vtk`, every
    `vtk_every`-th output time) are streamed as the run goes and put in place with the
    time series; the figures and the animation are then drawn from the directory's files
    (`write_figures`, in the formats and dpi of `figure_options`, a
    `figures.FigureOptions`, default png; in a forked process that a signal ends at once:
    `interrupts.call_interruptibly`).  `gif_every`, `fps`, `gif_substrate`: the animation's frames (every
    K-th output time), rate and substrate panel (|u|).  `provenance`: lines written as
    comments at the top of scenario.yaml (the CLI records its command and its ``--set``
    overrides).  `fields_read` False (no `out_dir` only): the fields that nothing in the
    step reads are not solved (`Simulation`'s ``fields_read``; the records are the same).
    `solvers`: the field solvers (`Simulation`'s ``solvers``; default the production ones).
    """
    start = wallclock.perf_counter()
    _at_once(stop, True)                   # a signal in the set-up: nothing written yet
    observer = TransitObserver()
    sim = Simulation(scenario, seed=seed, solvers=solvers, fields_read=fields_read or out_dir is not None,
                     passages=observer.passages)
    resolved = scenario.replace(seed=sim.seed)
    writer = snaps = fields = None
    _at_once(stop, False)                  # noted, acted on before the first step
    with signals_deferred():
        if out_dir is not None:
            header = "".join(f"# {line}\n" for line in provenance)
            writer = RunWriter(out_dir, columns_for(scenario), header + resolved.dump(),
                               seed=sim.seed, scenario_name=scenario.name,
                               steps_planned=sim.n_steps, overwrite=overwrite)
            snaps = SnapshotWriter(writer.staging)
            fields = VtkWriter(writer.staging, sim, vtk_every) if vtk else None
        rec = Recorder(sim, writer, keep_fields=False, snapshots=snaps, vtk=fields,
                       observer=observer)
        bar = Progress(sim.n_steps, progress, describe=lambda: f"t = {sim.t:.4g} min")
    summary, error, data_done = None, None, False
    stage = "at the end of the time loop"

    def finish_data() -> None:
        """CSV and NPZ complete, snapshots and VTK written: all of it put in place."""
        writer.finish_data()
        try:
            snaps.close()
            if fields is not None:
                fields.close()
        except OSError as err:
            raise output_error(err) from None
        writer.publish()               # the data the figures are drawn from
    try:
        status, reason, error = _advance(sim, rec, bar, stop, writer)
        _at_once(stop, True)               # from here a signal stops at once
        with signals_deferred():
            bar.close(reason if status == "completed" and reason else "")
            summary = summarise(sim, rec, status, reason, wallclock.perf_counter() - start)
        if writer is None:
            return summary, rec
        if error is None:
            with signals_deferred():
                finish_data()
                data_done = True
        draw = error is None and bool(rec.times) and (plots or gif)
        if status == "interrupted":
            if draw:
                summary["reason"] = (f"{reason} (figures not drawn: `cellshape plot DIR` and "
                                     "`cellshape animate DIR` draw them)")
        elif _stopped(stop):               # a signal after the last step
            raise Interrupted()
        elif draw:
            stage = "while the figures were drawn"
            try:
                call_interruptibly(write_figures, writer.dir, writer.staging, plots=plots,
                                   gif=gif, gif_every=gif_every, fps=fps,
                                   gif_substrate=gif_substrate, progress=progress,
                                   figure_options=figure_options)
                with signals_deferred():
                    writer.publish()
                    stage = "after the figures were written"
            except KeyboardInterrupt:
                _interrupted(summary, status, stage)
            except OutputError:
                raise
            except OSError as err:         # the directory (disk full), not the figures
                raise output_error(err) from None
            except Exception as err:       # a figure that cannot be drawn: the run says so
                summary["status"] = "failed"
                summary["reason"] = f"figures: {type(err).__name__}: {err}"
                log.info("figures failed: %s", err, exc_info=log.isEnabledFor(logging.INFO))
    except OutputError as err:
        error = err
    except KeyboardInterrupt:              # a signal between the guarded parts
        if writer is None:
            raise
        with signals_deferred():
            if summary is None:
                summary = summarise(sim, rec, "interrupted", "interrupted by signal",
                                    wallclock.perf_counter() - start)
            else:
                _interrupted(summary, summary["status"], stage)
    try:
        with signals_deferred():           # the commit: summary.json last, whatever came
            if error is None and not data_done:
                try:
                    finish_data()
                except OutputError as err:
                    error = err
            if error is not None:
                summary["status"], summary["reason"] = "failed", f"OutputError: {error}"
                writer.abort()
            elif summary["status"] == "completed" and signal_pending():   # held back
                _interrupted(summary, summary["status"], stage)
            summary["wall_time_s"] = wallclock.perf_counter() - start
            try:
                writer.commit(summary)
            except OutputError as err:
                error = error or err
    except KeyboardInterrupt:              # came during the commit itself: the run is
        pass                               # recorded as it ended, the command ends now
    if error is not None:
        raise error
    return summary, rec


def _interrupted(summary: dict, status: str, stage: str) -> None:
    """Record an interrupt that came after the time loop (`stage`: when)."""
    summary["status"] = "interrupted"
    if status == "completed":
        done = ("every file complete" if stage == "after the figures were written" else
                "time series complete, figures not written")
        summary["reason"] = f"interrupted by signal {stage} ({done})"
