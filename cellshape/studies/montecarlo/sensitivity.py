"""Global sensitivity of a run's outputs to its parameters: Sobol indices, Morris screening.

A sensitivity file is a Monte Carlo file (base, set, seed, outputs) whose ``parameters``
are uniform ranges, with ``method: sobol`` (default) or ``morris``::

    name: snb10_sobol
    base: microtube_snb10.yaml
    seed: 3
    method: sobol                      # or morris (elementary effects, a cheap screen)
    samples: 128                       # SALib's base sample N (a power of 2 for sobol)
    parameters:
      cells[0].E_c: {uniform: [1, 8]}
      motility.V: {uniform: [6, 20]}
    set: {motility.mechanism: velocity, motility.direction: [1, 0]}
    outputs: [phase3, phase_durations]

The parameter table is SALib's: Saltelli's scheme through `SALib.sample.sobol` (N (D + 2)
rows for D parameters, first-order and total indices) or Morris trajectories
(`SALib.sample.morris`, N (D + 1) rows, ``levels`` grid levels, default 4).  Row i is
sample i of the Monte Carlo store (its own seed, so its own random walk), run on Dask
with the store, resume and refusal rules of `cellshape montecarlo`.

The random walk.  Every row is one run with its own noise, so an output is a parameter
effect plus noise.  The indices are fractions of the variance of one run's output,
noise included.  For Sobol the table has N more rows: the N base rows again, with new
seeds.  Half the mean squared difference of a base row's two runs estimates the noise
variance, and ``noise_share`` is its fraction of the output's variance.  The
first-order estimator (Saltelli 2010) is not biased by independent noise.  The total
index (Jansen) also contains the noise share: ``ST - noise_share`` is the parameter's
own total effect.  Confidence intervals are SALib's bootstrap (95%, 1000 resamples).

Outputs analysed: ``phase3`` (0 or 1), each phase duration in min (``phase1_min`` ...
``phase4_min``; no phase 3 in a complete transit counts as 0 min), every numeric output
and each cell's per-cell output (``csi_min_cell0``).  An output is analysed only when
every row has its value: a failed run, or a duration of an unfinished transit, leaves
that output unanalysed, with the reason, because a dropped row biases the estimators.

Results in the directory: ``samples.jsonl`` and ``summary.json`` (the Monte Carlo store),
``sensitivity.json`` (the indices per output), ``indices.csv`` (one row per output and
parameter) and ``sensitivity_<output>.png`` (a bar chart per output).
"""
from __future__ import annotations

import csv
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...scenario import shipped, yamlfile
from ...support.errors import ScenarioError
from .distributions import Distribution
from .loading import from_data
from .spec import CELL_OUTPUTS, MAX_SAMPLES, MonteCarlo, _fingerprint

METHODS = ("sobol", "morris")
RESULTS_FILE = "sensitivity.json"
TABLE_FILE = "indices.csv"
CONFIDENCE = 0.95
RESAMPLES = 1000


@dataclass(frozen=True)
class Study:
    """A sensitivity study: the Monte Carlo whose sample i is row i of `table`."""

    mc: MonteCarlo
    method: str
    problem: dict                 # SALib's: num_vars, names (key paths), bounds
    table: np.ndarray             # (rows, parameters), SALib's order, then the replicates
    replicates: int               # the last rows: the base rows again, new seeds (sobol)
    levels: int


def sample_table(problem: dict, method: str, n: int, seed: int, levels: int = 4
                 ) -> tuple[np.ndarray, int]:
    """SALib's parameter table for `method` with base sample `n`, and the number of
    replicate rows appended (for sobol, the n base rows again)."""
    if method == "sobol":
        from SALib.sample import sobol

        table = sobol.sample(problem, n, calc_second_order=False, seed=seed)
        base = table[::problem["num_vars"] + 2]
        return np.vstack([table, base]), len(base)
    from SALib.sample import morris

    return morris.sample(problem, n, num_levels=levels, seed=seed), 0


def analyse(problem: dict, method: str, table: np.ndarray, y: np.ndarray, replicates: int,
            seed: int, levels: int = 4) -> dict:
    """The indices of one output `y` (one value per row of `table`; see the module
    docstring).  Returns ``{"analysed": False, "reason": ...}`` when it cannot be done."""
    y = np.asarray(y, dtype=float)
    missing = int(np.count_nonzero(~np.isfinite(y)))
    if missing:
        return {"analysed": False, "reason": f"{missing} of {len(y)} runs have no value"}
    main = y[:len(y) - replicates]
    variance = float(np.var(main))
    if variance == 0:
        return {"analysed": False, "reason": f"the output is constant ({main[0]:g})"}
    names = problem["names"]
    if method == "sobol":
        from SALib.analyze import sobol

        r = sobol.analyze(problem, main, calc_second_order=False, num_resamples=RESAMPLES,
                          conf_level=CONFIDENCE, seed=seed)
        out = {"analysed": True, "variance": variance, "parameters": {
            name: {"S1": float(r["S1"][j]), "S1_conf": float(r["S1_conf"][j]),
                   "ST": float(r["ST"][j]), "ST_conf": float(r["ST_conf"][j])}
            for j, name in enumerate(names)}}
        if replicates:
            first, again = main[::len(names) + 2], y[len(y) - replicates:]
            noise = 0.5 * float(np.mean((first - again) ** 2))
            out["noise_variance"] = noise
            out["noise_share"] = noise / variance
        return out
    from SALib.analyze import morris

    r = morris.analyze(problem, table, y, num_levels=levels, conf_level=CONFIDENCE,
                       num_resamples=RESAMPLES, seed=seed)
    return {"analysed": True, "variance": variance, "parameters": {
        name: {"mu": float(r["mu"][j]), "mu_star": float(r["mu_star"][j]),
               "mu_star_conf": float(r["mu_star_conf"][j]), "sigma": float(r["sigma"][j])}
        for j, name in enumerate(names)}}


def load(path: str | Path) -> Study:
    """Read and check a sensitivity file (the module docstring); build its table."""
    path = shipped.resolve(path)
    source = str(path)
    raw = yamlfile.read(path)
    if not isinstance(raw, dict):
        raise ScenarioError(source, "(top level)", "a YAML mapping of sensitivity keys", raw)
    method = raw.get("method", "sobol")
    if method not in METHODS:
        raise ScenarioError(source, "method", "one of " + ", ".join(METHODS), method)
    levels = raw.get("levels", 4)
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2 or levels % 2:
        raise ScenarioError(source, "levels", "an even integer >= 2 (Morris grid levels)", levels)
    for key in ("variants", "sweep"):
        if key in raw:
            raise ScenarioError(source, key, "no variants or sweep in a sensitivity file "
                                "(one study per mechanism: set it in `set`)")
    if not isinstance(raw.get("parameters"), dict) or not raw["parameters"]:
        raise ScenarioError(source, "parameters", "a non-empty mapping of key paths to "
                            "{uniform: [low, high]}", raw.get("parameters"))
    base = from_data({k: v for k, v in raw.items() if k not in ("method", "levels")}, path)
    (variant,) = base.variants.values()
    names, bounds = [], []
    for key, dist in variant.distributions.items():
        if dist.kind != "uniform":
            raise ScenarioError(source, f"parameters.{key}", "a uniform range {uniform: [low, "
                                "high]} (the indices are over these ranges)", dist.spec())
        names.append(key)
        bounds.append(list(dist.args))
    n = base.samples
    if method == "sobol" and n & (n - 1):
        raise ScenarioError(source, "samples", "a power of 2 (the base sample N of Sobol's "
                            "sequence)", n)
    problem = {"num_vars": len(names), "names": names, "bounds": bounds}
    table, replicates = sample_table(problem, method, n, base.seed, levels)
    if len(table) > MAX_SAMPLES:
        raise ScenarioError(source, "samples", f"a table of at most {MAX_SAMPLES} runs", len(table))
    dists = {name: Distribution("fixed", tuple(float(v) for v in table[:, j]))
             for j, name in enumerate(names)}
    variant = dataclasses.replace(variant, distributions=dists, fingerprint=_fingerprint(
        variant.name, variant.data, dists, base.seed, base.outputs))
    mc = dataclasses.replace(base, samples=len(table), variants={variant.name: variant})
    return Study(mc, method, problem, table, replicates, levels)


def outputs(study: Study, records: list[dict]) -> dict[str, np.ndarray]:
    """{output name: one value per row (nan where the row has none)}."""
    rows = len(study.table)
    by_index = {r["index"]: r for r in records if r["status"] == "completed" and r["outputs"]}
    out: dict[str, np.ndarray] = {}

    def put(name, i, value):
        out.setdefault(name, np.full(rows, np.nan))
        if value is not None and not isinstance(value, (dict, list)):
            out[name][i] = float(value)

    for o in study.mc.outputs:
        if o in ("phase_intervals", "phase_events", "barriers", "cells", "sources_on"):
            continue
        for i in range(rows):
            values = (by_index.get(i) or {}).get("outputs") or {}
            if o == "phase_durations":
                durations = values.get(o) or {}
                for ph in ("1", "2", "3", "4"):
                    d = durations.get(ph)
                    if ph == "3" and d is None and values.get("phase3") is False \
                            and values.get("transit_complete", True):
                        d = 0.0                       # a complete transit without phase 3
                    put(f"phase{ph}_min", i, d)
            elif o in CELL_OUTPUTS:
                for c, v in enumerate(values.get(o) or []):
                    put(f"{o}_cell{c}", i, v)
            elif i in by_index:
                put(o, i, values.get(o))
            else:
                put(o, i, None)
    return out


def run(study: Study, out_dir: str | Path, *, workers: int | None = None,
        scheduler: str | None = None, progress: bool | None = None, plots: bool = True,
        figure_options=None) -> dict:
    """Run (or resume) the study's samples on Dask, then analyse and write the results."""
    from .execution import run as run_montecarlo
    from .store import SAMPLES_FILE, read_samples

    out = Path(out_dir)
    run_montecarlo(study.mc, out, workers=workers, scheduler=scheduler, progress=progress,
                   plots=False)
    records = read_samples(out / SAMPLES_FILE, variants=study.mc.fingerprints,
                           root_seed=study.mc.seed)
    results = {"name": study.mc.name, "method": study.method, "source": study.mc.source,
               "base": study.mc.base, "root_seed": study.mc.seed,
               "base_sample": study.mc.samples - study.replicates if study.method == "sobol"
               else None, "runs": len(study.table), "replicates": study.replicates,
               "confidence": CONFIDENCE, "parameters": dict(zip(study.problem["names"],
                                                                study.problem["bounds"])),
               "outputs": {}}
    for name, y in outputs(study, records).items():
        results["outputs"][name] = analyse(study.problem, study.method, study.table, y,
                                           study.replicates, study.mc.seed, study.levels)
    from ...output.safefiles import write_json_atomic

    write_json_atomic(out / RESULTS_FILE, results)
    _write_table(results, out / TABLE_FILE)
    if plots:
        from .sensitivity_plots import plot_indices

        plot_indices(results, out, figure_options)
    return results


def _write_table(results: dict, path: Path) -> None:
    sobol = results["method"] == "sobol"
    columns = (["output", "parameter", "S1", "S1_conf", "ST", "ST_conf", "noise_share"] if sobol
               else ["output", "parameter", "mu", "mu_star", "mu_star_conf", "sigma"])
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for output, entry in results["outputs"].items():
            if not entry.get("analysed"):
                continue
            for parameter, idx in entry["parameters"].items():
                extra = [entry.get("noise_share")] if sobol else []
                w.writerow([output, parameter] + [idx[c] for c in columns[2:len(columns) - len(extra)]]
                           + extra)
    tmp.replace(path)


def describe(results: dict) -> list[str]:
    """Lines for the terminal: per output, the parameters by total (or mu*) effect."""
    lines = []
    for output, entry in results["outputs"].items():
        if not entry.get("analysed"):
            lines.append(f"{output}: not analysed ({entry['reason']})")
            continue
        key = "ST" if results["method"] == "sobol" else "mu_star"
        ranked = sorted(entry["parameters"].items(), key=lambda kv: -kv[1][key])
        if results["method"] == "sobol":
            text = ", ".join(f"{p} S1 {v['S1']:.2f}+-{v['S1_conf']:.2f} ST {v['ST']:.2f}"
                             f"+-{v['ST_conf']:.2f}" for p, v in ranked)
            noise = entry.get("noise_share")
            text += f"; noise share {noise:.2f}" if noise is not None else ""
        else:
            text = ", ".join(f"{p} mu* {v['mu_star']:.3g}+-{v['mu_star_conf']:.2g}"
                             for p, v in ranked)
        lines.append(f"{output}: {text}")
    return lines


def read_results(directory: str | Path) -> dict:
    """``sensitivity.json`` of a finished study."""
    return json.loads((Path(directory) / RESULTS_FILE).read_text(encoding="utf-8"))
