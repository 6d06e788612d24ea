"""The `cellshape` program: `main` (a command's exit code) and `console` (the entry point)."""
from __future__ import annotations

import logging
import sys

from ..support.errors import EXIT_INTERRUPTED, CellshapeError, ScenarioError
from .parser import build_parser
from .runcommands import _notify
from .studycommands import _cmd_bench, _cmd_validate

EXIT_BAD_INPUT = ScenarioError.exit_code


def _single_threaded_blas() -> None:
    """One BLAS thread per process unless the user says otherwise.

    The meshes here are small (~10^4 unknowns): multithreaded OpenBLAS made the solver's
    small products and SuperLU solves 2-100x slower on this 2-core class of machine, and
    the Monte Carlo already uses one worker process per core.  Set before numpy loads.
    """
    import os

    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")


def _on_term(signum, frame):
    """SIGTERM as Ctrl-C: KeyboardInterrupt, exit 130, wherever it lands."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    previous_term = signal.signal(signal.SIGTERM, _on_term) if main_thread else None
    try:
        return _main(argv)
    except KeyboardInterrupt:            # before or after the command's own handling
        print("cellshape: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous_term)


def console() -> None:
    """The `cellshape` program: `main`, then exit.  An interrupted command (exit 130)
    leaves at once, without the interpreter's clean-up of its modules (~0.5 s of CPU with
    numba, scipy and matplotlib loaded, seconds on a busy machine): its files are already
    closed and its directory committed.  A signal during the clean-up of any other
    command ends it at once with the command's exit code."""
    import os
    import signal

    code = main()

    def leave(signum=None, frame=None):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)

    if code == EXIT_INTERRUPTED:
        leave()
    for sig in (signal.SIGINT, signal.SIGTERM):     # the clean-up cut short, same code
        signal.signal(sig, leave)
    sys.exit(code)


def _main(argv: list[str] | None) -> int:
    _single_threaded_blas()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(logging.INFO if args.verbose else logging.WARNING)
    logging.getLogger("skfem").setLevel(logging.WARNING)   # ~24 INFO lines of mesh set-up
    import warnings

    from pathlib import Path

    from ..support.errors import escape
    from ..scenario.schema import ScenarioWarning

    def one_line(message, category, filename, lineno, file=None, line=None):
        """Every warning as one escaped line: a library's (numpy, matplotlib) too, with its
        category and origin instead of the raw two-line form with the source line."""
        text = escape(str(message))                    # a line break too: one line
        if not issubclass(category, ScenarioWarning):
            text = f"{category.__name__} ({escape(Path(filename).name)}:{lineno}): {text}"
        print(f"cellshape: warning: {text}", file=sys.stderr)

    warnings.showwarning = one_line
    try:
        if args.func in (_cmd_validate, _cmd_bench):   # `run`: after its scenario is checked
            from ..runs.warmup import warm_up

            warm_up(_notify)   # the compiled kernels, under a lock (see cellshape.runs.warmup)
        return args.func(args)
    except CellshapeError as err:
        print(f"cellshape: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("cellshape: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print("cellshape: error: out of memory (the estimate of README, Limits, was passed: "
              "lower mesh.h, time.t_end or the outputs)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    console()
