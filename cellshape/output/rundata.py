"""A run directory read back: what the figures and the animation are drawn from.

Everything comes from the files a run writes (`output`, `snapshots`): ``scenario.yaml``
(and from it the mesh and the channel, rebuilt exactly), ``timeseries.csv``, ``cells.npz``
and ``snapshots/``.  A finished, failed or interrupted run's directory all read the same
way: the output times are those recorded in full in ``cells.npz``.

`load` checks every file before anything is drawn (`read_timeseries` row by row; the
arrays' shapes, dtypes and finiteness, their agreement with each other and with the
scenario): a damaged file is one OutputError naming it and the line or the array (exit
3), and no figure is drawn from half a file.  Arrays are never unpickled.
"""
from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import snapshots
from ..support.errors import OutputError, ScenarioError

# Everything drawn from a run directory reads it here first: a character the figures' font
# lacks (an emoji of a scenario's name, in the titles) is drawn as a box, without
# matplotlib's warning for each glyph.
warnings.filterwarnings("ignore", message=r"Glyph \d+ .*missing from (current )?font",
                        category=UserWarning)

#: Colours of the phenotypes (fill) in every figure; others get the next of `EXTRA`.
PHENOTYPE_COLOURS = {"fibroblast": "#2ca02c", "myofibroblast": "#9467bd"}
EXTRA = ["#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22"]


@dataclass
class RunData:
    dir: Path
    scenario: object                      # scenario.Scenario
    times: np.ndarray                      # (n_out,) min
    nodes: list[np.ndarray]                # per cell (n_out, N_i, 2) um
    columns: dict[str, np.ndarray]         # timeseries.csv
    snaps: dict[str, np.ndarray]           # snapshots (memory-mapped)

    @property
    def n_out(self) -> int:
        return len(self.times)

    @property
    def n_cells(self) -> int:
        return len(self.nodes)

    def frame_nodes(self, k: int) -> list[np.ndarray]:
        return [np.asarray(n[k]) for n in self.nodes]

    @functools.cached_property
    def mesh(self):
        from ..simulation.loop import build_mesh

        return build_mesh(self.scenario)

    @functools.cached_property
    def channel(self):
        from ..simulation.loop import build_channel

        return build_channel(self.scenario)

    @property
    def sources(self) -> np.ndarray:
        return np.array([[s.x, s.y] for s in self.scenario.signal.sources], float).reshape(-1, 2)

    def column(self, name: str, cell: int) -> np.ndarray:
        """A timeseries.csv column of one cell, over the output times (n_out,)."""
        mine = self.columns["cell"] == cell
        return self.columns[name][mine][: self.n_out]

    @functools.cached_property
    def phenotypes(self) -> np.ndarray:
        """(n_out, n_cells) phenotype label of each cell at each output time."""
        out = np.empty((self.n_out, self.n_cells), dtype=object)
        for i in range(self.n_cells):
            labels = self.column("phenotype", i)
            out[: len(labels), i] = labels
            out[len(labels):, i] = labels[-1] if len(labels) else "fibroblast"
        return out

    def phenotype_colour(self, label: str) -> str:
        if label in PHENOTYPE_COLOURS:
            return PHENOTYPE_COLOURS[label]
        others = sorted(set(self.phenotypes.ravel()) - set(PHENOTYPE_COLOURS))
        return EXTRA[others.index(label) % len(EXTRA)]


#: timeseries.csv columns the figures read; the rest of a run's columns are read as found
REQUIRED_COLUMNS = ("t", "cell", "phenotype", "csi", "area_ratio")
CHANNEL_COLUMNS = ("speed", "hertz_load", "wall_stress", "front", "rear")
TEXT_COLUMNS = ("phenotype",)

#: snapshot name -> its dimensions after the output time (see `snapshots`)
SNAPSHOT_DIMS = {"t": (), "c": ("vertices",), "u": ("vertices", 2),
                 "sources_on": ("sources",), "wound": (None, 2)}


def _damaged(path: Path, problem: str) -> OutputError:
    return OutputError(str(path), f"{problem} (a damaged results file: rerun, or draw from "
                                  "an intact copy)")


def read_timeseries(path: Path, n_cells: int) -> dict[str, np.ndarray]:
    """timeseries.csv as columns (numbers as float arrays, an empty field NaN; the text
    columns as str arrays), checked: a header with the columns the figures read, every row
    as long as the header, every number a number, every ``cell`` one of the run's cells.
    Anything else is an OutputError naming the file and the line (exit 3)."""
    import csv

    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise _damaged(path, f"cannot be read as UTF-8 CSV ({type(err).__name__})") from None
    if not rows or not rows[0]:
        raise _damaged(path, "line 1: expected a header row, got an empty file")
    header, body = rows[0], rows[1:]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing or len(set(header)) != len(header):
        raise _damaged(path, "line 1: expected a header with the columns "
                       + ", ".join(REQUIRED_COLUMNS) + " (each once)"
                       + (f", missing {', '.join(missing)}" if missing else ", got repeated names"))
    for n, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise _damaged(path, f"line {n}: expected {len(header)} fields, got {len(row)}"
                           + (" (the file ends mid-row)" if n == len(rows) else ""))
    columns = {}
    for j, name in enumerate(header):
        values = [r[j] for r in body]
        if name in TEXT_COLUMNS:
            columns[name] = np.array(values, dtype=str)
            continue
        out = np.empty(len(values))
        for n, v in enumerate(values):
            try:
                out[n] = float(v) if v != "" else np.nan
            except ValueError:
                raise _damaged(path, f"line {n + 2}, column {name}: expected a number") from None
        columns[name] = out
    cells = columns["cell"]
    bad = np.flatnonzero(~np.isin(cells, np.arange(n_cells)))
    if len(bad):
        raise _damaged(path, f"line {bad[0] + 2}, column cell: expected a cell index in "
                       f"[0, {n_cells - 1}] (the run's {n_cells} cells)" if n_cells else
                       f"line {bad[0] + 2}: expected no rows (the run has no cells)")
    return columns


def _read_nodes(path: Path, n_cells: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """cells.npz's output times and node arrays, checked (never unpickled)."""
    import zipfile

    try:
        arrays = np.load(path, allow_pickle=False)
        if not hasattr(arrays, "files"):                  # a single .npy array
            raise _damaged(path, "expected a .npz archive of arrays, got one array")
        with arrays:
            names = set(arrays.files)
            wanted = ["t"] + [f"cell{i}" for i in range(n_cells)]
            missing = [n for n in wanted if n not in names]
            if missing:
                raise _damaged(path, "expected the arrays " + ", ".join(wanted[:4])
                               + (", ..." if len(wanted) > 4 else "")
                               + f", missing {', '.join(missing[:3])}")
            times = arrays["t"]
            nodes = [arrays[f"cell{i}"] for i in range(n_cells)]
    except OutputError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
        raise _damaged(path, f"cannot be read as a .npz archive of numeric arrays "
                       f"({type(err).__name__})") from None
    if times.ndim != 1 or times.dtype.kind not in "fiu" or not np.isfinite(times).all():
        raise _damaged(path, f"t: expected a 1-D array of finite times, got shape "
                       f"{times.shape}, dtype {times.dtype}")
    for i, a in enumerate(nodes):
        if (a.ndim != 3 or a.shape[0] != len(times) or a.shape[2] != 2
                or a.shape[1] < 3 or a.dtype.kind not in "fiu"):
            raise _damaged(path, f"cell{i}: expected a ({len(times)}, N, 2) array of node "
                           f"coordinates, got shape {a.shape}, dtype {a.dtype}")
        if not np.isfinite(a).all():
            raise _damaged(path, f"cell{i}: expected finite node coordinates")
    return np.asarray(times, float), [np.asarray(a) for a in nodes]


def _read_snapshots(d: Path) -> dict[str, np.ndarray]:
    """The snapshot arrays (memory-mapped, never unpickled), each checked: dtype, number of
    dimensions, the same number of output times in each, finite values."""
    folder = d / snapshots.FOLDER
    snaps = {}
    for name, (dtype, _) in snapshots.FIELDS.items():
        path = folder / f"{name}.npy"
        if not path.is_file():
            continue
        try:
            a = np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, EOFError) as err:
            raise _damaged(path, f"cannot be read as a .npy array ({type(err).__name__})") from None
        dims = SNAPSHOT_DIMS[name]
        if (not isinstance(a, np.ndarray) or a.dtype != np.dtype(dtype)
                or a.ndim != 1 + len(dims)
                or any(isinstance(k, int) and a.shape[1 + j] != k for j, k in enumerate(dims))):
            raise _damaged(path, f"expected a {np.dtype(dtype).name} array of "
                           f"{1 + len(dims)} dimensions (output times, "
                           f"{', '.join(str(k) for k in dims) or 'nothing else'}), got "
                           f"{getattr(a, 'dtype', '?')} of shape {getattr(a, 'shape', '?')}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise _damaged(path, "expected finite values")
        snaps[name] = a
    counts = {len(a) for a in snaps.values()}
    if len(counts) > 1:
        raise _damaged(folder, "expected the same number of output times in every array, got "
                       + ", ".join(f"{n} {len(a)}" for n, a in snaps.items()))
    return snaps


def load(out_dir: str | Path) -> RunData:
    """Read a run directory, checking every file before anything is drawn from it.

    A directory without a run's files is a ScenarioError (exit 2); a damaged file (cut,
    emptied, not the arrays a run writes, inconsistent with the others) an OutputError
    naming the file, and the line or the array (exit 3).
    """
    from ..scenario import schema as scen

    d = Path(out_dir)
    for name in ("scenario.yaml", "timeseries.csv", "cells.npz"):
        if not (d / name).is_file():
            raise ScenarioError(str(d), name, "a cellshape run directory (scenario.yaml, "
                                "timeseries.csv, cells.npz)", "missing")
    with warnings.catch_warnings():           # the run warned already
        warnings.simplefilter("ignore", scen.ScenarioWarning)
        path = d / "scenario.yaml"         # not the file the user named: quoted once a scenario
        s = scen.from_data(scen.read_unquoted(path, str(path)), str(path))
    n_cells = len(s.cells)
    times, nodes = _read_nodes(d / "cells.npz", n_cells)
    snaps = _read_snapshots(d)
    if "t" in snaps:                     # an interrupted run: the output times in both
        n = min(len(times), len(snaps["t"]))
        times, nodes = times[:n], [a[:n] for a in nodes]
    columns = read_timeseries(d / "timeseries.csv", n_cells)
    for i in range(n_cells):
        rows = int(np.count_nonzero(columns["cell"] == i))
        if rows < len(times):
            raise _damaged(d / "timeseries.csv", f"cell {i}: expected a row at each of the "
                           f"{len(times)} output times of cells.npz, got {rows}"
                           + (" (the file has a header only)" if not len(columns["cell"]) else ""))
    run = RunData(d, s, times, nodes, columns, snaps)
    if s.channel is not None and n_cells:
        missing = [c for c in CHANNEL_COLUMNS if c not in columns]
        if missing:
            raise _damaged(d / "timeseries.csv", "line 1: expected the channel's columns "
                           + ", ".join(CHANNEL_COLUMNS) + f", missing {', '.join(missing)}")
    for name in ("c", "u"):
        if name in snaps and snaps[name].shape[1] != run.mesh.n_vertices:
            raise _damaged(d / snapshots.FOLDER / f"{name}.npy", f"expected values at the "
                           f"{run.mesh.n_vertices} vertices of the scenario's mesh, got "
                           f"{snaps[name].shape[1]}")
    if "sources_on" in snaps and snaps["sources_on"].shape[1] != len(s.signal.sources):
        raise _damaged(d / snapshots.FOLDER / "sources_on.npy", f"expected "
                       f"{len(s.signal.sources)} sources, got {snaps['sources_on'].shape[1]}")
    return run
