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
(`files.RunWriter`, `rundir.run_status`).
"""
from __future__ import annotations

import contextlib
import logging
import signal
import time as wallclock
import typing
from pathlib import Path

from ..support.errors import OutputError
from ..output.interrupts import call_interruptibly, signal_pending, signals_deferred
from ..output.files import RunWriter
from ..output.safefiles import output_error
from ..output.progress import Progress
from ..output.snapshots import SnapshotWriter
from ..output.vtk import VtkWriter
from ..observation.transit import TransitObserver
from ..scenario.schema import Scenario
from ..simulation.loop import Simulation, SimulationError
from .drawing import write_figures
from .recorder import Recorder, after_step, columns_for, summarise

log = logging.getLogger(__name__)


class Interrupted(KeyboardInterrupt):
    """Raised inside a run when the user or the system asks it to stop (a KeyboardInterrupt:
    wherever it is raised, the CLI reports ``interrupted`` without a traceback)."""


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
    replaced only with `overwrite` (`files.RunWriter`).

    The directory is a transactional store (`files.RunWriter`): summary.json says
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
    `plotting.FigureOptions`, default png; in a forked process that a signal ends at once:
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
    sim = Simulation(scenario, seed=seed, solvers=solvers,
                     fields_read=fields_read or out_dir is not None,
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
