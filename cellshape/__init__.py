"""cellshape: spring-boundary polygon cells on a morphoelastic substrate.

A simulator of cell-shape evolution during migration and microchannel transit, after
Peng, Vermolen & Weihs (2021), thesis chapter 7.  Units: micrometre, minute, kilogram.
"""
import logging

from ._version import __version__  # noqa: F401
from .errors import (CellshapeError, MonteCarloError, OutputConflictError,  # noqa: F401
                     OutputError, ScenarioError,
                     SimulationError, SolverError)

logging.getLogger(__name__).addHandler(logging.NullHandler())


def warm_up() -> None:
    """Load (or compile, on a new installation) the compiled kernels in this process.

    Safe when many processes start at once (an exclusive lock file serialises the first
    compilation).  The CLI and the Monte Carlo workers call it; a script that starts
    several processes of its own on a new installation should call it in each first.
    """
    from .warmup import warm_up as _warm_up

    _warm_up()
