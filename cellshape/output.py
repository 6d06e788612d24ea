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
- PNG plots and ``animation.gif`` (`plots`), ``fields/*.vtu`` + ``fields.pvd`` (`write_vtk`).
"""
from __future__ import annotations

import csv
import functools
import io
import json
import math
import os
import platform
import re
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from . import __version__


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


def write_json_atomic(path: Path, data: dict) -> None:
    """Write JSON so a reader never sees a half-written file (write, fsync, rename)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(jsonable(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def jsonable(obj):
    """obj with numpy scalars and arrays as Python numbers and lists, tuples as lists, keys
    as strings and non-finite floats as None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    return obj


class RunWriter:
    """Streams a run's records to `out_dir`; `close` writes the arrays and the summary."""

    #: The formatted CSV rows are written to the file (and flushed to the OS) when this
    #: many seconds of wall time have passed since the last write, and on `close`: one
    #: system call per ~0.5 s instead of one per output time.
    FLUSH_SECONDS = 0.5

    def __init__(self, out_dir: str | Path, columns: list[str], scenario_yaml: str):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "scenario.yaml").write_text(scenario_yaml, encoding="utf-8")
        self.columns = columns
        self._csv_file = open(self.dir / "timeseries.csv", "wb")
        self._pending: list[bytes] = []           # formatted, not yet handed to the file
        self._last_flush = time.monotonic()
        self.times: list[float] = []
        self.nodes: list[list[np.ndarray]] = []
        self._ends: list[int] = [0]               # CSV bytes after the header and each output
        self._ends[0] = self._write([columns])
        self.flush()

    def _write(self, rows) -> int:
        """Queue CSV rows (flushed every FLUSH_SECONDS); returns the CSV's length after them."""
        data = "".join([_csv_line(row) for row in rows]).encode("utf-8")
        self._pending.append(data)
        if time.monotonic() - self._last_flush >= self.FLUSH_SECONDS:
            self.flush()
        return self._ends[-1] + len(data)

    def flush(self) -> None:
        """Hand the queued rows to the file and flush it to the OS."""
        if self._pending:
            self._csv_file.write(b"".join(self._pending))
            self._pending.clear()
        self._csv_file.flush()                    # in the OS: kept even if the process dies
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

    def write_arrays(self) -> None:
        arrays = {"t": np.asarray(self.times, dtype=float)}
        n_cells = len(self.nodes[0]) if self.nodes else 0
        for i in range(n_cells):
            arrays[f"cell{i}"] = np.stack([frame[i] for frame in self.nodes])
        tmp = self.dir / "cells.tmp.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, self.dir / "cells.npz")

    def close(self, summary: dict) -> None:
        """Flush the CSV, write cells.npz and summary.json (even for a failed run)."""
        if not self._csv_file.closed:
            self._complete()
            self._csv_file.close()
        self.write_arrays()
        write_json_atomic(self.dir / "summary.json", summary)


def _csv_value(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest exact round-trip: bit-identical files across runs
    return v


def _csv_line(row) -> str:
    """One CSV line, as ``csv.writer`` (default dialect) writes ``[_csv_value(v) for v in row]``.

    Numbers (the bulk of a row) are formatted directly; a row with text that needs
    quoting goes through the csv module.
    """
    fields = []
    for v in row:
        if isinstance(v, (float, np.floating)):
            fields.append(repr(float(v)))
        elif v is None:
            fields.append("")
        elif isinstance(v, str):
            if _NEEDS_QUOTES.search(v) or v == "":
                return _csv_line_slow(row)
            fields.append(v)
        elif isinstance(v, (int, np.integer)):
            fields.append(str(int(v)) if not isinstance(v, bool) else str(v))
        else:
            return _csv_line_slow(row)
    return ",".join(fields) + "\r\n"


_NEEDS_QUOTES = re.compile(r'[,"\r\n]')     # what the default dialect quotes


def _csv_line_slow(row) -> str:
    buf = io.StringIO(newline="")
    csv.writer(buf).writerow([_csv_value(v) for v in row])
    return buf.getvalue()


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """timeseries.csv as columns: numeric columns as float arrays, others as str arrays."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    columns = {}
    for j, name in enumerate(header):
        values = [r[j] for r in body]
        try:
            columns[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            columns[name] = np.array(values)
    return columns
