"""A finished run's figures and animation, drawn from its files (`write_figures`)."""
from __future__ import annotations

import signal
import threading
from pathlib import Path

from ..output.interrupts import restore_handlers, signals_noted


def write_figures(run_dir: Path, out: Path, *, plots: bool = True, gif: bool = True,
                  gif_every: int = 1, fps: float = 10.0, gif_substrate: bool = False,
                  progress: bool | None = None, should_stop=None,
                  figure_options=None) -> None:
    """The figures (in the formats and dpi of `figure_options`, a `plotting.FigureOptions`;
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

    previous = signals_noted(noted)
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
        restore_handlers(previous)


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
