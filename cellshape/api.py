"""The Python API: load a scenario, change it, run it, and read saved results back.

The names a script needs are exported from the package itself::

    import cellshape
    s = cellshape.load("migration", ["cells[0].E_c=2", "time.t_end=5"])
    r = cellshape.run(s, out="apirun", gif=False)
    print(r.timeseries.groupby("cell").csi.min())
    print(cellshape.open_run("apirun").summary["status"])

Every function checks its input as the command line does: a bad scenario, key, value or
directory raises a `CellshapeError` (`ScenarioError` for input, `OutputError` for a
directory the system refuses or a damaged file) whose message is one line naming the file,
the key and what was expected.  Units are those of the files: um, min, kg (docs/usage.md
lists every column of `timeseries.csv` with its unit).
"""
from __future__ import annotations

import json
import typing
from pathlib import Path

import numpy as np

from .support.errors import OutputError, ScenarioError
from .scenario.schema import DEFAULT_LIMITS, Scenario

__all__ = ["load", "run", "open_run", "open_montecarlo", "calibrate", "open_calibration", "Run",
           "MonteCarloResult", "CalibrationResult"]


def load(name_or_path: str | Path, overrides: typing.Sequence[str] = ()) -> Scenario:
    """Read and check a scenario file (or a shipped scenario by name), with overrides.

    Parameters
    ----------
    name_or_path : a YAML scenario file, or the name of a shipped scenario (``"migration"``,
        ``"microtube_snb10"``; a file of that name in the current directory comes first).
    overrides : ``"key.path=value"`` strings, applied and checked exactly as ``--set``
        (the value is read as YAML).

    Returns
    -------
    Scenario : frozen; change it with `Scenario.with_`.

    Raises `ScenarioError` (one line: file, key, expectation) for anything that cannot be
    run, including a run above the command line's resource caps.

    Examples
    --------
    >>> s = cellshape.load("migration", ["cells[0].E_c=2", "time.t_end=5"])
    >>> s.cells[0].E_c
    2.0
    """
    from .scenario import schema as _scenario
    path = str(name_or_path)
    try:
        return _scenario.load(path, overrides, limits=DEFAULT_LIMITS)
    except ScenarioError as err:
        if err.key == "base" and _scenario.is_montecarlo_file(path):
            raise ScenarioError(path, "base", "a scenario file; this is a Monte Carlo file: "
                                f"use `cellshape montecarlo {path}`") from None
        raise


def _default_out(scenario: Scenario) -> Path:
    from .output.safefiles import safe_name

    return Path("results") / safe_name(scenario.name)


def run(scenario: Scenario | str | Path, out: str | Path | None = None, *,
        seed: int | None = None, gif: bool = True, plots: bool = True, vtk: bool = False,
        progress: bool | None = None, **options) -> "Run":
    """Run a scenario to its end and return its results.

    Parameters
    ----------
    scenario : a `Scenario` (from `load`), or a file or shipped name given to `load`.
    out : the run directory (default ``results/<scenario name>``), written as
        ``cellshape run --out`` writes it.
    seed : the random generator's seed (default: the scenario's ``seed``).
    gif, plots, vtk : write ``animation.gif``, the PNG figures, the VTK series.
    progress : a progress bar on stderr (default: when stderr is a terminal).
    options : passed to `cellshape.runs.runner.run` (``gif_every``, ``fps``, ``vtk_every``, ...).

    Returns
    -------
    Run : the run directory read back; ``r.status`` is ``completed``, ``failed`` (the
    reason in ``r.summary["reason"]``) or ``interrupted``.

    Examples
    --------
    >>> r = cellshape.run(cellshape.load("migration", ["time.t_end=2"]), out="m", gif=False)
    >>> r.status
    'completed'
    """
    from .runs.runner import run as _run
    from .runs.warmup import warm_up

    if not isinstance(scenario, Scenario):
        scenario = load(scenario)
    out = _default_out(scenario) if out is None else Path(out)
    warm_up()
    _run(scenario, out, seed=seed, gif=gif, plots=plots, vtk=vtk, progress=progress, **options)
    return Run(out)


def open_run(directory: str | Path) -> "Run":
    """A saved run directory (of `run` or ``cellshape run``), to read its results.

    Raises `OutputError` for a directory that is not a cellshape run.

    Examples
    --------
    >>> cellshape.open_run("results/migration").summary["status"]
    'completed'
    """
    r = Run(directory)
    r.summary                      # checks that it is a run directory
    return r


class Run:
    """The files of one run directory, read on demand.

    Attributes
    ----------
    path : Path of the directory.
    summary : dict, ``summary.json`` (status, seed, versions, final values; docs/usage.md).
    status : ``completed``, ``failed``, ``interrupted``, ``running`` or ``killed`` (as
        ``cellshape status``).
    timeseries : pandas DataFrame of ``timeseries.csv``, one row per cell per output time
        (``t`` in min, ``cell``, ``phenotype``, ``x``, ``y`` in um, ``area`` in um^2,
        ``csi``, ...).
    times : (n_out,) output times in min (``cells.npz``).
    scenario : the `Scenario` as run (``scenario.yaml``, every value explicit).
    """

    def __init__(self, directory: str | Path):
        self.path = Path(directory)

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r})"

    @property
    def summary(self) -> dict:
        from .output.rundir import run_status

        return run_status(self.path)[1]

    @property
    def status(self) -> str:
        from .output.rundir import run_status

        return run_status(self.path)[0]

    @property
    def timeseries(self):
        import pandas as pd

        path = self.path / "timeseries.csv"
        try:
            return pd.read_csv(path)
        except (OSError, ValueError) as err:
            raise OutputError(str(path), f"a readable timeseries.csv ({type(err).__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else ''})") from None

    def _npz(self):
        path = self.path / "cells.npz"
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise OutputError(str(path), f"a readable cells.npz ({type(err).__name__})") from None

    @property
    def times(self) -> np.ndarray:
        with self._npz() as arrays:
            return np.asarray(arrays["t"], float)

    def nodes(self, cell: int) -> np.ndarray:
        """(n_out, N, 2) node coordinates (um) of cell `cell` at each output time."""
        with self._npz() as arrays:
            key = f"cell{int(cell)}"
            if key not in arrays:
                count = sum(1 for k in arrays.files if k.startswith("cell"))
                raise ScenarioError(str(self.path / "cells.npz"), "cell",
                                    f"a cell index below {count}", cell)
            return np.asarray(arrays[key])

    @property
    def scenario(self) -> Scenario:
        from .scenario.schema import load as _load

        return _load(self.path / "scenario.yaml")

    def plot(self) -> list[Path]:
        """Draw every figure again from the run's files (as ``cellshape plot``)."""
        from .output.figures import write_figures

        return write_figures(self.path)


def open_montecarlo(directory: str | Path) -> "MonteCarloResult":
    """A Monte Carlo directory (``cellshape montecarlo --out``), to read its samples.

    Examples
    --------
    >>> mc = cellshape.open_montecarlo("results/mc")
    >>> mc.samples.groupby("variant").phase3.mean()
    """
    result = MonteCarloResult(directory)
    if not (result.path / "samples.jsonl").is_file():
        raise OutputError(str(result.path), "a Monte Carlo directory (no samples.jsonl)")
    return result


class MonteCarloResult:
    """The files of a Monte Carlo directory.

    Attributes
    ----------
    path : Path of the directory.
    summary : dict, ``summary.json`` (per variant: ``p_phase3``, ``mc_error``, ``n``,
        phase-duration statistics in min); empty before the first summary is written.
    samples : pandas DataFrame, one row per stored sample: ``variant``, ``index``,
        ``seed``, ``status``, the drawn parameters (one column per key path), and the
        outputs (``phase3``, ``phase1_min`` ... ``phase4_min``, ``max_fallback`` in um, ...).
    """

    def __init__(self, directory: str | Path):
        self.path = Path(directory)

    def __repr__(self) -> str:
        return f"MonteCarloResult({str(self.path)!r})"

    @property
    def summary(self) -> dict:
        path = self.path / "summary.json"
        return _read_json(path) if path.exists() else {}

    @property
    def samples(self):
        import pandas as pd

        from .studies.montecarlo.store import read_samples

        rows = []
        root_seed = self.summary.get("root_seed")       # the seeds are checked against it
        for rec in read_samples(self.path / "samples.jsonl", root_seed=root_seed):
            row = {k: rec.get(k) for k in ("variant", "index", "seed", "status", "error")}
            row.update(rec.get("parameters") or {})
            for key, value in (rec.get("outputs") or {}).items():
                if key == "phase_durations" and isinstance(value, dict):
                    row.update({f"phase{p}_min": d for p, d in value.items()})
                elif not isinstance(value, (dict, list)):
                    row[key] = value
            rows.append(row)
        return pd.DataFrame(rows)


def calibrate(file: str | Path, out: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True,
              plots: bool = True) -> "CalibrationResult":
    """Run (or resume) a calibration file (`cellshape calibrate`: ABC-SMC with pyABC; the
    extra ``.[calibrate]``) into `out`, and return its results.

    Examples
    --------
    >>> c = cellshape.calibrate("validation/calibration/recovery.yaml", "results/recovery")
    >>> c.summary["parameters"]["motility.V"]["ci90"]
    >>> c.posterior.head()                   # one row per particle, with its weight
    """
    from .studies import calibration

    calibration.require_pyabc()
    calibration.run(calibration.load(file), out, workers=workers, scheduler=scheduler,
                    progress=progress, plots=plots)
    return open_calibration(out)


def open_calibration(directory: str | Path) -> "CalibrationResult":
    """A calibration directory (``cellshape calibrate --out``), to read its posterior.

    Examples
    --------
    >>> c = cellshape.open_calibration("results/recovery")
    >>> import numpy as np
    >>> np.average(c.posterior["motility.V"], weights=c.posterior["weight"])
    """
    result = CalibrationResult(directory)
    if not (result.path / "summary.json").is_file():
        raise OutputError(str(result.path), "a finished calibration's directory (no "
                          "summary.json)")
    return result


class CalibrationResult:
    """The files of a calibration directory.

    Attributes
    ----------
    path : Path of the directory.
    summary : dict, ``summary.json`` (per parameter: ``mean``, ``median``, ``sd``, ``ci50``,
        ``ci90``; per population: ``epsilon``, ``acceptance_rate``, ``ess``; the
        simulations spent, the status).
    posterior : pandas DataFrame, the final population: one column per parameter (key
        path) and the normalised ``weight``.
    predictive : pandas DataFrame, the posterior predictive's transits (``draw``,
        ``group``, ``phase3``, ``phase1_min`` ... ``phase4_min``, the draw's parameters).
    history : ``pyabc.History`` of every population (needs pyABC).
    """

    def __init__(self, directory: str | Path):
        self.path = Path(directory)

    def __repr__(self) -> str:
        return f"CalibrationResult({str(self.path)!r})"

    @property
    def summary(self) -> dict:
        return _read_json(self.path / "summary.json")

    def _csv(self, name: str):
        import pandas as pd

        path = self.path / name
        try:
            return pd.read_csv(path)
        except (OSError, ValueError) as err:
            raise OutputError(str(path), f"a readable {name} ({type(err).__name__})") from None

    @property
    def posterior(self):
        return self._csv("posterior.csv")

    @property
    def predictive(self):
        return self._csv("predictive.csv")

    @property
    def history(self):
        from .studies.calibration import require_pyabc

        pyabc = require_pyabc()
        return pyabc.History(f"sqlite:///{(self.path / 'history.db').resolve()}")


def _read_json(path: Path) -> dict:
    """A results directory's JSON file, or a one-line `OutputError`."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise OutputError(str(path), f"a readable {path.name} ({type(err).__name__})") from None

