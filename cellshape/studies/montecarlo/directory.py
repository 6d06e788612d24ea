"""A Monte Carlo output directory: its kind, the check before writing, its lock, its status."""
from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from ...support.errors import OutputConflictError, OutputError
from ...output.rundir import is_run_summary
from ...output.manifest import _CLOEXEC, _NOFOLLOW, read_json_nofollow, write_atomic
from ...output.safefiles import output_error
from .spec import MAX_SAMPLES
from .store import (CHECKSUM, LOCK_FILE, MC_KIND, RECORD_KEYS, SAMPLES_FILE, SUMMARY_FILE, _check,
                    _int, _problems_text, checksum, read_samples, scan)


def is_mc_summary(data) -> bool:
    """A Monte Carlo directory's summary.json (also one written before it had a kind)."""
    return isinstance(data, dict) and (data.get("kind") == MC_KIND or (
        data.get("kind") is None and "root_seed" in data and "variants" in data
        and "samples" in data))


def check_out(out: Path, own: tuple[str, ...] = ()) -> None:
    """Refuse an output directory that is not a Monte Carlo store's, before writing.

    Accepted: an absent or empty directory, or a store (it has samples.jsonl, the lock
    file or a Monte Carlo summary.json, and no other summary.json); other files beside a
    store stay untouched.  `own` : entry names that do not count (the Monte Carlo file
    itself, when it sits in its output directory).  A run directory or any other
    non-empty directory is an `OutputConflictError` (exit 2, nothing written); a path
    that is not a directory an `OutputError` (exit 3).
    """
    try:
        st = os.stat(out)
    except FileNotFoundError:
        return
    except OSError as err:
        raise output_error(err, out) from None
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(str(out), "exists and is not a directory")
    try:
        entries = [e for e in os.listdir(out) if e not in own]
    except OSError as err:
        raise output_error(err, out) from None
    if not entries:
        return
    summary = read_json_nofollow(out / SUMMARY_FILE)
    if is_run_summary(summary):
        raise OutputConflictError(str(out), "is a `cellshape run` directory: a Monte Carlo "
                                  "writes only into an empty directory or a Monte Carlo "
                                  "store; choose another --out")
    if SUMMARY_FILE in entries and not is_mc_summary(summary):
        raise OutputConflictError(str(out), f"holds a {SUMMARY_FILE} that is not a Monte "
                                  "Carlo's; refusing to write into it: choose another --out")
    if SAMPLES_FILE in entries or LOCK_FILE in entries or SUMMARY_FILE in entries:
        return
    raise OutputConflictError(str(out), f"is not empty and not a Monte Carlo store (no "
                              f"{SAMPLES_FILE}; {len(entries)} entries); refusing to write "
                              "into it: choose another --out")


def is_store(directory: str | Path) -> bool:
    """Whether `directory` holds a Monte Carlo store (samples.jsonl or its summary.json)."""
    d = Path(directory)
    summary = read_json_nofollow(d / SUMMARY_FILE)
    if is_run_summary(summary):
        return False
    return is_mc_summary(summary) or (d / SAMPLES_FILE).is_file()


def _lock(out: Path, name: str = LOCK_FILE, command: str = "montecarlo") -> int:
    """The exclusive lock of the output directory `out` (file `name`), held until its
    descriptor is closed; another holder is an `OutputConflictError` naming `command`."""
    import fcntl

    try:
        fd = os.open(out / name, os.O_RDWR | os.O_CREAT | _NOFOLLOW | _CLOEXEC, 0o644)
    except OSError as err:
        raise output_error(err, out / name) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputConflictError(str(out), f"another `cellshape {command}` is writing to this "
                                  "output directory") from None
    return fd


def locked(out: Path) -> bool:
    """True if a `cellshape montecarlo` holds the lock of `out`."""
    from ...output.rundir import lock_held

    return lock_held(Path(out) / LOCK_FILE)


def store_status(directory: str | Path) -> tuple[int, str]:
    """(exit code, one line) of `cellshape status` on a Monte Carlo store.

    The records are verified (checksums, one record per sample, and the seeds from the
    root seed of summary.json): a bad one is an `OutputError` naming its lines.  Exit 0
    for a complete store or one being written, 1 for an incomplete one.
    """
    d = Path(directory)
    summary = read_json_nofollow(d / SUMMARY_FILE)
    summary = summary if is_mc_summary(summary) else None
    root = summary.get("root_seed") if summary else None
    root = root if _int(root) and root >= 0 else None
    records = read_samples(d / SAMPLES_FILE, root_seed=root)
    counts: dict[str, list[int]] = {}
    for r in records:
        c = counts.setdefault(r["variant"], [0, 0])
        c[0] += 1
        c[1] += r["status"] != "completed"
    planned = summary.get("samples") if summary else None
    listed = list((summary or {}).get("variants") or {})
    names = listed + [v for v in counts if v not in listed]
    parts = []
    complete = bool(names) and _int(planned)
    for v in names:
        n, failed = counts.get(v, [0, 0])
        parts.append(f"{v} {n}/{planned if _int(planned) else '?'}"
                     + (f" ({failed} failed)" if failed else ""))
        complete = complete and n >= planned
    running = locked(d)
    state = "running" if running else ("complete" if complete else "incomplete")
    what = f"Monte Carlo store of {summary.get('name')!s}" if summary else "Monte Carlo store"
    seeds = f"seeds checked against root seed {root}" if root is not None else \
        f"seeds not checked: no {SUMMARY_FILE}"
    line = (f"{d}: {state} ({what}; {len(records)} samples verified, {seeds}): "
            + (", ".join(parts) or "no samples yet"))
    return (0 if running or complete else 1), line


def add_checksums(path: str | Path, root_seed: int | None = None) -> int:
    """Give every record of a samples file written before records were checksummed its
    checksum; returns how many were given one.

    The upgrade of an old store, for its owner who trusts it: a record without a checksum
    cannot show that it was not changed.  Everything else is checked first, as `scan`
    does with the records checksummed: JSON, types, one record per sample and, with the
    root seed (default: that of the Monte Carlo summary.json beside the file), each
    sample's seed.  A problem is an `OutputError` naming the lines, the file unchanged
    (a store being written, an `OutputConflictError`).
    Otherwise ``,"checksum":"sha256:..."`` goes before each such line's closing brace
    (every other byte is kept; a torn last line is dropped) and the file is replaced
    atomically.
    """
    path = Path(path)
    if locked(path.parent):
        raise OutputConflictError(str(path.parent), "a `cellshape montecarlo` is writing to "
                                  "this store; add the checksums when it has finished")
    if root_seed is None:
        summary = read_json_nofollow(path.parent / SUMMARY_FILE)
        if is_mc_summary(summary) and _int(summary.get("root_seed")):
            root_seed = summary["root_seed"]
    found = scan(path)
    lines = found.lines[:len(found.lines) - found.torn]
    new, added = [], 0
    for line in lines:
        try:
            record = json.loads(line)
        except ValueError:          # a bad line: `_check` below names it
            record = None
        if (isinstance(record, dict) and CHECKSUM not in record and line.endswith(b"}\n")
                and all(k in record for k in RECORD_KEYS)):
            try:
                tag = f',"{CHECKSUM}":"{checksum(record)}"}}\n'.encode()
            except (TypeError, ValueError):
                tag = None
            if tag is not None:
                line = line[:-2] + tag
                added += 1
        new.append(line)
    checked = _check(path, new, None, root_seed, MAX_SAMPLES)
    if checked.problems:
        raise OutputError(str(path), f"{_problems_text(checked.problems)} (the file is not "
                                     "changed)")
    if added or found.torn:
        try:
            write_atomic(path, lambda fh: fh.write(b"".join(new)))
        except OSError as err:
            raise output_error(err, path) from None
    return added
