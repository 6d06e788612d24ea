"""The results file ``samples.jsonl``: checksummed appends, verified reading, repair (the
output directory's kind, lock and status: `directory`).

Every record carries ``checksum``: ``sha256:`` and the SHA-256 of its other fields as
canonical JSON (sorted keys, no spaces, ASCII).  `scan` checks each line (JSON, types,
checksum, the seed re-derived from the root seed and the variant's name and index) and
the lines together (one record per sample: a copy is a duplicate, two different records
of one sample a conflict); `read_samples` refuses a file with any bad record in one
line naming the line numbers, and `repair` rewrites the file without them (atomically),
so that their samples are run again.  The checksum finds records changed after they were
written (a flipped ``phase3``, a bit error, an edit); it is not a signature: who rewrites
a record and its checksum together is not detected (the seed still is).  A store
written before records were checksummed is refused as such, and `directory.add_checksums`
upgrades it for an owner who trusts it.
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
from ...output.manifest import _CLOEXEC, _NOFOLLOW, write_atomic
from ...output.safefiles import jsonable, output_error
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

