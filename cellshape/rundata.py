"""A run directory read back: what the figures and the animation are drawn from.

Everything comes from the files a run writes (`output`, `snapshots`): ``scenario.yaml``
(and from it the mesh and the channel, rebuilt exactly), ``timeseries.csv``, ``cells.npz``
and ``snapshots/``.  A finished, failed or interrupted run's directory all read the same
way: the output times are those recorded in full in ``cells.npz``.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import snapshots
from .errors import ScenarioError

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
        from .simulation import build_mesh

        return build_mesh(self.scenario)

    @functools.cached_property
    def channel(self):
        from .simulation import build_channel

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


def load(out_dir: str | Path) -> RunData:
    """Read a run directory; a directory without a run's files is a ScenarioError (exit 2)."""
    from . import scenario as scen
    from .output import read_timeseries

    d = Path(out_dir)
    for name in ("scenario.yaml", "timeseries.csv", "cells.npz"):
        if not (d / name).is_file():
            raise ScenarioError(str(d), name, "a cellshape run directory (scenario.yaml, "
                                "timeseries.csv, cells.npz)", "missing")
    import warnings

    with warnings.catch_warnings():           # the run warned already
        warnings.simplefilter("ignore", scen.ScenarioWarning)
        s = scen.load(d / "scenario.yaml")
    with np.load(d / "cells.npz") as arrays:
        times = np.asarray(arrays["t"], float)
        nodes = [np.asarray(arrays[f"cell{i}"]) for i in range(len(s.cells)) if f"cell{i}" in arrays]
    snaps = snapshots.load(d)
    if "t" in snaps:                     # an interrupted run: the output times in both
        n = min(len(times), len(snaps["t"]))
        times, nodes = times[:n], [a[:n] for a in nodes]
    return RunData(d, s, times, nodes, read_timeseries(d / "timeseries.csv"), snaps)
