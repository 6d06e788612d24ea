"""`cellshape plot` on a Monte Carlo, sweep or sensitivity directory: the figures again.

The store is read and verified (checksums, seeds) against the definition of the file
that made it (``summary.json``'s ``source``), the summary recomputed from the records,
and every figure drawn from them, as at the end of the run, with the observed transits of
the CSV file the summary records (``observed.file``; a file that is gone or unreadable is
one warning line, and the figures are drawn without it); a sensitivity directory's bar
charts are drawn from ``sensitivity.json``.  Nothing is run.
"""
from __future__ import annotations

import warnings
from pathlib import Path

from ...scenario import shipped, yamlfile
from ...support.errors import OutputConflictError, OutputError, ScenarioError
from ...output.manifest import read_json_nofollow
from .directory import locked
from .store import SAMPLES_FILE, SUMMARY_FILE, read_samples


def definition(path: str | Path):
    """The Monte Carlo of a file, or of a directory (its summary.json's ``source``, else the
    shipped file of that name): a sensitivity file's when the file has ``method``.  Its
    ``observed`` file is not read (`MonteCarlo.observed` is None)."""
    from . import sensitivity
    from .loading import load

    path = Path(path)
    if path.is_dir():
        summary = read_json_nofollow(path / SUMMARY_FILE)
        source = summary.get("source") if isinstance(summary, dict) else None
        if isinstance(source, str) and not Path(source).is_file():
            source = str(shipped.resolve(Path(source).name))    # a shipped file, by its name
        if not isinstance(source, str) or not Path(source).is_file():
            raise OutputError(str(path), "its Monte Carlo file (summary.json's source, "
                              f"{source!r}, is not a file)")
        path = Path(source)
    raw = yamlfile.read(shipped.resolve(path))
    if isinstance(raw, dict) and "method" in raw:
        return sensitivity.load(path).mc
    return load(path, observed=False)


def redraw(directory: str | Path, options=None) -> list[Path]:
    """Draw the directory's figures again (in the formats and dpi of `options`, a
    `plotting.FigureOptions`); return their paths."""
    from . import sensitivity
    from .plots import write_plots
    from .summary import summarise

    out = Path(directory)
    if locked(out):
        raise OutputConflictError(str(out), "a `cellshape montecarlo` is writing it: draw its "
                                  "figures when it has finished")
    try:
        mc = definition(out)
    except ScenarioError as err:
        raise OutputError(str(out), f"a readable Monte Carlo file at its source ({err})") from None
    summary = read_json_nofollow(out / SUMMARY_FILE)
    samples = summary.get("samples") if isinstance(summary.get("samples"), int) else mc.samples
    mc = _with_observed(mc, out, summary)
    records = read_samples(out / SAMPLES_FILE, variants=mc.fingerprints, root_seed=mc.seed)
    written = write_plots(mc, summarise(mc, records, samples), out, samples, options=options)
    if (out / sensitivity.RESULTS_FILE).is_file():
        from .sensitivity_plots import plot_indices

        written += plot_indices(sensitivity.read_results(out), out, options)
    return written


def _with_observed(mc, out: Path, summary):
    """`mc` with the observed transits of the file summary.json records, if it is readable."""
    from ...support.errors import ScenarioWarning

    table = summary.get("observed") if isinstance(summary, dict) else None
    path = table.get("file") if isinstance(table, dict) else None
    if not isinstance(path, str):
        return mc.with_observed(None)
    try:
        if not Path(path).is_file():
            raise ScenarioError(path, "", "the observed-transit CSV file summary.json records "
                                "(it is gone)")
        return mc.with_observed(path)
    except ScenarioError as err:
        warnings.warn(f"{out}: figures drawn without the observed transits ({err})",
                      ScenarioWarning, stacklevel=2)
        return mc.with_observed(None)
