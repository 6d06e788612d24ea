"""Result files of a run: CSV time series, node arrays, summary, plots, GIF and VTK.

The time loop hands rows and node arrays to a `RunWriter`; nothing here is on the hot path
except `RunWriter.record`, which formats the rows of an output time and hands them to the
open CSV file at most every `RunWriter.FLUSH_SECONDS` of wall time (so a run killed
outright keeps every row but those of its last half second; an exception or a signal the
run handles loses none) and keeps the node arrays in lists.

Files written into the output directory:
- ``scenario.yaml``: the resolved scenario (every default explicit) with the seed used;
  ``cellshape run scenario.yaml`` repeats the run exactly.
- ``timeseries.csv``: one row per cell per output time.
- ``cells.npz``: ``t`` (n_out,), and ``cell<i>`` (n_out, N_i, 2) node coordinates (um).
- ``summary.json``: status, scenario name, seed, versions, steps, wall time, final values.
- ``snapshots/`` (`snapshots`), PNG figures (`figures`), ``animation.gif`` (`animation`),
  ``fields/*.vtu`` + ``fields.pvd`` (`vtk`).

The directory is a transactional store (`RunWriter`): locked, marked ``running`` before the
first step, every file written in ``.cellshape-tmp/`` and renamed into place when complete,
summary.json last with the true status; `rundir.run_status` reads it (``killed`` for a run
that died without writing its summary).
"""
from __future__ import annotations

import contextlib
import datetime
import functools
import logging
import os
import platform
import shutil
import stat
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from .._version import __version__
from . import manifest
from .csvrows import _csv_line
from .manifest import create_new, read_json_nofollow, write_atomic
from .rundir import RUN_KIND, STAGING, SUMMARY, check_reuse, is_run_summary, lock_directory
from .safefiles import output_error, write_json_atomic
from ..support.errors import OutputError

log = logging.getLogger(__name__)


def package_versions() -> dict[str, str]:
    """Versions of cellshape, Python and the numerical packages (for summary.json)."""
    return dict(_package_versions())


@functools.lru_cache(maxsize=1)
def _package_versions() -> dict[str, str]:
    # ~16 ms of metadata look-ups: once a process (a Monte Carlo worker's every sample)
    names = ["numpy", "scipy", "scikit-fem", "shapely", "matplotlib", "imageio", "pyyaml",
             "numba"]
    versions = {"cellshape": __version__, "python": platform.python_version()}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


class RunWriter:
    """A run directory as a small transactional store.

    On creation: the directory is made, locked (an exclusive ``flock`` on
    ``.cellshape.lock``: a second run into it stops with an OutputConflictError), checked
    (empty; or a cellshape run, replaced only with `overwrite`: without it, and for any
    other non-empty directory, an OutputConflictError, the directory untouched), marked
    ``running`` in summary.json (pid, host, start time, seed), and the entries an earlier
    cellshape command wrote there (`manifest.to_replace`) are moved to the trash folder
    (`empty_trash` deletes it); the user's own files stay.  Every file is then written in
    the staging directory ``.cellshape-tmp/`` (the CSV streamed there), listed in the
    manifest and renamed into place when complete (`publish`); `commit` writes
    summary.json last, with the run's true status, and releases the lock.
    A run killed outright leaves summary.json ``running``: `run_status` reports ``killed``.
    Every OSError is raised as a one-line OutputError.
    """

    #: The formatted CSV rows are written to the file (and flushed to the OS) when this
    #: many seconds of wall time have passed since the last write, and on `close`: one
    #: system call per ~0.5 s instead of one per output time.
    FLUSH_SECONDS = 0.5

    def __init__(self, out_dir: str | Path, columns: list[str], scenario_yaml: str, *,
                 seed: int | None = None, scenario_name: str | None = None,
                 steps_planned: int | None = None, overwrite: bool = False):
        self.dir = Path(out_dir)
        self.overwrite = overwrite
        self.columns = columns
        self.previous: str | None = None          # status of the run this one replaces
        self._lock_fd: int | None = None
        self._csv_file = None
        self._pending: list[bytes] = []           # formatted, not yet handed to the file
        self._last_flush = time.monotonic()
        self.times: list[float] = []
        self.nodes: list[list[np.ndarray]] = []
        self._ends: list[int] = [0]               # CSV bytes after the header and each output
        self.started = {"pid": os.getpid(), "host": platform.node(),
                        "started": datetime.datetime.now(datetime.timezone.utc).isoformat(
                            timespec="seconds"),
                        "seed": seed}
        self._marked = False                      # summary.json says running (ours)
        try:
            self._open(scenario_yaml, scenario_name, steps_planned)
        except BaseException as err:
            problem = output_error(err) if isinstance(err, OSError) else err
            if self._marked:                      # the truth, if it can still be written
                with contextlib.suppress(OSError):
                    write_json_atomic(self.dir / SUMMARY, {
                        "kind": RUN_KIND, "status": "failed", "reason": f"{type(problem).__name__}: "
                        f"{problem}", "scenario": scenario_name, **self.started,
                        "cellshape_version": __version__, "steps_planned": steps_planned})
            self._release()
            if problem is not err:
                raise problem from None
            raise

    # ----------------------------------------------------------------- set-up
    def _open(self, scenario_yaml, scenario_name, steps_planned) -> None:
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise OutputError(str(self.dir), "exists and is not a directory") from None
        if not self.dir.is_dir():
            raise OutputError(str(self.dir), "exists and is not a directory")
        self._check_reuse(locked=False)           # before the lock file: a foreign
        self._lock_fd = lock_directory(self.dir, "run")   # directory is left untouched
        self._check_reuse(locked=True)            # and again under the lock
        write_json_atomic(self.dir / SUMMARY, {
            "kind": RUN_KIND, "status": "running", "reason": None, "scenario": scenario_name,
            **self.started, "cellshape_version": __version__, "steps_planned": steps_planned})
        self._marked = True
        self._move_old_outputs()
        self.staging = self.dir / STAGING
        os.mkdir(self.staging, 0o755)             # fresh: nothing planted in it
        manifest.write(self.dir, ["scenario.yaml"])      # before it appears
        write_atomic(self.dir / "scenario.yaml", lambda fh: fh.write(scenario_yaml.encode("utf-8")))
        self._csv_file = os.fdopen(create_new(self.staging / "timeseries.csv"), "wb")
        self._ends[0] = self._write([self.columns])
        self.flush()

    def _check_reuse(self, locked: bool) -> None:
        self.previous, summary = check_reuse(self.dir, self.overwrite, locked)
        if self.previous == "killed" and locked:
            log.warning("%s: the previous run (pid %s, started %s) was killed; replacing it",
                        self.dir, summary.get("pid"), summary.get("started"))

    def _move_old_outputs(self) -> None:
        """Move the entries cellshape wrote here before, and an old staging folder, into
        the trash folder (renames: quick, whatever their size); `empty_trash` deletes it."""
        names = sorted(manifest.to_replace(self.dir))
        if os.path.lexists(self.dir / STAGING):
            names.append(STAGING)
        if not names:
            return
        trash = self.dir / manifest.TRASH
        if os.path.lexists(trash) and not stat.S_ISDIR(os.lstat(trash).st_mode):
            os.unlink(trash)                      # a symlink or a file planted there
        os.makedirs(trash, exist_ok=True)
        tag = f"{os.getpid()}-{time.monotonic_ns()}"
        for name in names:
            os.rename(self.dir / name, trash / f"{tag}-{name}")

    def empty_trash(self) -> None:
        """Delete what the run replaced (`_move_old_outputs`); may take a while (a large
        fields/ folder): a signal meanwhile leaves the rest in the trash folder, which
        the next run into the directory deletes."""
        try:
            _remove(self.dir / manifest.TRASH)
        except OSError as err:
            raise output_error(err) from None

    # ----------------------------------------------------------------- streaming
    def _write(self, rows) -> int:
        """Queue CSV rows (flushed every FLUSH_SECONDS); returns the CSV's length after them."""
        data = "".join([_csv_line(row) for row in rows]).encode("utf-8")
        self._pending.append(data)
        if time.monotonic() - self._last_flush >= self.FLUSH_SECONDS:
            self.flush()
        return self._ends[-1] + len(data)

    def flush(self) -> None:
        """Hand the queued rows to the file and flush it to the OS."""
        try:
            if self._pending:
                self._csv_file.write(b"".join(self._pending))
                self._pending.clear()
            self._csv_file.flush()                # in the OS: kept even if the process dies
        except OSError as err:
            raise output_error(err, self.dir / "timeseries.csv") from None
        self._last_flush = time.monotonic()

    def record(self, t: float, rows: list[list], nodes: list[np.ndarray]) -> None:
        """One output time: CSV rows (one per cell) and each cell's nodes (N_i, 2).

        The node arrays are kept, not copied: pass arrays that are not changed afterwards
        (the Recorder passes copies).  An exception in the middle (Ctrl-C) leaves at most
        a part-recorded output time; `close` cuts the CSV and the arrays back to the last
        complete one, so CSV and NPZ always agree.
        """
        end = self._write(rows)
        self.nodes.append(list(nodes))
        self.times.append(t)
        self._ends.append(end)

    def _complete(self) -> None:
        """Keep the output times recorded in full: CSV rows, nodes and time."""
        self.flush()
        n = min(len(self.times), len(self.nodes), len(self._ends) - 1)
        del self.times[n:], self.nodes[n:], self._ends[n + 1:]
        if self._csv_file.tell() != self._ends[-1]:
            self._csv_file.truncate(self._ends[-1])

    # ----------------------------------------------------------------- finishing
    def write_arrays(self) -> None:
        arrays = {"t": np.asarray(self.times, dtype=float)}
        n_cells = len(self.nodes[0]) if self.nodes else 0
        for i in range(n_cells):
            arrays[f"cell{i}"] = np.stack([frame[i] for frame in self.nodes])
        write_atomic(self.dir / "cells.npz", lambda fh: np.savez(fh, **arrays))

    def finish_data(self) -> None:
        """Complete the CSV (rename it into place) and write cells.npz."""
        try:
            manifest.add(self.dir, ["timeseries.csv", "cells.npz"])   # before they appear
            if self._csv_file is not None and not self._csv_file.closed:
                self._complete()
                self._csv_file.flush()
                os.fsync(self._csv_file.fileno())
                self._csv_file.close()
                os.replace(self.staging / "timeseries.csv", self.dir / "timeseries.csv")
            self.write_arrays()
        except OSError as err:
            raise output_error(err) from None

    def publish(self) -> list[Path]:
        """Move every complete file (and folder) written in the staging directory into place."""
        try:
            entries = sorted(os.listdir(self.staging))
        except OSError as err:
            raise output_error(err) from None
        return _move_into_place(self.dir, self.staging, entries)

    def discard_staging(self) -> None:
        """Remove what is left in the staging directory (a figure cut off by a signal)."""
        with contextlib.suppress(OSError):
            for entry in os.listdir(self.staging):
                _remove(self.staging / entry)

    def commit(self, summary: dict) -> None:
        """Write summary.json (last, with the true status) and release the lock."""
        try:
            self.discard_staging()
            with contextlib.suppress(OSError):
                os.rmdir(self.staging)
            write_json_atomic(self.dir / SUMMARY, {"kind": RUN_KIND, **summary, **self.started})
            with contextlib.suppress(OSError):     # the renames durable (best effort)
                fd = os.open(self.dir, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
        except OSError as err:
            raise output_error(err) from None
        finally:
            self._release()

    def close(self, summary: dict) -> None:
        """Flush the CSV, write cells.npz and summary.json (even for a failed run)."""
        try:
            self.finish_data()
        finally:
            self.commit(summary)

    def abort(self) -> None:
        """After an output failure: drop the staging files, close the CSV, release the lock."""
        with contextlib.suppress(OSError):
            if self._csv_file is not None:
                self._csv_file.close()
        self.discard_staging()

    def _release(self) -> None:
        if self._csv_file is not None and not self._csv_file.closed:
            with contextlib.suppress(OSError):
                self._csv_file.close()
        if self._lock_fd is not None:
            os.close(self._lock_fd)                # releases the flock
            self._lock_fd = None


class DirectoryUpdate:
    """``cellshape plot`` and ``animate`` adding files to a run directory, as a run does.

    On creation: the directory must be a run's (a readable run summary.json, else
    OutputError), its lock is taken (`lock_directory`: a run or another plot/animate
    writing it: OutputConflictError) and a fresh staging folder ``.cellshape-tmp/`` is
    made (anything left there by a command that died is removed).  The files are drawn
    into `staging`; `publish` lists them in the manifest and renames them into place;
    `close` (also on an exception or an interrupt) deletes what is left in the staging
    folder and releases the lock.  Nothing is written through a symlink.
    """

    def __init__(self, directory: str | Path, command: str):
        from .interrupts import signals_deferred

        self.dir = Path(directory)
        self.staging = self.dir / STAGING
        if not self.dir.is_dir() or not is_run_summary(read_json_nofollow(self.dir / SUMMARY)):
            raise OutputError(str(self.dir), f"not a cellshape run directory (no readable "
                                             f"{SUMMARY} of a run)")
        self._fd = None
        with signals_deferred():
            try:
                self._fd = lock_directory(self.dir, command)
                _remove(self.staging)
                os.mkdir(self.staging, 0o755)
            except OSError as err:
                self.close()
                raise output_error(err) from None
            except BaseException:
                self.close()
                raise

    def publish(self, names) -> list[Path]:
        """Move the staged entries `names` into the directory (manifest first)."""
        from .interrupts import signals_deferred

        names = [str(n) for n in names]
        with signals_deferred():
            return _move_into_place(self.dir, self.staging, names)

    def close(self) -> None:
        from .interrupts import signals_deferred

        with signals_deferred():
            if self._fd is not None:
                with contextlib.suppress(OSError):
                    _remove(self.staging)
                os.close(self._fd)
                self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _move_into_place(directory: Path, staging: Path, names) -> list[Path]:
    """List `names` in the manifest of `directory`, then move each from `staging` into it
    (a folder or a symlink at its name is replaced, never followed); returns the paths.
    An OSError is a one-line OutputError."""
    moved = []
    try:
        manifest.add(directory, names)           # listed before they appear
        for name in names:
            dst = directory / name
            _remove(dst)                         # a folder (fields/) or a planted symlink
            os.replace(staging / name, dst)
            moved.append(dst)
    except OSError as err:
        raise output_error(err) from None
    return moved


def _remove(path: Path) -> None:
    """Remove a file, symlink or folder at `path` (a symlink itself, never its target)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        shutil.rmtree(path)
    else:
        os.unlink(path)
