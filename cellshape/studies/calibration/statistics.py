"""Summary statistics of a set of transits, observed or simulated, computed one way.

A set of transits is a table (`pandas.DataFrame`) with one row per cell and the columns
of the observed-transit CSV (`cellshape.studies.montecarlo.observed`): ``group``, ``phase3``
(0/1), ``phase1_min`` ... ``phase4_min`` (NaN where the phase did not occur or was not
measured) and ``transit_min``.  The same function turns the observed table and each
particle's simulated table into the statistics the distance compares, so both sides are
always summarised alike.

Built-in statistics, per group ``g``:

* ``phase3``: ``g:p_phase3``, the fraction of transits with a phase 3;
* ``phase_durations``: ``g:phase{k}_q25``, ``_q50``, ``_q75`` (min), the quartiles of each
  phase's duration over the group's transits, a phase that did not occur counting 0 min
  (so the statistic is defined for every set of transits, and a phase 3 that is rarer
  lowers its quartiles); a duration that was not measured (blank where the phase
  occurred) is left out.

Your own statistics: ``statistics: module:function`` in the calibration file names a
function ``f(table) -> {name: float}`` (importable, or a ``module.py`` beside the
calibration file); it receives each table as above and must return the same names for
every table.
"""
from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from pathlib import Path
from typing import Callable

import numpy as np

from ...support.errors import ScenarioError
from ..montecarlo.observed import PHASES, Observed

BUILT_IN = ("phase3", "phase_durations")
COLUMNS = ("group", "phase3") + tuple(f"phase{ph}_min" for ph in PHASES) + ("transit_min",)
QUARTILES = (25, 50, 75)


def observed_table(observed: Observed, group: str | None = None):
    """The observed transits as a table; all rows in group `group` when given."""
    import pandas as pd

    rows = [{"group": group or t.group, "phase3": t.phase3,
             **{f"phase{ph}_min": _nan(t.durations[ph]) for ph in PHASES},
             "transit_min": _nan(t.transit_min)} for t in observed.transits]
    return pd.DataFrame(rows, columns=list(COLUMNS))


def simulated_row(group: str, outputs: dict) -> dict:
    """One simulated transit as a table row, from a run's outputs (``phase3``,
    ``phase_durations``, ``transit_complete``); the transit time is the sum of the
    four phases' durations of a complete transit."""
    durations = outputs.get("phase_durations") or {}
    row = {"group": group, "phase3": int(bool(outputs.get("phase3"))),
           **{f"phase{ph}_min": _nan(durations.get(ph)) for ph in PHASES}}
    complete = outputs.get("transit_complete", True)
    row["transit_min"] = (float(np.nansum([row[f"phase{ph}_min"] for ph in PHASES]))
                          if complete else math.nan)
    if not outputs.get("phase3"):
        row["phase3_min"] = math.nan
    return row


def table(rows: list[dict]):
    import pandas as pd

    return pd.DataFrame(rows, columns=list(COLUMNS))


def built_in(names: tuple[str, ...]) -> Callable:
    """The statistics function of the built-in statistics `names` (module docstring)."""
    def statistics(transits) -> dict[str, float]:
        out: dict[str, float] = {}
        for group, rows in transits.groupby("group", sort=False):
            if "phase3" in names:
                out[f"{group}:p_phase3"] = float(rows["phase3"].mean())
            if "phase_durations" in names:
                for ph in PHASES:
                    d = rows[f"phase{ph}_min"].to_numpy(float)
                    d = np.where(np.isnan(d) & ~_occurred(rows, ph), 0.0, d)
                    d = d[np.isfinite(d)]
                    for q in QUARTILES:
                        out[f"{group}:phase{ph}_q{q}"] = (float(np.percentile(d, q)) if d.size
                                                          else math.nan)
        return out
    return statistics


def _occurred(rows, ph: str) -> np.ndarray:
    """Whether the phase occurred in each row (phase 3: the ``phase3`` column; the other
    phases: a duration was given)."""
    if ph == "3":
        return rows["phase3"].to_numpy() == 1
    return np.isfinite(rows[f"phase{ph}_min"].to_numpy(float))


def entry_point(spec: str, directory: Path, source: str) -> Callable:
    """The user's statistics function ``module:function``; a module is looked up beside
    the calibration file (``directory/module.py``) first, then on the import path.  The
    module is pickled by value, so Dask workers need not be able to import it."""
    module_name, sep, function = spec.partition(":")
    if not sep or not module_name or not function.isidentifier():
        raise ScenarioError(source, "statistics", "a list of " + ", ".join(BUILT_IN)
                            + ", or a Python entry point module:function", spec)
    local = directory / (module_name.replace(".", "/") + ".py")
    try:
        if local.is_file():
            s = importlib.util.spec_from_file_location(module_name, local)
            module = importlib.util.module_from_spec(s)
            sys.modules[module_name] = module
            s.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except Exception as err:  # noqa: BLE001 - the user's code: one line, whatever it raised
        raise ScenarioError(source, "statistics", f"an importable module {module_name!r} "
                            f"({type(err).__name__}: {err})") from None
    f = getattr(module, function, None)
    if not callable(f):
        raise ScenarioError(source, "statistics", f"a function {function!r} in module "
                            f"{module_name!r}", spec)
    import cloudpickle

    cloudpickle.register_pickle_by_value(module)
    return f


def checked(f: Callable, transits, source: str, what: str) -> dict[str, float]:
    """`f(transits)` as {name: float}, or a one-line error naming the calibration file."""
    try:
        out = f(transits)
    except Exception as err:  # noqa: BLE001 - the user's code
        raise ScenarioError(source, "statistics", f"a function that summarises the {what} "
                            f"({type(err).__name__}: {err})") from None
    if not isinstance(out, dict) or not out:
        raise ScenarioError(source, "statistics", "a function returning a non-empty "
                            "{name: number} mapping", type(out).__name__)
    try:
        return {str(k): float(v) for k, v in out.items()}
    except (TypeError, ValueError):
        raise ScenarioError(source, "statistics", "a function returning numbers",
                            {k: type(v).__name__ for k, v in out.items()}) from None


def _nan(value) -> float:
    return math.nan if value is None else float(value)
