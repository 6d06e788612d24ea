"""The results file ``samples.jsonl``: checksummed appends, verified reading, repair, the
output directory's kind and lock.

Every record carries ``checksum``: ``sha256:`` and the SHA-256 of its other fields as
canonical JSON (sorted keys, no spaces, ASCII).  `scan` checks each line (JSON, types,
checksum, the seed re-derived from the root seed and the variant's name and index) and
the lines together (one record per sample: a copy is a duplicate, two different records
of one sample a conflict); `read_samples` refuses a file with any bad record in one
line naming the line numbers, and `repair` rewrites the file without them (atomically),
so that their samples are run again.  The checksum finds records changed after they were
written (a flipped ``phase3``, a bit error, an edit); it is not a signature: who rewrites
a record and its checksum together is not detected (the seed still is).  A store
written before records were checksummed is refused as such, and `add_checksums` upgrades
it for an owner who trusts it.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import stat
from pathlib import Path

from ...support.errors import OutputConflictError, OutputError
from ...output.manifest import write_atomic
from ...output.rundir import is_run_summary
from ...output.safefiles import jsonable, output_error, read_json_nofollow
from .spec import MAX_SAMPLES, run_seed

log = logging.getLogger(__name__)

SAMPLES_FILE = "samples.jsonl"
LOCK_FILE = ".montecarlo.lock"
SUMMARY_FILE = "summary.json"
#: Marks a Monte Carlo directory's summary.json (a run's has ``cellshape run``).
MC_KIND = "cellshape montecarlo"
#: The figures `cellshape montecarlo` draws into its directory.
PLOT_FILES = ("phase3_probability.png", "phase_durations.png", "phase3_tolerance.png")
CHECKSUM = "checksum"
PRE_CHECKSUM = ("no record has a checksum ({n} records): a store written before records "
                "were checksummed; to keep its samples, give them their checksums (docs/"
                "usage.md, \"Monte Carlo stores\"); --repair would run every sample again")
REPAIR_HINT = ("run the same `cellshape montecarlo` command with --repair to drop them "
               "and rerun their samples")

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


def checksum(record: dict) -> str:
    """``sha256:<hex>`` of the record's fields but ``checksum``, as canonical JSON."""
    body = {k: v for k, v in record.items() if k != CHECKSUM}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode("ascii")).hexdigest()


def encode(record: dict) -> bytes:
    """The line of a record: compact JSON, its checksum as the last field, a newline."""
    rec = jsonable(record)
    rec.pop(CHECKSUM, None)
    rec[CHECKSUM] = checksum(rec)
    return (json.dumps(rec, separators=(",", ":"), allow_nan=False) + "\n").encode()


class _Appender:
    """Appends whole lines atomically: one os.write of the line on an O_APPEND fd, fsync.
    A symlink at the file's name is refused (not followed); an OSError is an OutputError."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | _NOFOLLOW
                              | _CLOEXEC, 0o644)
        except OSError as err:
            raise output_error(err, path) from None

    def write(self, record: dict) -> None:
        line = encode(record)
        try:
            written = os.write(self.fd, line)
            if written != len(line):      # a regular file only does this when the disk is full
                raise OutputError(str(self.path), f"short write ({written} of {len(line)} "
                                  "bytes; is the disk full?)")
            os.fsync(self.fd)
        except OSError as err:
            raise output_error(err, self.path) from None

    def close(self) -> None:
        os.close(self.fd)


RECORD_KEYS = ("variant", "index", "seed", "definition", "parameters", "status", "error",
               "outputs", "wall_time_s")
STATUSES = ("completed", "failed", "error")


def _int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _problem(record: dict, max_index: int) -> str | None:
    """What is wrong with the types of a parsed record (None: none).

    max_index : indices must lie in [0, max_index).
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


def _no_constant(name):
    raise ValueError(f"{name} is not JSON")


def _lines_text(lines) -> str:
    lines = list(lines)
    if len(lines) == 1:
        return f"line {lines[0]}"
    return "lines " + ", ".join(map(str, lines[:-1])) + f" and {lines[-1]}"


@dataclasses.dataclass
class Scan:
    """What `scan` found: the good records (file order, one per sample), their line
    numbers, the bad lines with what is wrong, and a torn last line."""

    records: list
    line_numbers: list
    problems: list                 # (line numbers, what is wrong): the lines to drop
    lines: list                    # the raw lines (bytes), for `repair`
    torn: bool = False
    unchecked: int = 0             # well-formed records without a checksum

    @property
    def pre_checksum(self) -> bool:
        """True if no record has a checksum and that is all that is wrong: a store
        written before records were checksummed (`add_checksums` upgrades it)."""
        n = len(self.lines) - self.torn
        return n > 0 and self.unchecked == n == len(self.problems)

    @property
    def bad_lines(self) -> set[int]:
        return {no for lines, _ in self.problems for no in lines}


def scan(path: str | Path, variants: dict | None = None, root_seed: int | None = None,
         max_index: int | None = None) -> Scan:
    """Check every line of a samples file (see the module docstring).

    variants : {name: definition fingerprint} of the Monte Carlo reading the file (None:
    any name; the records of one variant must then share a fingerprint): a record (with
    a valid checksum) of another name or fingerprint means the file was written by
    another definition: the whole file is refused (`OutputConflictError`, exit 2).
    root_seed : the Monte Carlo's root seed, to re-derive each sample's seed (None: not
    checked).  A last line without its newline, or that does not parse (a write torn by
    a crash), is not a problem: it is dropped (``torn``).
    """
    path = Path(path)
    limit = MAX_SAMPLES if max_index is None else max_index
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW | _CLOEXEC)
    except FileNotFoundError:
        return Scan([], [], [], [])
    except OSError as err:
        raise output_error(err, path) from None
    try:
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise OutputError(str(path), "is not a regular file")
            lines = fh.readlines()
    except OSError as err:
        raise output_error(err, path) from None
    return _check(path, lines, variants, root_seed, limit)


def _check(path: Path, lines: list[bytes], variants: dict | None, root_seed: int | None,
           limit: int) -> Scan:
    """`scan` of the lines of the file at `path`."""
    problems: list[tuple[tuple[int, ...], str]] = []
    good: dict[tuple[str, int], list[tuple[int, dict, str]]] = {}
    definitions: dict[str, str] = {}
    torn = False
    unchecked = 0
    for no, line in enumerate(lines, start=1):
        try:
            if not line.endswith(b"\n"):
                raise ValueError("unterminated line")
            record = json.loads(line, parse_constant=_no_constant)
            if not isinstance(record, dict) or any(k not in record for k in RECORD_KEYS):
                raise ValueError("not a sample record")
        except (ValueError, UnicodeDecodeError, RecursionError):
            if no == len(lines):
                torn = True
                break
            problems.append(((no,), "expected a JSON sample record"))
            continue
        what = _problem(record, limit)
        if what is not None:
            problems.append(((no,), f"expected {what}"))
            continue
        v, i = record["variant"], record["index"]
        if CHECKSUM not in record:
            problems.append(((no,), "expected a checksum (a record written without one, "
                                    "or edited)"))
            unchecked += 1
            continue
        try:
            ok = record[CHECKSUM] == checksum(record)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            problems.append(((no,), f"the checksum does not match the record of sample {i} "
                                    f"of {v} (it was changed after it was written)"))
            continue
        if variants is not None:
            if v not in variants:
                raise OutputConflictError(str(path), f"line {no}: expected samples of this Monte "
                                          f"Carlo file's variants ({', '.join(variants)}; got "
                                          f"{v!r}): the file was written by another "
                                          "definition; use another --out")
            if record["definition"] != variants[v]:
                raise OutputConflictError(str(path), f"variant {v}: expected samples of the same "
                                          "Monte Carlo definition (the file or its base "
                                          "scenario changed since these samples; use another "
                                          "--out)")
        elif definitions.setdefault(v, record["definition"]) != record["definition"]:
            raise OutputConflictError(str(path), f"line {no}: variant {v}: expected samples of "
                                      "one Monte Carlo definition (the file mixes two)")
        if root_seed is not None:
            seed = run_seed(root_seed, v, i)
            if record["seed"] != seed:
                problems.append(((no,), f"the seed of sample {i} of {v} (root seed "
                                        f"{root_seed}), {seed}; got {record['seed']}"))
                continue
        outcome = {k: x for k, x in record.items() if k not in (CHECKSUM, "wall_time_s")}
        good.setdefault((v, i), []).append((no, record, checksum(outcome)))
    keep: list[tuple[int, dict]] = []
    for (v, i), entries in good.items():
        if len(entries) > 1:
            nos = [no for no, _, _ in entries]
            if len({digest for _, _, digest in entries}) == 1:      # copies: keep the first
                problems.append((tuple(nos[1:]), f"one record each ({_lines_text(nos)} are "
                                                 f"sample {i} of {v}, the same outcome)"))
            else:                                   # which one is right is not known: none
                problems.append((tuple(nos), f"one record each ({_lines_text(nos)} are "
                                             f"different records of sample {i} of {v})"))
                continue
        keep.append(entries[0][:2])
    keep.sort(key=lambda e: e[0])
    problems.sort(key=lambda p: p[0][0])
    return Scan([r for _, r in keep], [no for no, _ in keep], problems, lines, torn, unchecked)


def describe(path: str | Path, problems: list, limit: int = 4) -> str:
    """One line: the bad lines and what is wrong with them, and the repair hint."""
    bad = len({no for lines, _ in problems for no in lines})
    return (f"{_problems_text(problems, limit)} ({bad} bad record{'s' if bad > 1 else ''}, "
            f"nothing of the file is counted: {REPAIR_HINT})")


def _problems_text(problems: list, limit: int = 4) -> str:
    parts = []
    for lines, what in problems[:limit]:
        parts.append(f"{_lines_text(lines)}: {what}")
    more = len(problems) - limit
    if more > 0:
        n = sum(len(lines) for lines, _ in problems[limit:])
        parts.append(f"and {more} more problem{'s' if more > 1 else ''} ({n} line"
                     f"{'s' if n > 1 else ''})")
    return "; ".join(parts)


def read_samples(path: str | Path, variants: dict | None = None, max_index: int | None = None,
                 root_seed: int | None = None, truncate_torn: bool = False) -> list[dict]:
    """The verified records of a samples file, in file order, one per sample.

    Any bad record (see `scan`) is an `OutputError` naming its line (nothing of the file
    is counted); a store of another definition an `OutputConflictError`.  A torn last
    line is dropped, and with ``truncate_torn`` cut off the file so that its sample is
    redone.
    """
    path = Path(path)
    found = scan(path, variants, root_seed, max_index)
    if found.pre_checksum:
        raise OutputError(str(path), PRE_CHECKSUM.format(n=found.unchecked))
    if found.problems:
        raise OutputError(str(path), describe(path, found.problems))
    if found.torn:
        log.warning("%s: dropping a torn last line (%d bytes); its sample is redone",
                    path, len(found.lines[-1]))
        if truncate_torn:
            try:
                os.truncate(path, sum(len(line) for line in found.lines[:-1]))
            except OSError as err:
                raise output_error(err, path) from None
    return found.records


def repair(path: str | Path, variants: dict | None = None, root_seed: int | None = None) -> Scan:
    """Drop every bad record and a torn last line: the file rewritten atomically with the
    good lines, byte for byte, in their order.  Returns what `scan` found before."""
    path = Path(path)
    found = scan(path, variants, root_seed)
    if not found.problems and not found.torn:
        return found
    bad = found.bad_lines
    n = len(found.lines) - (1 if found.torn else 0)
    kept = [found.lines[no - 1] for no in range(1, n + 1) if no not in bad]
    try:
        write_atomic(path, lambda fh: fh.write(b"".join(kept)))
    except OSError as err:
        raise output_error(err, path) from None
    if found.problems:
        log.warning("%s: dropped %d bad record%s (%s); their samples are run again", path,
                    len(bad), "s" if len(bad) > 1 else "",
                    "; ".join(f"{_lines_text(lines)}: {what}" for lines, what in found.problems))
    return found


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


# ---------------------------------------------------------------------------------------
# The output directory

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
