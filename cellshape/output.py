"""Result files of a run: CSV time series, node arrays, summary, plots, GIF and VTK.

The time loop hands rows and node arrays to a `RunWriter`; nothing here is on the hot path
except `RunWriter.record`, which appends to an open CSV file (flushed each output time, so
a run that dies keeps every row written so far) and keeps the node arrays in lists.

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
import json
import math
import os
import platform
from importlib import metadata
from pathlib import Path

import numpy as np

from . import __version__


def package_versions() -> dict[str, str]:
    names = ["numpy", "scipy", "scikit-fem", "shapely", "matplotlib", "imageio", "pyyaml"]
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
        json.dump(_jsonable(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


class RunWriter:
    """Streams a run's records to `out_dir`; `close` writes the arrays and the summary."""

    def __init__(self, out_dir: str | Path, columns: list[str], scenario_yaml: str):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "scenario.yaml").write_text(scenario_yaml, encoding="utf-8")
        self.columns = columns
        self._csv_file = open(self.dir / "timeseries.csv", "w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(columns)
        self.times: list[float] = []
        self.nodes: list[list[np.ndarray]] = []
        self._csv_file.flush()
        self._committed = self._csv_file.tell()   # CSV bytes of complete output times

    def record(self, t: float, rows: list[list], nodes: list[np.ndarray]) -> None:
        """One output time: CSV rows (one per cell) and each cell's nodes (N_i, 2).

        An exception in the middle (Ctrl-C) leaves a part-written output time; `close`
        cuts the CSV back to the last complete one, so CSV and NPZ always agree.
        """
        frame = [n.copy() for n in nodes]
        self._csv.writerows([[_csv_value(v) for v in row] for row in rows])
        self._csv_file.flush()
        self.times.append(t)
        self.nodes.append(frame)
        self._committed = self._csv_file.tell()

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
            self._csv_file.flush()
            if len(self.nodes) > len(self.times):
                self.nodes = self.nodes[: len(self.times)]
            if self._csv_file.tell() != self._committed or len(self.times) != len(self.nodes):
                self._csv_file.truncate(self._committed)
            self._csv_file.close()
        self.write_arrays()
        write_json_atomic(self.dir / "summary.json", summary)


def _csv_value(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest exact round-trip: bit-identical files across runs
    return v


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
