"""The results file ``samples.jsonl``: atomic appends, reading back, the output lock."""
from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from ..errors import OutputConflictError, OutputError
from ..output import jsonable
from .spec import MAX_SAMPLES

log = logging.getLogger(__name__)

SAMPLES_FILE = "samples.jsonl"
LOCK_FILE = ".montecarlo.lock"


class _Appender:
    """Appends whole lines atomically: one os.write of the line on an O_APPEND fd, fsync."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def write(self, record: dict) -> None:
        line = (json.dumps(jsonable(record), separators=(",", ":"), allow_nan=False) + "\n").encode()
        written = os.write(self.fd, line)
        if written != len(line):      # a regular file only does this when the disk is full
            raise OSError(f"short write to the samples file ({written} of {len(line)} bytes)")
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


RECORD_KEYS = ("variant", "index", "seed", "definition", "parameters", "status", "error",
               "outputs", "wall_time_s")
STATUSES = ("completed", "failed", "error")


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _problem(record: dict, variants: dict | None, max_index: int) -> str | None:
    """What is wrong with a parsed record (None: a valid sample record).

    variants : {name: definition fingerprint} of the Monte Carlo reading the file (None:
    any name and fingerprint); max_index : indices must lie in [0, max_index).
    """
    v, i = record["variant"], record["index"]
    if not isinstance(v, str) or not v:
        return f"a variant name (got {v!r})"
    if not _int(i) or not 0 <= i < max_index:
        return f"an integer sample index in [0, {max_index}) (got {i!r})"
    if not _int(record["seed"]) or record["seed"] < 0:
        return f"an integer seed >= 0 (got {record['seed']!r})"
    if not isinstance(record["definition"], str):
        return f"a definition fingerprint string (got {record['definition']!r})"
    if not isinstance(record["parameters"], dict):
        return f"a mapping of drawn parameters (got {record['parameters']!r})"
    if record["status"] not in STATUSES:
        return f"a status, one of {', '.join(STATUSES)} (got {record['status']!r})"
    if record["error"] is not None and not isinstance(record["error"], str):
        return f"an error message or null (got {record['error']!r})"
    if record["outputs"] is not None and not isinstance(record["outputs"], dict):
        return f"a mapping of outputs or null (got {record['outputs']!r})"
    if record["status"] == "completed" and record["outputs"] is None:
        return "outputs for a completed sample (got null)"
    w = record["wall_time_s"]
    if w is not None and (isinstance(w, bool) or not isinstance(w, (int, float)) or w < 0):
        return f"a wall time >= 0 (s) or null (got {w!r})"
    return None


def read_samples(path: str | Path, repair: bool = False, variants: dict | None = None,
                 max_index: int | None = None) -> list[dict]:
    """The records of a samples file, in file order, each checked.

    A last line without its newline, or that does not parse (a write torn by a crash),
    is dropped, and with ``repair`` cut off the file so that its sample is redone.  Any
    other unparsable line, or a record of wrong types or an index outside [0,
    max_index), is an `OutputError` naming the line (the file is damaged; nothing of it
    is counted).  variants : {name: definition fingerprint} of the Monte Carlo reading
    the file: a record of another variant name or fingerprint means the file was written
    by another definition, and the whole file is refused (`OutputError`).
    """
    path = Path(path)
    if not path.exists():
        return []
    limit = MAX_SAMPLES if max_index is None else max_index
    records: list[dict] = []
    offset = 0
    torn_at = None
    with open(path, "rb") as fh:
        lines = fh.readlines()
    for no, line in enumerate(lines, start=1):
        last = no == len(lines)
        try:
            if not line.endswith(b"\n"):
                raise ValueError("unterminated line")
            record = json.loads(line)
            if not isinstance(record, dict) or any(k not in record for k in RECORD_KEYS):
                raise ValueError("not a sample record")
        except (ValueError, UnicodeDecodeError):
            if last:
                torn_at = offset
                break
            raise OutputError(str(path), f"line {no}: expected a JSON sample record (the file "
                                         "is damaged; move it away to start again)") from None
        problem = _problem(record, variants, limit)
        if problem is not None:
            raise OutputError(str(path), f"line {no}: expected {problem} (the file is damaged; "
                                         "move it away to start again)")
        if variants is not None:
            v = record["variant"]
            if v not in variants:
                raise OutputConflictError(str(path), f"line {no}: expected samples of this Monte Carlo "
                                             f"file's variants ({', '.join(variants)}; got "
                                             f"{v!r}): the file was written by another "
                                             "definition; use another --out")
            if record["definition"] != variants[v]:
                raise OutputConflictError(str(path), f"variant {v}: expected samples of the same Monte "
                                             "Carlo definition (the file or its base scenario "
                                             "changed since these samples; use another --out)")
        records.append(record)
        offset += len(line)
    if torn_at is not None:
        log.warning("%s: dropping a torn last line (%d bytes); its sample is redone",
                    path, len(lines[-1]))
        if repair:
            os.truncate(path, torn_at)
    return records


def _lock(out: Path) -> int:
    import fcntl

    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputConflictError(str(out), "another `cellshape montecarlo` is writing to this "
                                    "output directory") from None
    return fd

