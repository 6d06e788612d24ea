"""cellshape: spring-boundary polygon cells on a morphoelastic substrate.

A simulator of cell-shape evolution during migration and microchannel transit, after
Peng, Vermolen & Weihs (2021), thesis chapter 7.  Units: micrometre, minute, kilogram.

The Python API (:mod:`cellshape.api`): `load` a scenario (a file or a shipped name, with
``--set``-style overrides), change it with `Scenario.with_`, `run` it (a `Run` with
``.timeseries`` as a pandas DataFrame, ``.summary``, ``.nodes(cell)``, ``.status``), and
read saved results with `open_run` and `open_montecarlo`; `calibrate` a model to
observed transits and read a posterior with `open_calibration`.  Every error raised on purpose
is a `CellshapeError` with a one-line message.
"""
import logging

from ._version import __version__  # noqa: F401
from .support.errors import (CellshapeError, MonteCarloError,  # noqa: F401
                             OutputConflictError, OutputError, ScenarioError, SimulationError,
                             SolverError)

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["load", "run", "open_run", "open_montecarlo", "calibrate", "open_calibration",
           "warm_up", "Scenario", "Run", "MonteCarloResult", "CalibrationResult", "CellshapeError", "ScenarioError", "SimulationError",
           "SolverError", "MonteCarloError", "OutputError", "OutputConflictError"]

_API = {"load", "run", "open_run", "open_montecarlo", "calibrate", "open_calibration", "Run",
        "MonteCarloResult", "CalibrationResult"}


def __getattr__(name: str):
    """The API's names, imported on first use (``import cellshape`` stays light)."""
    if name in _API:
        from . import api

        return getattr(api, name)
    if name == "Scenario":
        from .scenario.schema import Scenario

        return Scenario
    raise AttributeError(f"module 'cellshape' has no attribute {name!r}")


def warm_up() -> None:
    """Load (or compile, on a new installation) the compiled kernels in this process.

    Safe when many processes start at once (an exclusive lock file serialises the first
    compilation).  The CLI and the Monte Carlo workers call it; a script that starts
    several processes of its own on a new installation should call it in each first.
    """
    from .runs.warmup import warm_up as _warm_up

    _warm_up()
