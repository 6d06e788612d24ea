"""Load (or, on a new installation, compile) the compiled kernels of a step, once a process.

Above the kernels (:mod:`cellshape.support.jit`) and the run machinery: it runs a tiny
simulation through :func:`cellshape.runs.runner.run`.
"""
from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

from ..support.errors import escape

__all__ = ["warm_up"]

_warm = False

#: A small channel scenario whose first steps call every kernel of a step with the
#: argument types of real runs (signal, lagged substrate with wall forces, walls).
_WARM_UP_SCENARIO = {
    "name": "jit_warm_up",
    "time": {"dt": 0.07, "t_end": 0.35, "output_every": 1},
    "domain": {"width": 130, "height": 60},
    "mesh": {"h": 4.0, "h_coarse": 12.0},
    "substrate": {"scheme": "lagged"},
    "signal": {"D": 874.5, "sources": [{"x": 120, "y": 30, "engulf": False}]},
    "motility": {"mechanism": "chemotaxis"},
    "cell_defaults": {"traction": 20.0, "phenotype": "cancer"},
    # R = 7.5: the cell touches both walls of the 15 um LC (nodes on them: the wall
    # kernels run) without overlapping them (a scenario may not start a cell in a wall)
    "cells": [{"centre": [30, 30], "shape": {"kind": "circle", "R": 7.5}}],
    "channel": {"x_start": 15, "y_axis": 30},
}

#: Two cells that touch, without walls: the membrane step of cells that can touch
#: (`cell_step`'s passes called one by one around the contact resolution), which the
#: one-cell scenario takes in one pass, and the contact kernels.  The source between
#: them draws both into the 0.5 um gap: they touch from the sixth of the seven steps (seed 0).
_TWO_CELLS = {**{k: v for k, v in _WARM_UP_SCENARIO.items() if k != "channel"},
              "time": {"dt": 0.07, "t_end": 0.49},
              "signal": {"D": 874.5, "sources": [{"x": 39, "y": 30, "engulf": False}]},
              "cells": [{"centre": [30, 30], "shape": {"kind": "circle", "R": 7.5}},
                        {"centre": [45.5, 30], "shape": {"kind": "circle", "R": 7.5}}]}


def warm_up(notify=None) -> None:
    """Load (or, on a new installation, compile) the kernels of a step, once a process.

    numba's on-disk cache is not safe when several processes write it at the same time
    (numba issues #4807, #10128: segfaults); Monte Carlo workers or a batch of `cellshape
    run` jobs start together.  So the first use in a process runs a tiny simulation
    under an exclusive lock file (`lock_path`, in the user's cache directory; a lock that
    cannot be taken is a one-line warning and the warm-up runs without it): the first process compiles and writes the cache, the
    others then only read it.  Called by the CLI, the Monte Carlo client (before it starts
    its workers) and each worker; `cellshape.warm_up` for scripts.  `notify(message)`, if
    given, is called once before compiling when the kernels are not in the cache yet.
    """
    global _warm
    if _warm:
        return
    _warm = True
    lock = _take_lock(notify)
    try:
        from ..support.jit import will_compile
        from .runner import run
        from ..scenario.schema import from_data

        if notify is not None and will_compile():
            notify("compiling kernels (first run only, ~10-40 s) ...")
        run(from_data(_WARM_UP_SCENARIO, "<jit warm-up>"), None, seed=0, gif=False,
            plots=False, progress=False)
        implicit = {**_WARM_UP_SCENARIO, "substrate": {"scheme": "implicit"},
                    "time": {"dt": 0.07, "t_end": 0.14}}      # its operator's kernel
        run(from_data(implicit, "<jit warm-up>"), None, seed=0, gif=False, plots=False,
            progress=False)
        run(from_data(_TWO_CELLS, "<jit warm-up>"), None, seed=0, gif=False, plots=False,
            progress=False)                               # the touching cells' kernels
    finally:
        if lock is not None:
            os.close(lock)                    # closing the descriptor releases the lock


def lock_path() -> Path:
    """The warm-up's lock file: in the user's own cache directory (``$XDG_CACHE_HOME/cellshape``,
    default ``~/.cache/cellshape``), one per installation (a hash of the package's path)."""
    here = str(Path(__file__).resolve().parent)
    base = os.environ.get("XDG_CACHE_HOME") or ""
    base = Path(base) if os.path.isabs(base) else Path.home() / ".cache"
    return base / "cellshape" / ("jit-" + hashlib.sha1(here.encode()).hexdigest()[:12] + ".lock")


def _take_lock(notify) -> int | None:
    """An exclusive lock on `lock_path()` (a descriptor), or None with a one-line warning
    when it cannot be taken (a directory at its path, no permission, no home, a file system
    without locks): the warm-up then goes on without it."""
    path = lock_path()
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        return None
    fd = None
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                     | getattr(os, "O_CLOEXEC", 0), 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX)
        return fd
    except (OSError, RuntimeError) as err:       # RuntimeError: Path.home() without a home
        if fd is not None:
            os.close(fd)
        reason = getattr(err, "strerror", None) or str(err)
        message = (f"warning: {escape(str(path))}: cannot take the compilation lock "
                   f"({escape(reason)}); going on without it")
        if notify is not None:
            notify(message)
        else:
            logging.getLogger(__name__).warning(message)
        return None
