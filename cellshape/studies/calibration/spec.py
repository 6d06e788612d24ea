"""The calibration file: what to infer, from which data, with which budget.

See the package docstring for the format.  Loading builds and checks every group's
scenario with each prior's end values, reads the observed data and computes their
statistics, so a bad file fails at once with a one-line `ScenarioError` naming the file
and the key.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...scenario import schema as sc
from ...scenario import keypath, shipped, yamlfile
from ...support.errors import ScenarioError
from ..montecarlo import observed as obs
from ..montecarlo import loading as mcload
from ..montecarlo import spec as mcspec
from ..montecarlo.distributions import Distribution
from . import statistics as st

FORMAT = 1
#: The method, part of every definition's fingerprint: a store made by another method (an
#: older cellshape with another distance) is refused instead of resumed.
METHOD = {"engine": "pyabc.ABCSMC, median epsilon, multivariate normal transition",
          "distance": {"transits": "AdaptivePNormDistance(p=2, scale=standard_deviation)",
                       "summaries": "PNormDistance(p=2, weights=1/se)"}}
#: The run outputs a simulated transit records (what the statistics and the plots read).
OUTPUTS = ("phase3", "phase_durations", "transit_complete", "max_fallback")
PRIORS = ("uniform", "normal", "lognormal")
#: The files of a calibration's directory.
DEFINITION_FILE = "calibration.json"
HISTORY_FILE = "history.db"
POSTERIOR_FILE = "posterior.csv"
PREDICTIVE_FILE = "predictive.csv"
SUMMARY_FILE = "summary.json"
LOCK_FILE = ".calibration.lock"
KIND = "cellshape-calibration"


@dataclass(frozen=True)
class _CalibrationFile:
    name: str | None = sc._f(None, None, "written to the outputs (default: the file's stem)")
    description: str = sc._f("", None, "free text")
    base: str | None = sc._f(None, None, "a scenario or Monte Carlo file, relative to this file")
    variants: list[str] | None = sc._f(None, mcspec._nonempty("a non-empty list of variant names"),
                                       "the Monte Carlo base's variants fitted (default: all)")
    set: dict[str, Any] | None = sc._f(None, None, "scenario key path -> value, on top of the base")
    seed: int = sc._f(0, sc.at_least(0), "root seed of the simulated transits")
    parameters: dict[str, Any] | None = sc._f(None, None, "key path -> prior distribution")
    observed: Any = sc._f(None, None, "a CSV of observed transits, or {summaries: ...}")
    statistics: Any = sc._f(list(st.BUILT_IN), None, "the summary statistics")
    transits_per_particle: int = sc._f(20, sc.between(1, 100_000, "an integer"),
                                       "simulated transits per group for one parameter set")
    population: int = sc._f(100, sc.between(2, 1_000_000, "an integer"), "particles per population")
    max_populations: int = sc._f(8, sc.between(1, 1000, "an integer"), "populations at most")
    max_walltime_min: float | None = sc._f(None, sc.between(0.01, 1e6), "wall-time cap (min)", "min")
    min_acceptance_rate: float = sc._f(0.0, sc.between(0.0, 1.0), "stop below this rate", "-")
    predictive: int = sc._f(40, sc.between(0, 100_000, "an integer"),
                            "posterior draws simulated for predictive.png")
    truth: dict[str, float] | None = sc._f(None, None, "the true values, for synthetic data")


_CalibrationFile.__name__ = "Calibration"


@dataclass(frozen=True)
class Group:
    """One simulated group: a Monte Carlo variant (or the base scenario) and its data."""

    name: str
    stream: int                       # first spawn_key entry of its transits' seeds
    data: dict                        # explicit scenario data, the calibration's set applied
    draws: dict                       # key path -> Distribution drawn per transit


@dataclass(frozen=True)
class Calibration:
    name: str
    description: str
    source: str
    base: str
    seed: int
    groups: tuple[Group, ...]
    priors: dict                      # key path -> Distribution
    observed: dict                    # {"kind": "transits" | "summaries", ...}
    observed_statistics: dict         # statistic -> value
    standard_errors: dict | None      # statistic -> se (summaries only)
    statistics: Callable              # table -> {statistic: value}
    statistics_spec: Any
    transits_per_particle: int
    population: int
    max_populations: int
    max_walltime_min: float | None
    min_acceptance_rate: float
    predictive: int
    truth: dict | None
    fingerprint: str

    def summarise(self, transits) -> dict[str, float]:
        """The statistics of a table of transits (`statistics.table`)."""
        return st.checked(self.statistics, transits, self.source, "simulated transits")


def load(path: str | Path) -> Calibration:
    """Read and check a calibration file (the package docstring)."""
    path = shipped.resolve(path)
    return from_data(yamlfile.read(path), Path(path))


def from_data(raw: Any, path: Path) -> Calibration:
    source = str(path)
    if not isinstance(raw, dict):
        raise ScenarioError(source, "(top level)", "a YAML mapping of calibration keys", raw)
    f = sc._Builder(source).build(_CalibrationFile, raw)
    if not f.base:
        raise ScenarioError(source, "base", "a scenario or Monte Carlo file, relative to this "
                            "file", f.base if "base" in raw else "nothing (missing)")
    base_path = path.parent / f.base
    if not base_path.is_file():
        raise ScenarioError(source, "base", f"an existing file ({base_path} not found)", f.base)
    observed, transits = _observed(f.observed, path, source)
    groups = _groups(f, base_path, source, observed, transits)
    priors = _priors(f.parameters, groups, source)
    statistics_f = _statistics(f.statistics, path.parent, source)
    if observed["kind"] == "transits":
        table = st.observed_table(transits, groups[0].name if len(groups) == 1 else None)
        table = table[table["group"].isin([g.name for g in groups])]
        x0 = st.checked(statistics_f, table, source, "observed transits")
        bad = [k for k, v in x0.items() if not np.isfinite(v)]
        if bad:
            raise ScenarioError(source, "observed", f"data whose statistics are all defined "
                                f"({bad[0]} is not: too few transits?)")
        se = None
    else:
        x0 = {k: v["value"] for k, v in observed["summaries"].items()}
        se = {k: v["se"] for k, v in observed["summaries"].items()}
    truth = None
    if f.truth is not None:
        truth = {}
        for key, value in f.truth.items():
            canonical = keypath.format(keypath.parse(key, source, f"truth.{key}"))
            if canonical not in priors:
                raise ScenarioError(source, f"truth.{key}", "a key of parameters (the true "
                                    "value of an inferred parameter)")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(source, f"truth.{key}", "a number", value)
            truth[canonical] = float(value)
    name = path.stem if f.name is None else f.name
    fingerprint = _fingerprint({
        "format": FORMAT, "method": METHOD, "groups": [dataclasses.asdict(g) | {"draws": {k: d.spec() for k, d
                                     in g.draws.items()}} for g in groups],
        "priors": {k: d.spec() for k, d in priors.items()}, "observed": x0, "se": se,
        "statistics": f.statistics, "seed": f.seed, "m": f.transits_per_particle,
        "population": f.population})
    return Calibration(
        name=name, description=f.description, source=source, base=str(base_path), seed=f.seed,
        groups=tuple(groups), priors=priors, observed=observed, observed_statistics=x0,
        standard_errors=se, statistics=statistics_f, statistics_spec=f.statistics,
        transits_per_particle=f.transits_per_particle, population=f.population,
        max_populations=f.max_populations, max_walltime_min=f.max_walltime_min,
        min_acceptance_rate=f.min_acceptance_rate, predictive=f.predictive, truth=truth,
        fingerprint=fingerprint)


def _fingerprint(definition: dict) -> str:
    blob = json.dumps(definition, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _observed(spec: Any, path: Path, source: str) -> tuple[dict, obs.Observed | None]:
    """The observed data: a CSV of transits, or aggregate summaries with standard errors."""
    if isinstance(spec, str):
        csv_path = path.parent / spec
        data = obs.read(csv_path)
        digest = hashlib.sha256(csv_path.read_bytes()).hexdigest()
        return {"kind": "transits", "file": str(csv_path), "sha256": digest,
                "n": len(data.transits), "metadata": data.metadata,
                "groups": {g: len(t) for g, t in data.groups().items()}}, data
    if isinstance(spec, dict) and set(spec) == {"summaries"} and isinstance(spec["summaries"], dict) \
            and spec["summaries"]:
        flat = {}
        for group, stats in spec["summaries"].items():
            if not isinstance(stats, dict) or not stats:
                raise ScenarioError(source, f"observed.summaries.{group}", "a mapping of "
                                    "statistic names to {value, se}", stats)
            for stat, entry in stats.items():
                key = f"observed.summaries.{group}.{stat}"
                if not isinstance(entry, dict) or set(entry) != {"value", "se"}:
                    raise ScenarioError(source, key, "{value: number, se: number > 0}", entry)
                value, se = entry["value"], entry["se"]
                if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and np.isfinite(v) for v in (value, se)) or se <= 0:
                    raise ScenarioError(source, key, "{value: number, se: number > 0}", entry)
                flat[f"{group}:{stat}"] = {"value": float(value), "se": float(se)}
        return {"kind": "summaries", "summaries": flat,
                "groups": {g: None for g in spec["summaries"]}}, None
    raise ScenarioError(source, "observed", "the path of an observed-transit CSV file "
                        "(relative to this file), or {summaries: {group: {statistic: "
                        "{value, se}}}}", spec if spec is not None else "nothing (missing)")


def _is_montecarlo(raw: Any) -> bool:
    return isinstance(raw, dict) and ("variants" in raw or "samples" in raw)


def _groups(f: _CalibrationFile, base_path: Path, source: str, observed: dict,
            transits: obs.Observed | None) -> list[Group]:
    """The simulated groups: the Monte Carlo base's variants (each matched to the
    observed group of its name), or the scenario base as the observed data's one group."""
    raw = yamlfile.read(base_path)
    observed_groups = list(observed["groups"])
    if _is_montecarlo(raw):
        mc = mcload.from_data(raw, base_path)
        names = mc.select(f.variants, f"{source}: variants")
        missing = [v for v in names if v not in observed_groups]
        if missing:
            raise ScenarioError(source, "observed", f"observed data for every fitted variant "
                                f"(none for {missing[0]}; the groups are "
                                f"{', '.join(observed_groups)})")
        chosen = [(v, mc.variants[v].data, mc.variants[v].distributions) for v in names]
    else:
        if f.variants is not None:
            raise ScenarioError(source, "variants", "no variants with a scenario base (they "
                                "name the variants of a Monte Carlo base)")
        if len(observed_groups) != 1:
            raise ScenarioError(source, "observed", "one group of observed data with a "
                                f"scenario base (found {len(observed_groups)}: "
                                f"{', '.join(observed_groups)}); fit several groups with a "
                                "Monte Carlo base whose variants are named like them")
        scenario = mcload._load_base(base_path, source)
        chosen = [(observed_groups[0], scenario.to_dict(), {})]
    groups = []
    for name, data, draws in chosen:
        built = sc.from_data(copy.deepcopy(data), source)
        data, applied = mcload._apply_sets(built, data, f.set, source, "")
        built = mcload._check_built(data, applied, source, "set")
        set_paths = {keypath.format(p) for p, _ in applied}
        draws = {k: d for k, d in draws.items() if k not in set_paths}
        groups.append(Group(name, mcspec.variant_stream(name), built.to_dict(), draws))
    return groups


def _priors(spec: Any, groups: list[Group], source: str) -> dict:
    """{key path: Distribution}, each checked against every group's scenario."""
    if not isinstance(spec, dict) or not spec:
        raise ScenarioError(source, "parameters", "a non-empty mapping of key paths to priors "
                            "({uniform: [low, high]}, {normal: {mean, sd}} or {lognormal: "
                            "{mean, sd}})", spec)
    priors: dict = {}
    for group in groups:
        scenario = sc.from_data(copy.deepcopy(group.data), source)
        parsed = mcload._parse_distributions(spec, scenario, source, "")
        for key, (dist, k) in parsed.items():
            if dist.kind not in PRIORS:
                raise ScenarioError(source, f"{k}.{dist.kind}", "a continuous prior: one of "
                                    + ", ".join(PRIORS))
            priors[key] = dist
        draws = {key: dk for key, dk in parsed.items()}
        mcload._check_draws(group.data, draws, source, "", f"in group {group.name}: ")
    return priors


def _statistics(spec: Any, directory: Path, source: str) -> Callable:
    if isinstance(spec, str):
        return st.entry_point(spec, directory, source)
    if not isinstance(spec, list) or not spec or any(s not in st.BUILT_IN for s in spec):
        raise ScenarioError(source, "statistics", "a non-empty list of " + ", ".join(st.BUILT_IN)
                            + ", or a Python entry point module:function", spec)
    return st.built_in(tuple(spec))


def particle_words(parameters: dict) -> tuple[int, ...]:
    """Four 32-bit words of SHA-256 of a particle's parameter values: its transits' seeds
    (with the root seed and the group's stream) depend on the values only."""
    blob = json.dumps({k: float(v) for k, v in sorted(parameters.items())}).encode()
    digest = hashlib.sha256(blob).digest()
    return tuple(int.from_bytes(digest[i:i + 4], "big") for i in range(0, 16, 4))


def transit(cal: Calibration, group: Group, parameters: dict, index: int,
            salt: int = 0) -> tuple[dict, int]:
    """(scenario data, run seed) of transit `index` of `group` at `parameters`: the group's
    per-transit draws, then the parameters (which replace a draw of the same key).
    `salt` separates the posterior predictive's transits from the particles'."""
    ss = np.random.SeedSequence(cal.seed, spawn_key=(group.stream, salt,
                                                     *particle_words(parameters), int(index)))
    draws_ss, run_ss = ss.spawn(2)
    rng = np.random.default_rng(draws_ss)
    data = copy.deepcopy(group.data)
    for key, dist in group.draws.items():
        if key not in parameters:
            keypath.assign(data, keypath.parse(key, cal.source), dist.draw(rng, index),
                           cal.source, merge=True)
    for key, value in parameters.items():
        keypath.assign(data, keypath.parse(key, cal.source), float(value), cal.source, merge=True)
    seed = int(run_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
    data["seed"] = seed
    return data, seed


def prior_bounds(dist: Distribution) -> tuple[float, float]:
    """The interval the prior's mass lies in (uniform: its range; normal, lognormal: the
    0.1% and 99.9% quantiles), for plots and the interval-width check."""

    if dist.kind == "uniform":
        return float(dist.args[0]), float(dist.args[1])
    return tuple(float(v) for v in scipy_rv(dist).ppf([0.001, 0.999]))


def rv_spec(dist: Distribution) -> tuple[str, tuple, dict]:
    """The prior as (scipy.stats name, args, keyword args): one mapping for the plots'
    densities (`scipy_rv`) and pyABC's priors (``pyabc.RV(name, *args, **kwargs)``)."""
    a, b = dist.args
    if dist.kind == "uniform":
        return "uniform", (a, b - a), {}
    if dist.kind == "normal":
        return "norm", (a, b), {}
    return "lognorm", (), {"s": b, "scale": float(np.exp(a))}


def scipy_rv(dist: Distribution):
    """The prior as a frozen scipy.stats distribution."""
    from scipy import stats

    name, args, kwargs = rv_spec(dist)
    return getattr(stats, name)(*args, **kwargs)
