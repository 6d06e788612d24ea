"""A run directory's names, status (`run_status`), lock (`lock_directory`) and reuse check."""
from __future__ import annotations

import contextlib
import os
import platform
from pathlib import Path

from . import manifest
from .manifest import _CLOEXEC, _NOFOLLOW, read_json_nofollow
from ..support.errors import OutputConflictError, OutputError


#: Marks a single run's summary.json (a Monte Carlo directory's summary has another kind).
RUN_KIND = "cellshape run"
#: The exclusive lock a command writing the directory holds (as the Monte Carlo's).
LOCK_FILE = manifest.LOCK_FILE
#: Where a command writes every file before renaming it into place (same file system).
STAGING = manifest.STAGING
SUMMARY = manifest.SUMMARY


def is_run_summary(data) -> bool:
    return isinstance(data, dict) and (data.get("kind") == RUN_KIND or (
        "status" in data and "steps_planned" in data))


def _pid_alive(pid) -> bool:
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _locked(directory: Path) -> bool:
    """True if a process holds the run lock of `directory` (a live run)."""
    return lock_held(Path(directory) / LOCK_FILE)


def lock_held(lock: Path) -> bool:
    """True if a process holds an flock on the file `lock` (False when there is none)."""
    import fcntl

    try:
        fd = os.open(lock, os.O_RDONLY | _NOFOLLOW | _CLOEXEC)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False


def run_status(directory: str | Path) -> tuple[str, dict]:
    """(status, summary) of a run directory, as `cellshape status` reports it.

    status is the summary's (``completed``, ``failed``, ``interrupted``), ``running`` while
    a process holds the directory's lock, and ``killed`` when the summary says
    ``running`` but no process holds the lock (killed outright: SIGKILL, power loss; the
    files are those of a run cut off anywhere).  Raises OutputError for a directory that
    is not a cellshape run.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise OutputError(str(directory), "not a directory")
    summary = read_json_nofollow(directory / SUMMARY)
    if not is_run_summary(summary):
        raise OutputError(str(directory), "not a cellshape run directory (no readable "
                                          f"{SUMMARY} of a run)")
    status = summary.get("status")
    if status == "running":
        alive = _locked(directory) or (summary.get("host") == platform.node()
                                       and not (directory / LOCK_FILE).exists()
                                       and _pid_alive(summary.get("pid")))
        status = "running" if alive else "killed"
    return str(status), summary


def lock_directory(directory: Path, command: str) -> int:
    """Take the exclusive lock of `directory` (``flock`` on ``.cellshape.lock``, which then
    holds the holder's pid and command) for `command` (``run``, ``plot``, ``animate``);
    returns its file descriptor (closing it releases the lock).  Raises
    OutputConflictError, naming the holder, when another process holds it."""
    import fcntl

    fd = os.open(Path(directory) / LOCK_FILE, os.O_RDWR | os.O_CREAT | _NOFOLLOW | _CLOEXEC,
                 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        try:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
        except OSError:
            holder = []
        os.close(fd)
        raise OutputConflictError(str(directory), _busy(Path(directory), holder, command)) from None
    except BaseException:
        os.close(fd)
        raise
    with contextlib.suppress(OSError):
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {command}\n".encode(), 0)
    return fd


def _busy(directory: Path, holder: list[str], command: str) -> str:
    """What a command refused by a held lock is told (`lock_directory`)."""
    other = holder[1] if len(holder) >= 2 and holder[1] in ("run", "plot", "animate") else "run"
    if other == "run":
        owner = read_json_nofollow(directory / SUMMARY) or {}
        pid = owner.get("pid") if isinstance(owner, dict) else None
    else:
        pid = holder[0]
    if command == "run":
        where = f" (pid {pid})" if pid else ""
        if other == "run":
            return f"another cellshape run is writing to this directory{where}; choose another --out"
        return (f"a cellshape {other}{where} is writing to this directory; wait until it ends "
                "or choose another --out")
    where = f" (pid {pid})" if pid else ""
    return f"a cellshape {other}{where} is still writing this directory; wait until it ends"


def check_reuse(directory: str | Path, overwrite: bool,
                locked: bool = False) -> tuple[str | None, dict]:
    """Whether `cellshape run` may write into the existing directory `directory`:
    (status of the run it holds or None when empty, its summary).  Raises
    OutputConflictError for a non-empty directory that is not a run, and for a run
    without `overwrite`; a live run (its lock held, `locked` False) passes, for the lock
    to name it.  Reads only: `cellshape run` calls it before its set-up, then
    `RunWriter` again before and under the lock."""
    directory = Path(directory)
    entries = [e for e in os.listdir(directory) if e not in manifest.CONTROL - {SUMMARY}]
    if not entries:
        return None, {}
    summary = read_json_nofollow(directory / SUMMARY)
    if not is_run_summary(summary):
        raise OutputConflictError(str(directory), f"is not empty and not a cellshape run (no "
                                  f"{SUMMARY} of a run; {len(entries)} entries); "
                                  "refusing to write into it: choose another --out")
    previous = summary.get("status")
    if previous == "running" and not locked and _locked(directory):
        return previous, summary                  # a live run: the lock says who
    if previous == "running":                     # nobody holds the lock: its run is dead
        previous = "killed"
    if not overwrite:
        raise OutputConflictError(str(directory), f"holds a cellshape run ({previous}); "
                                  "pass --overwrite to replace it (the files cellshape "
                                  "wrote there go, other files stay), or choose another "
                                  "--out")
    return previous, summary
