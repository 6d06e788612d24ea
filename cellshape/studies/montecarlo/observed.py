"""Observed transits: the CSV format in which a user gives cellshape the cells they saw.

One row per observed cell, a header row naming the columns (any order)::

    # tolerance_um: 0.5
    # frame_interval_min: 0.07
    group,phase3,phase1_min,phase2_min,phase3_min,phase4_min,transit_min,barrier
    v10,1,5.32,4.10,3.01,2.87,15.30,0
    v10,0,5.18,5.02,,2.94,13.14,0

Columns (durations in min; a blank cell is a phase that did not occur):

* ``phase3`` (required): 1 if the cell fell back in the barrier (phase 3), else 0.
* ``phase1_min`` ... ``phase4_min`` (required columns): the duration of each phase
  (docs/model.md's phases 1-4).  ``phase3_min`` must be blank or 0 where ``phase3`` is 0;
  it may be blank where ``phase3`` is 1 (the duration was not measured).
* ``transit_min`` (optional): the whole transit's duration.
* ``barrier`` (optional): the index of the barrier (0 for the first).
* ``group`` (optional; ``mechanism`` is read as its synonym): the group the cell belongs
  to (a mechanism, a cell line); a Monte Carlo compares a group with the variant of the
  same name.

Lines starting with ``#`` are comments; a comment ``# key: value`` before the header is
kept as metadata (state there the fall-back tolerance and the frame interval with which
the cells were labelled: the model must be observed the same way).  A file that cannot be
used is a one-line `ScenarioError` (exit 2) naming the file, the row and the column.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

from ...support.errors import ScenarioError

PHASES = ("1", "2", "3", "4")
DURATION_COLUMNS = tuple(f"phase{ph}_min" for ph in PHASES)
REQUIRED = ("phase3",) + DURATION_COLUMNS
OPTIONAL = ("transit_min", "barrier", "group")
SYNONYMS = {"mechanism": "group"}
#: The group of the rows of a file without a ``group`` column.
NO_GROUP = "observed"


@dataclass(frozen=True)
class Transit:
    """One observed cell: ``phase3`` (0/1), the durations (min; None: the phase did not
    occur or was not measured), and the optional columns."""

    phase3: int
    durations: dict[str, float | None]          # {"1": min, ..., "4": min}
    transit_min: float | None = None
    barrier: int | None = None
    group: str = NO_GROUP


@dataclass(frozen=True)
class Observed:
    """The rows of an observed-transit CSV file, and the ``# key: value`` metadata."""

    path: str
    transits: tuple[Transit, ...]
    metadata: dict[str, str] = field(default_factory=dict)
    has_groups: bool = False

    def groups(self) -> dict[str, list[Transit]]:
        """{group: its transits}, groups in the order they first appear."""
        out: dict[str, list[Transit]] = {}
        for t in self.transits:
            out.setdefault(t.group, []).append(t)
        return out


def read(path: str | Path) -> Observed:
    """Read and check an observed-transit CSV file (the module docstring)."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ScenarioError(source, "", "an observed-transit CSV file (no such file)") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(source, "", f"a readable UTF-8 CSV file ({type(err).__name__})") \
            from None
    metadata: dict[str, str] = {}
    lines = text.splitlines()
    body: list[tuple[int, str]] = []
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if stripped.startswith("#"):
            if not body and ":" in stripped:
                key, _, value = stripped[1:].partition(":")
                metadata[key.strip()] = value.strip()
            continue
        if stripped:
            body.append((number, line))
    if not body:
        raise ScenarioError(source, "", "a header row and at least one row of observed transits "
                            "(the file is empty)")
    header_line, header_text = body[0]
    header = [SYNONYMS.get(h.strip(), h.strip()) for h in next(csv.reader([header_text]))]
    for column in REQUIRED:
        if column not in header:
            raise ScenarioError(source, f"line {header_line} (header)", f"a column {column!r} "
                                f"(the columns are {', '.join(REQUIRED)}, and optionally "
                                f"{', '.join(OPTIONAL)})", ",".join(header))
    unknown = [h for h in header if h not in REQUIRED + OPTIONAL]
    if unknown:
        raise ScenarioError(source, f"line {header_line} (header), column {unknown[0]!r}",
                            "one of " + ", ".join(REQUIRED + OPTIONAL + tuple(SYNONYMS)))
    if len(set(header)) != len(header):
        twice = next(h for h in header if header.count(h) > 1)
        raise ScenarioError(source, f"line {header_line} (header), column {twice!r}",
                            "each column once")
    if len(body) == 1:
        raise ScenarioError(source, "", "at least one row of observed transits after the header")
    transits = []
    for row_number, (line_number, line) in enumerate(body[1:], start=1):
        cells = next(csv.reader([line]))
        where = f"row {row_number} (line {line_number})"
        if len(cells) != len(header):
            raise ScenarioError(source, where, f"{len(header)} fields (the header's), "
                                f"got {len(cells)}")
        row = dict(zip(header, (c.strip() for c in cells)))
        transits.append(_transit(source, where, row))
    return Observed(source, tuple(transits), metadata, "group" in header)


def _transit(source: str, where: str, row: dict[str, str]) -> Transit:
    phase3 = row["phase3"]
    if phase3 not in ("0", "1"):
        raise ScenarioError(source, f"{where}, column phase3", "0 or 1", phase3)
    durations = {ph: _number(source, where, f"phase{ph}_min", row[f"phase{ph}_min"])
                 for ph in PHASES}
    if phase3 == "0" and durations["3"]:
        raise ScenarioError(source, f"{where}, column phase3_min", "blank or 0 where phase3 "
                            "is 0 (no phase 3)", row["phase3_min"])
    if phase3 == "0":
        durations["3"] = None
    transit = _number(source, where, "transit_min", row.get("transit_min", ""))
    barrier = row.get("barrier", "")
    if barrier and not barrier.isdigit():
        raise ScenarioError(source, f"{where}, column barrier", "an integer >= 0 (the "
                            "barrier's index) or blank", barrier)
    group = row.get("group") or NO_GROUP
    return Transit(int(phase3), durations, transit, int(barrier) if barrier else None, group)


def _number(source: str, where: str, column: str, text: str) -> float | None:
    """A duration in min (None when blank)."""
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        raise ScenarioError(source, f"{where}, column {column}", "a duration in min (a "
                            "number >= 0) or blank", text)
    return value


def write(path: str | Path, rows: list[dict], metadata: dict | None = None) -> None:
    """Write transits (dicts with the columns above; NaN or None for blank) as an
    observed-transit CSV file, with ``# key: value`` metadata lines first."""
    columns = ["group", *REQUIRED, "transit_min", "barrier"]
    present = [c for c in columns if any(c in r for r in rows)]
    lines = [f"# {k}: {v}" for k, v in (metadata or {}).items()]
    lines.append(",".join(present))
    for r in rows:
        cells = []
        for c in present:
            v = r.get(c)
            blank = v is None or (isinstance(v, float) and not math.isfinite(v))
            cells.append("" if blank else str(int(v)) if c in ("phase3", "barrier")
                         else f"{v:.6g}" if isinstance(v, float) else str(v))
        lines.append(",".join(cells))
    from ...output.manifest import write_atomic

    text = ("\n".join(lines) + "\n").encode("utf-8")
    write_atomic(Path(path), lambda fh: fh.write(text))


def matches(observed: Observed, variants) -> dict[str, list[str]]:
    """{group: the variants it is compared with}: a file without a ``group`` column (one
    group, `NO_GROUP`) with every variant of `variants` (names, in order); a group with
    the variant of its name ([] when there is none)."""
    names = list(variants)
    if not observed.has_groups:
        return {NO_GROUP: names}
    return {g: [g] if g in names else [] for g in observed.groups()}


def durations(transits) -> dict[str, list[float]]:
    """{phase: the durations (min) of `transits` where that phase occurred and was timed}."""
    return {ph: [t.durations[ph] for t in transits if t.durations[ph] is not None]
            for ph in PHASES}
