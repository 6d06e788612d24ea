"""The Monte Carlo file's schema and definition: variants, their samples and seeds.

See the package docstring for the format; `loading` reads and checks a file.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from ...scenario import schema as sc
from ...scenario import keypath
from ...support.errors import ScenarioError
from ...scenario.schema import Scenario
from . import observed as observed_csv

FORMAT = 1
MAX_SAMPLES = 10_000_000
DEFAULT_TOLERANCES = (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0)
CHANNEL_OUTPUTS = ("phase3", "phase_durations", "phase_intervals", "phase_events",
                   "phase3_tolerance", "max_fallback", "transit_complete", "hertz_load_max_kpa_um",
                   "wall_stress_max_kpa", "barriers")
GENERAL_OUTPUTS = ("steps", "t_end", "cells", "sources_on", "wound_area_ratio")
#: Per-cell values of the run summary's ``cells`` entries: recorded as one value per cell.
CELL_OUTPUTS = ("csi_min", "csi", "area_ratio", "area", "barriers_passed",
                "differentiation_weight")
#: Per-sample artefacts a Monte Carlo can store (`keep:`): each sample's time series.
KEEPABLE = ("timeseries",)
#: Points of a sweep at most (the grid of every swept key's values, times the variants).
MAX_POINTS = 1000
DEFAULT_OUTPUTS = ("phase3", "phase_durations", "max_fallback", "transit_complete",
                   "hertz_load_max_kpa_um", "wall_stress_max_kpa")



# ---------------------------------------------------------------------------------------
# The file's schema (checked by the scenario schema builder: types, ranges, unknown keys)

def _nonempty(what):
    return sc._check(what, lambda v: len(v) > 0)


@dataclass(frozen=True)
class _VariantFile:
    description: str = sc._f("", None, "free text")
    set: dict[str, Any] | None = sc._f(None, None, "scenario key path -> value, after the common set")
    parameters: dict[str, Any] | None = sc._f(None, None, "scenario key path -> distribution")


@dataclass(frozen=True)
class _MonteCarloFile:
    name: str | None = sc._f(None, None, "written to the outputs (default: the file's stem)")
    description: str = sc._f("", None, "free text")
    base: str | None = sc._f(None, None, "the scenario file, relative to this file")
    set: dict[str, Any] | None = sc._f(None, None, "scenario key path -> value, on top of the base")
    seed: int = sc._f(0, sc.at_least(0), "root seed")
    samples: int | None = sc._f(None, sc.between(1, MAX_SAMPLES, "an integer"), "samples per variant")
    parameters: dict[str, Any] | None = sc._f(None, None, "distributions common to every variant")
    variants: dict[str, _VariantFile] | None = sc._f(
        None, _nonempty("a non-empty mapping of variant names to {set, parameters}"),
        "the mechanisms (default: one variant, base)")
    outputs: list[str] | None = sc._f(None, _nonempty("a non-empty list of output names"),
                                      "run summary keys recorded per sample")
    keep: list[str] = sc._f([], sc._check("a list of per-sample artefacts to store, of: "
                                          + ", ".join(KEEPABLE),
                                          lambda v: all(k in KEEPABLE for k in v)),
                            "per-sample files stored beside samples.jsonl")
    sweep: dict[str, Any] | None = sc._f(None, _nonempty("a non-empty mapping of key paths "
                                          "to lists of values"),
                                          "scenario key path -> values: one point each (grid)")
    tolerances: list[float] = sc._f(list(DEFAULT_TOLERANCES), sc._check(
        "a non-empty list of tolerances >= 0 (um)", lambda v: len(v) > 0 and min(v) >= 0),
        "fall-back tolerances of the P(phase 3) curve (um)")
    observed: str | None = sc._f(None, None, "a CSV file of observed transits, relative to "
                                 "this file (compared with the variants; not in the fingerprints)")


# The builder names a mapping of the wrong type by its class: "a mapping of variant keys".
_VariantFile.__name__ = "Variant"


# ---------------------------------------------------------------------------------------
# The Monte Carlo definition

@dataclass(frozen=True)
class Variant:
    """One mechanism: the scenario after the sets, and the distributions drawn on it."""

    name: str
    description: str
    stream: int                          # first spawn_key entry of its samples' seeds
    data: dict                           # explicit scenario data (Scenario.to_dict)
    scenario: Scenario                   # the same, built and checked
    distributions: dict                  # canonical key path -> Distribution
    fingerprint: str
    group: str = ""                      # the file's variant a sweep point belongs to
    point: dict = dataclasses.field(default_factory=dict)   # swept key path -> value

    @property
    def tolerance(self) -> float | None:
        """Phase-3 tolerance of the variant's runs (um); None if it is drawn."""
        if "phases.tolerance" in self.distributions:
            return None
        return self.scenario.phases.tolerance


@dataclass(frozen=True)
class Sample:
    variant: str
    index: int
    seed: int
    parameters: dict
    data: dict


@dataclass(frozen=True)
class MonteCarlo:
    name: str
    description: str
    source: str
    base: str
    seed: int
    samples: int
    variants: dict                      # name -> Variant, in file order
    outputs: tuple
    tolerances: tuple
    sweep: dict = dataclasses.field(default_factory=dict)   # key path -> values (as given)
    keep: tuple = ()                    # per-sample artefacts stored (KEEPABLE)
    observed: observed_csv.Observed | None = None   # transits to compare with (no fingerprint)

    @property
    def fingerprints(self) -> dict[str, str]:
        """{variant name: definition fingerprint}: what a samples file of this file holds."""
        return {name: v.fingerprint for name, v in self.variants.items()}

    def with_observed(self, path: str | Path | None) -> MonteCarlo:
        """The same Monte Carlo compared with the observed transits of the CSV file `path`
        (`observed.read`; None: with none).  The variants and their fingerprints are kept."""
        return dataclasses.replace(self, observed=None if path is None
                                   else observed_csv.read(path))

    def sample(self, variant: str, index: int) -> Sample:
        """Sample `index` of `variant`: its seed, drawn parameters and scenario data."""
        v = self.variants[variant]
        draws_ss, seed = sample_seeds(self.seed, v.stream, index)
        rng = np.random.default_rng(draws_ss)
        data = copy.deepcopy(v.data)
        drawn = {}
        for key, dist in v.distributions.items():
            value = dist.draw(rng, index)
            keypath.assign(data, keypath.parse(key, self.source), value, self.source, merge=True)
            drawn[key] = value
        data["seed"] = seed
        return Sample(variant, int(index), seed, drawn, data)

    def select(self, names: Sequence[str] | None, option: str = "variants") -> list[str]:
        """The variants (sweep points) `names` asks for: all by default; a name of the
        file's variants selects every point of it.  An unknown name is a ScenarioError
        naming `option` (the argument or command-line option that gave it)."""
        if names is None:
            return list(self.variants)
        groups = {}
        for v in self.variants.values():
            groups.setdefault(v.group or v.name, []).append(v.name)
        out = []
        for name in names:
            chosen = [name] if name in self.variants else groups.get(name)
            if not chosen:
                raise ScenarioError(option, name, f"a variant of {self.source} (one of "
                                    f"{', '.join(groups)})")
            out += [c for c in chosen if c not in out]
        return out

    def plan(self, variants: Sequence[str] | None = None, samples: int | None = None
             ) -> Iterator[tuple[str, int]]:
        """(variant, index) pairs, index-major so that a partial run covers every variant."""
        names = list(self.variants) if variants is None else list(variants)
        n = self.samples if samples is None else samples
        for i in range(n):
            for name in names:
                yield name, i


def sample_seeds(root_seed: int, stream: int, index: int) -> tuple[np.random.SeedSequence, int]:
    """(the draws' SeedSequence, the run's seed) of sample `index` of the variant `stream`.

    ``SeedSequence(root_seed, spawn_key=(stream, index))`` spawns two children: the first
    seeds the parameter draws, the second gives the run's seed (its first 64-bit word,
    shifted right by one: an integer in [0, 2**63)).
    """
    ss = np.random.SeedSequence(root_seed, spawn_key=(stream, int(index)))
    draws_ss, run_ss = ss.spawn(2)
    return draws_ss, int(run_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def run_seed(root_seed: int, variant: str, index: int) -> int:
    """The run seed of sample `index` of the variant named `variant` (see `sample_seeds`)."""
    return sample_seeds(root_seed, variant_stream(variant), index)[1]


def _fingerprint(name, data, distributions, seed, outputs) -> str:
    blob = json.dumps({"format": FORMAT, "variant": name, "scenario": data, "seed": seed,
                       "parameters": {k: d.spec() for k, d in distributions.items()},
                       "outputs": list(outputs)}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def variant_stream(name: str) -> int:
    """The first spawn_key entry of a variant's seeds: the first 4 bytes of SHA-256 of its name."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")
