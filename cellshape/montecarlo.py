"""Monte Carlo over scenarios on Dask: distributions, seeds, streamed results, summaries.

Thesis section 7.3.5 (Tables 7.5-7.6, Figs 7.14-7.16) and MODEL.md section 6: many runs of
one scenario with some parameters drawn at random, for several active mechanisms
("variants"), summarised as the probability of phase 3 with its Monte Carlo error and
the distributions of the phase durations.

The Monte Carlo file (YAML)::

    name: mak2013_snb10                 # written to the outputs
    description: free text
    base: microtube_snb10.yaml          # scenario file, relative to this file
    set: {time.t_end: 40}               # optional: key path -> value, on top of the base
    seed: 2013                          # root seed (integer >= 0)
    samples: 1400                       # samples per variant
    parameters:                         # distributions common to every variant
      channel.mu_f: {uniform: [0.03, 0.06]}
      motility.mu_m: {uniform: [0.6, 1.0]}
    variants:                           # the mechanisms; each: set and/or parameters
      v10: {set: {motility.mechanism: velocity, motility.V: 10}}
      v6_15:
        set: {motility.mechanism: velocity}
        parameters: {motility.V: {uniform: [6, 15]}}
    outputs: [phase3, phase_durations, max_fallback, transit_complete, pressure_max_kpa]
    tolerances: [0.1, 0.25, 0.5, 1.0, 2.0]   # P(phase 3) against the tolerance (um)

Distributions (one key each): ``uniform: [low, high]``; ``normal: {mean, sd}``;
``lognormal: {mean, sd}`` (of the log); ``fixed: [v0, v1, ...]`` (sample i takes
``v[i % len]``); ``choice: {values: [...], p: [...]}`` (``p`` optional, uniform).  Keys are
scenario key paths (``cells[0].E_c``), checked against the schema: every key must exist
in the variant's scenario, continuous distributions must draw a number-valued key, and
one scenario per variant (and per distribution end point / listed value) is built and
checked when the file is loaded, so a bad file fails at once with a one-line
`ScenarioError` naming the file and the key path
(``variants.v6_15.parameters.motility.V.uniform``).

Order of application: the base file, the common ``set``, the variant's ``set``, then the
draws.  A variant's ``set`` or ``parameters`` entry for a key drawn by the common
``parameters`` replaces that draw.  A mapping value is merged into the section it is set
on (a mapping with a different ``kind`` replaces a shape).

Seeds (decision): sample i of variant v uses ``SeedSequence(seed, spawn_key=(h(v), i))``
with ``h(v)`` the first 4 bytes of SHA-256 of the variant's name, so a sample's draws and
run do not depend on the number of workers, the completion order, the other variants in
the file or the number of samples asked for (``--samples`` can grow a finished run).
That sequence spawns two children: the first seeds the `numpy.random.Generator` of the
parameter draws, the second gives the run's seed (a 63-bit integer passed to
`runner.run`).

Results (in the output directory):

* ``samples.jsonl``: one JSON line per finished sample, appended as it finishes with one
  ``os.write`` on an ``O_APPEND`` descriptor and ``fsync``: ``variant, index, seed,
  definition`` (fingerprint of the variant's definition), ``parameters`` (drawn values by
  key path), ``status`` (``completed`` | ``failed`` (the run's status) | ``error`` (an
  exception)), ``error``, ``outputs`` and ``wall_time_s``.  Re-running resumes: samples
  already in the file are skipped, a torn (unterminated or unparsable) last line is cut
  away and redone; samples from a changed definition are refused.
* ``summary.json`` per variant: n, P(phase 3) and its Monte Carlo error
  ``sqrt(p (1 - p) / n)`` at the scenario's tolerance, P(phase 3) against the tolerances
  recomputed from each sample's ``max_fallback`` (`phases.phase3_probability`),
  statistics of the phase durations and other outputs, failures.
* ``phase3_probability.png`` (Fig 7.14), ``phase_durations.png`` (Fig 7.15),
  ``phase3_tolerance.png`` (the sensitivity of P(phase 3) to the tolerance).

The work is a module-level function of plain data, `run_sample`, so it runs on any Dask
worker that can import cellshape.  Units: um, min.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
import math
import os
import re
import sys
import time as wallclock
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from . import scenario as sc
from ._jit import warm_up
from .output import jsonable
from .errors import MonteCarloError, OutputError, ScenarioError
from .scenario import Scenario

log = logging.getLogger(__name__)

__all__ = [
    "Distribution",
    "MonteCarlo",
    "MonteCarloError",
    "Sample",
    "Variant",
    "load",
    "plot_phase3",
    "plot_durations",
    "plot_tolerance",
    "read_samples",
    "run",
    "run_sample",
    "summarise",
]

SAMPLES_FILE = "samples.jsonl"
SUMMARY_FILE = "summary.json"
LOCK_FILE = ".montecarlo.lock"
FORMAT = 1
MAX_SAMPLES = 10_000_000
IN_FLIGHT_PER_WORKER = 4

DEFAULT_TOLERANCES = (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0)
CHANNEL_OUTPUTS = ("phase3", "phase_durations", "phase_intervals", "phase_events",
                   "phase3_tolerance", "max_fallback", "transit_complete", "pressure_max_kpa")
GENERAL_OUTPUTS = ("steps", "t_end", "cells", "sources_on", "wound_area_ratio")
DEFAULT_OUTPUTS = ("phase3", "phase_durations", "max_fallback", "transit_complete",
                   "pressure_max_kpa")
TOP_KEYS = ("name", "description", "base", "set", "seed", "samples", "parameters",
            "variants", "outputs", "tolerances")
VARIANT_KEYS = ("description", "set", "parameters")
KINDS = ("uniform", "normal", "lognormal", "fixed", "choice")
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
_PIECE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


# ---------------------------------------------------------------------------------------
# Key paths into a scenario

def _parts(path: Any, source: str, key: str) -> tuple:
    """'cells[0].shape.R' -> ('cells', 0, 'shape', 'R')."""
    if not isinstance(path, str) or not path:
        raise ScenarioError(source, key, "a scenario key path like cells[0].shape.R", path)
    parts: list = []
    for piece in path.split("."):
        m = _PIECE.match(piece)
        if not m:
            raise ScenarioError(source, key, "a scenario key path like cells[0].shape.R", path)
        parts.append(m.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return tuple(parts)


def _path(parts: Sequence) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _leaf_type(scenario: Scenario, parts: tuple, source: str, key: str, *, section_ok: bool):
    """Walk the typed scenario along `parts`; return the type hint of the value reached.

    Raises a ScenarioError (at `key` of `source`) for a path that does not exist in the
    schema, runs through an absent optional section (a channel the base has not got), or
    (unless `section_ok`) ends on a whole section instead of a value.
    """
    obj: Any = scenario
    hint: Any = Scenario
    for depth, part in enumerate(parts):
        here = _path(parts[:depth]) or "(top level)"
        if obj is None:
            raise ScenarioError(source, key, f"a key of a section the scenario has "
                                f"({here} is absent: set the whole section first)")
        if dataclasses.is_dataclass(obj):
            names = [f.name for f in dataclasses.fields(obj)]
            if not isinstance(part, str) or part not in names:
                raise ScenarioError(source, key, f"a scenario key path ({part!r} is not one of "
                                    f"the keys of {here}: {', '.join(names)})")
            hint = typing.get_type_hints(type(obj))[part]
            obj = getattr(obj, part)
        elif isinstance(obj, (list, tuple)):
            if not isinstance(part, int) or part >= len(obj):
                raise ScenarioError(source, key, f"a scenario key path ({here} has "
                                    f"{len(obj)} entries; index {part!r})")
            args = typing.get_args(hint)
            hint = args[part] if typing.get_origin(hint) is tuple else args[0]
            obj = obj[part]
        else:
            raise ScenarioError(source, key, f"a scenario key path ({here} is a value, "
                                f"not a section)")
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    base = args[0] if typing.get_origin(hint) in (typing.Union, types.UnionType) \
        and len(args) == 1 else hint
    if not section_ok and (dataclasses.is_dataclass(obj) or dataclasses.is_dataclass(base)
                           or typing.get_origin(base) is list):
        raise ScenarioError(source, key, "a key path to a single value, not a section")
    return base


def _assign(data: dict, parts: tuple, value: Any) -> None:
    """Set `value` at `parts` in explicit scenario data (as `Scenario.to_dict` gives).

    A mapping is merged into a mapping (recursively), except that a mapping with a
    different ``kind`` (a shape) replaces it.
    """
    node: Any = data
    for part in parts[:-1]:
        node = node[part]
    last = parts[-1]
    old = node[last]
    node[last] = _merge(old, value)


def _merge(old: Any, new: Any) -> Any:
    same_kind = isinstance(old, dict) and isinstance(new, dict) \
        and new.get("kind", old.get("kind")) == old.get("kind")
    if same_kind:
        out = dict(old)
        for k, v in new.items():
            out[k] = _merge(old[k], v) if k in old else copy.deepcopy(v)
        return out
    return copy.deepcopy(new)


# ---------------------------------------------------------------------------------------
# Distributions

def _number(value, source, key, what="a number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(source, key, what, value)
    return float(value)


@dataclass(frozen=True)
class Distribution:
    """One drawn scenario value.

    kind : 'uniform' (args (low, high)), 'normal' / 'lognormal' (args (mean, sd); for
    lognormal of the log), 'fixed' (args: the values, cycled by sample index), 'choice'
    (args (values, p)).
    """

    kind: str
    args: tuple

    @classmethod
    def parse(cls, spec: Any, source: str, key: str) -> "Distribution":
        expected = "a mapping with one of " + ", ".join(KINDS)
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in KINDS:
            raise ScenarioError(source, key, expected + " (a constant belongs in set)", spec)
        kind, arg = next(iter(spec.items()))
        k = f"{key}.{kind}"
        if kind == "uniform":
            what = "a list [low, high] of two numbers with low < high"
            if not isinstance(arg, list) or len(arg) != 2:
                raise ScenarioError(source, k, what, arg)
            low, high = (_number(a, source, k, what) for a in arg)
            if not low < high:
                raise ScenarioError(source, k, what, arg)
            return cls(kind, (low, high))
        if kind in ("normal", "lognormal"):
            if not isinstance(arg, dict):
                raise ScenarioError(source, k, "a mapping {mean, sd}", arg)
            for name in arg:
                if name not in ("mean", "sd"):
                    raise ScenarioError(source, f"{k}.{name}", "one of the keys mean, sd (unknown key)")
            for name in ("mean", "sd"):
                if name not in arg:
                    raise ScenarioError(source, f"{k}.{name}", "a number (missing)")
            mean = _number(arg["mean"], source, f"{k}.mean")
            sd = _number(arg["sd"], source, f"{k}.sd", "a number >= 0")
            if sd < 0:
                raise ScenarioError(source, f"{k}.sd", "a number >= 0", arg["sd"])
            return cls(kind, (mean, sd))
        if kind == "fixed":
            if not isinstance(arg, list) or not arg:
                raise ScenarioError(source, k, "a non-empty list of values", arg)
            return cls(kind, tuple(arg))
        # choice
        if not isinstance(arg, dict):
            raise ScenarioError(source, k, "a mapping {values, p}", arg)
        for name in arg:
            if name not in ("values", "p"):
                raise ScenarioError(source, f"{k}.{name}", "one of the keys values, p (unknown key)")
        values = arg.get("values")
        if not isinstance(values, list) or not values:
            raise ScenarioError(source, f"{k}.values", "a non-empty list of values", values)
        p = arg.get("p")
        if p is None:
            p = [1.0 / len(values)] * len(values)
        else:
            what = f"a list of {len(values)} probabilities >= 0 summing to 1"
            if not isinstance(p, list) or len(p) != len(values):
                raise ScenarioError(source, f"{k}.p", what, p)
            p = [_number(q, source, f"{k}.p", what) for q in p]
            if min(p) < 0 or abs(sum(p) - 1.0) > 1e-9:
                raise ScenarioError(source, f"{k}.p", what, arg["p"])
        return cls(kind, (tuple(values), tuple(p)))

    @property
    def continuous(self) -> bool:
        return self.kind in ("uniform", "normal", "lognormal")

    def candidates(self) -> list:
        """Values checked against the schema at load time: end points, centre, the list."""
        if self.kind == "uniform":
            return list(self.args)
        if self.kind == "normal":
            return [self.args[0]]
        if self.kind == "lognormal":
            return [math.exp(self.args[0])]
        values = self.args if self.kind == "fixed" else self.args[0]
        unique: list = []
        for v in values:
            if v not in unique:
                unique.append(v)
        return unique

    def draw(self, rng: np.random.Generator, index: int) -> Any:
        """One value for sample `index` (fixed: no draw from `rng`)."""
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "normal":
            return float(rng.normal(*self.args))
        if self.kind == "lognormal":
            return float(rng.lognormal(*self.args))
        if self.kind == "fixed":
            return copy.deepcopy(self.args[index % len(self.args)])
        values, p = self.args
        return copy.deepcopy(values[int(rng.choice(len(values), p=np.asarray(p)))])

    def spec(self) -> dict:
        if self.kind == "choice":
            return {"choice": {"values": list(self.args[0]), "p": list(self.args[1])}}
        if self.kind in ("normal", "lognormal"):
            return {self.kind: {"mean": self.args[0], "sd": self.args[1]}}
        return {self.kind: list(self.args)}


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

    def sample(self, variant: str, index: int) -> Sample:
        """Sample `index` of `variant`: its seed, drawn parameters and scenario data."""
        v = self.variants[variant]
        ss = np.random.SeedSequence(self.seed, spawn_key=(v.stream, int(index)))
        draws_ss, run_ss = ss.spawn(2)
        rng = np.random.default_rng(draws_ss)
        seed = int(run_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
        data = copy.deepcopy(v.data)
        drawn = {}
        for key, dist in v.distributions.items():
            value = dist.draw(rng, index)
            _assign(data, _parts(key, self.source, key), value)
            drawn[key] = value
        data["seed"] = seed
        return Sample(variant, int(index), seed, drawn, data)

    def plan(self, variants: Sequence[str] | None = None, samples: int | None = None
             ) -> Iterator[tuple[str, int]]:
        """(variant, index) pairs, index-major so that a partial run covers every variant."""
        names = list(self.variants) if variants is None else list(variants)
        n = self.samples if samples is None else samples
        for i in range(n):
            for name in names:
                yield name, i


def _fingerprint(name, data, distributions, seed, outputs) -> str:
    blob = json.dumps({"format": FORMAT, "variant": name, "scenario": data, "seed": seed,
                       "parameters": {k: d.spec() for k, d in distributions.items()},
                       "outputs": list(outputs)}, sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _stream(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")


def _remap(err: ScenarioError, source: str, key: str, context: str | None = None) -> ScenarioError:
    """The same complaint, moved to `key` of the Monte Carlo file.

    Without `context` the scenario's key is the Monte Carlo key (the message is kept);
    with it, the scenario's own key and message are quoted after `context`.
    """
    text = str(err)
    head = f"{err.source}: "
    tail = text[len(head):] if text.startswith(head) else text
    if context is None:
        tail = tail[len(err.key) + 2:] if err.key and tail.startswith(err.key + ": ") else tail
        if tail.startswith("expected "):
            tail = tail[len("expected "):]
        return ScenarioError(source, key, tail)
    return ScenarioError(source, key, f"values that give a valid scenario ({context}{tail})")


def _build(data: dict, source: str) -> Scenario:
    return sc.from_data(copy.deepcopy(data), source)


def _apply_sets(scenario: Scenario, data: dict, sets: Any, source: str, prefix: str) -> tuple[dict, list]:
    """Apply a `set` mapping to explicit data; return (data, [(parts, mc key)])."""
    key = f"{prefix}set" if prefix else "set"
    if sets is None:
        return data, []
    if not isinstance(sets, dict):
        raise ScenarioError(source, key, "a mapping of scenario key paths to values", sets)
    data = copy.deepcopy(data)
    applied = []
    for path, value in sets.items():
        k = f"{key}.{path}"
        parts = _parts(path, source, k)
        _leaf_type(scenario, parts, source, k, section_ok=True)
        _assign(data, parts, value)
        applied.append((parts, k))
    return data, applied


def _shadowed(scenario: Scenario, parts: tuple) -> str | None:
    """A per-cell value that makes a cell_defaults key ineffective, if any."""
    if len(parts) == 2 and parts[0] == "cell_defaults":
        for i, cell in enumerate(scenario.cells):
            if hasattr(cell, parts[1]) and getattr(cell, parts[1]) is not None:
                return f"cells[{i}].{parts[1]}"
    return None


def _check_built(data: dict, applied: list, source: str, fallback_key: str) -> Scenario:
    try:
        return _build(data, source)
    except ScenarioError as err:
        for parts, k in applied:
            p = _path(parts)
            if err.key == p or err.key.startswith(p + ".") or err.key.startswith(p + "["):
                raise _remap(err, source, k + err.key[len(p):]) from None
        raise _remap(err, source, fallback_key, "") from None


def _parse_distributions(spec: Any, scenario: Scenario, source: str, prefix: str) -> dict:
    key = f"{prefix}parameters" if prefix else "parameters"
    if spec is None:
        return {}
    if not isinstance(spec, dict):
        raise ScenarioError(source, key, "a mapping of scenario key paths to distributions", spec)
    out = {}
    for path, dspec in spec.items():
        k = f"{key}.{path}"
        parts = _parts(path, source, k)
        dist = Distribution.parse(dspec, source, k)
        hint = _leaf_type(scenario, parts, source, k, section_ok=False)
        if dist.continuous and hint is not float:
            raise ScenarioError(source, f"{k}.{dist.kind}", f"a distribution of values the key "
                                f"takes ({_path(parts)} takes {_describe(hint)}, not any number: "
                                "use fixed or choice)")
        canonical = _path(parts)
        if canonical in out:
            raise ScenarioError(source, k, "each key once (it is drawn twice)")
        out[canonical] = (dist, k)
    return out


def _describe(hint) -> str:
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    return {int: "an integer", bool: "true or false", str: "a string"}.get(hint, str(hint))


def _check_names(source: str, key: str, mapping: dict) -> None:
    for name in mapping:
        if not isinstance(name, str) or not _NAME.match(name):
            raise ScenarioError(source, f"{key}.{name}", "a variant name of letters, digits, _ and -", name)


def load(path: str | Path) -> MonteCarlo:
    """Read and check a Monte Carlo file; build one scenario per variant to check it."""
    path = Path(path)
    source = str(path)
    raw = sc._read_yaml(path)
    if not isinstance(raw, dict):
        raise ScenarioError(source, "(top level)", "a YAML mapping of Monte Carlo keys", raw)
    for k in raw:
        if k not in TOP_KEYS:
            raise ScenarioError(source, str(k), f"one of the keys {', '.join(TOP_KEYS)} (unknown key)")
    name = raw.get("name", path.stem)
    description = raw.get("description", "")
    for k, v in (("name", name), ("description", description)):
        if not isinstance(v, str):
            raise ScenarioError(source, k, "a string", v)

    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(source, "seed", "an integer >= 0", seed)
    samples = raw.get("samples")
    if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_SAMPLES:
        raise ScenarioError(source, "samples", f"an integer in [1, {MAX_SAMPLES}]",
                            samples if "samples" in raw else "nothing (missing)")

    base = raw.get("base")
    if not isinstance(base, str) or not base:
        raise ScenarioError(source, "base", "the path of a scenario file, relative to this file",
                            base if "base" in raw else "nothing (missing)")
    base_path = path.parent / base
    if not base_path.is_file():
        raise ScenarioError(source, "base", f"an existing scenario file ({base_path} not found)", base)
    base_scenario = sc.load(base_path)          # errors name the base file and its key
    base_data = base_scenario.to_dict()

    common_data, common_applied = _apply_sets(base_scenario, base_data, raw.get("set"), source, "")
    common = _check_built(common_data, common_applied, source, "set")
    common_data = common.to_dict()
    common_dists = _parse_distributions(raw.get("parameters"), common, source, "")

    outputs = raw.get("outputs")
    if outputs is None:
        outputs = list(DEFAULT_OUTPUTS) if common.channel is not None else ["steps", "t_end"]
    if not isinstance(outputs, list) or not outputs:
        raise ScenarioError(source, "outputs", "a non-empty list of output names", outputs)
    for i, o in enumerate(outputs):
        if o not in CHANNEL_OUTPUTS + GENERAL_OUTPUTS:
            raise ScenarioError(source, f"outputs[{i}]", "one of "
                                + ", ".join(CHANNEL_OUTPUTS + GENERAL_OUTPUTS), o)
        if outputs.index(o) != i:
            raise ScenarioError(source, f"outputs[{i}]", "each output once", o)

    tolerances = raw.get("tolerances", list(DEFAULT_TOLERANCES))
    what = "a non-empty list of tolerances >= 0 (um)"
    if not isinstance(tolerances, list) or not tolerances:
        raise ScenarioError(source, "tolerances", what, tolerances)
    tolerances = tuple(_number(t, source, "tolerances", what) for t in tolerances)
    if min(tolerances) < 0:
        raise ScenarioError(source, "tolerances", what, raw["tolerances"])

    variants_raw = raw.get("variants")
    if variants_raw is None:
        variants_raw = {"base": {}}
    if not isinstance(variants_raw, dict) or not variants_raw:
        raise ScenarioError(source, "variants", "a non-empty mapping of variant names to "
                            "{set, parameters}", variants_raw)
    _check_names(source, "variants", variants_raw)

    variants = {}
    streams: dict[int, str] = {}
    for vname, vraw in variants_raw.items():
        prefix = f"variants.{vname}."
        vraw = {} if vraw is None else vraw
        if not isinstance(vraw, dict):
            raise ScenarioError(source, f"variants.{vname}", "a mapping with set and/or parameters", vraw)
        for k in vraw:
            if k not in VARIANT_KEYS:
                raise ScenarioError(source, f"{prefix}{k}",
                                    f"one of the keys {', '.join(VARIANT_KEYS)} (unknown key)")
        vdesc = vraw.get("description", "")
        if not isinstance(vdesc, str):
            raise ScenarioError(source, f"{prefix}description", "a string", vdesc)
        data, applied = _apply_sets(common, common_data, vraw.get("set"), source, prefix)
        scenario = _check_built(data, applied, source, f"{prefix}set")
        data = scenario.to_dict()                    # explicit and normalised (10 -> 10.0)
        own = _parse_distributions(vraw.get("parameters"), scenario, source, prefix)
        set_paths = {_path(p) for p, _ in applied}
        dists = {p: dk for p, dk in common_dists.items() if p not in set_paths and p not in own}
        dists.update(own)
        for p, (dist, k) in dists.items():
            _leaf_type(scenario, _parts(p, source, k), source, k, section_ok=False)
        for parts, k in common_applied + applied:
            shadow = _shadowed(scenario, parts)
            if shadow:
                raise ScenarioError(source, k, f"a key that takes effect ({shadow} of the base "
                                    "scenario overrides it; set that instead)")
        for p, (dist, k) in dists.items():
            shadow = _shadowed(scenario, _parts(p, source, k))
            if shadow:
                raise ScenarioError(source, k, f"a key that takes effect ({shadow} of the base "
                                    "scenario overrides it; draw that instead)")
            for value in dist.candidates():          # each value the draws can take, alone
                trial = copy.deepcopy(data)
                _assign(trial, _parts(p, source, k), value)
                try:
                    _build(trial, source)
                except ScenarioError as err:
                    context = None if err.key == p else f"with {p} = {value!r}: "
                    raise _remap(err, source, f"{k}.{dist.kind}", context) from None
        if dists:                                    # and all together
            trial = copy.deepcopy(data)
            for p, (dist, k) in dists.items():
                _assign(trial, _parts(p, source, k), dist.candidates()[0])
            try:
                _build(trial, source)
            except ScenarioError as err:
                raise _remap(err, source, f"{prefix}parameters",
                             "with every distribution at its first value: ") from None
        for i, o in enumerate(outputs):
            if o in CHANNEL_OUTPUTS and scenario.channel is None:
                raise ScenarioError(source, f"outputs[{i}]", f"an output the scenario gives "
                                    f"({o} needs a channel; variant {vname} has none)", o)
        stream = _stream(vname)
        if stream in streams:  # pragma: no cover - a 1 in 4e9 accident
            raise ScenarioError(source, f"variants.{vname}", f"a name whose seed stream differs "
                                f"from variant {streams[stream]}'s (rename one)")
        streams[stream] = vname
        plain = {p: d for p, (d, _) in dists.items()}
        variants[vname] = Variant(vname, vdesc, stream, data, scenario, plain,
                                  _fingerprint(vname, data, plain, seed, outputs))
    return MonteCarlo(name=name, description=description, source=source, base=str(base_path),
                      seed=seed, samples=samples, variants=variants, outputs=tuple(outputs),
                      tolerances=tolerances)


# ---------------------------------------------------------------------------------------
# The work of one sample (runs on a Dask worker)

def run_sample(scenario_data: dict, seed: int, outputs: Sequence[str],
               source: str = "<sample>") -> dict:
    """Build and run one scenario from plain data; never raises.

    scenario_data : explicit scenario data (as `Scenario.to_dict`); seed : the run's seed;
    outputs : keys of the run summary to return.  Returns ``{status, error, outputs,
    wall_time_s}``; status is the run's (``completed``, ``failed``, ``interrupted``) or
    ``error`` if building or running raised (the message is in ``error``).
    """
    start = wallclock.perf_counter()
    try:
        from .runner import run as run_scenario

        warm_up()    # once a worker process (a no-op after the first sample)
        scenario = sc.from_data(copy.deepcopy(scenario_data), source)
        summary, _ = run_scenario(scenario, None, seed=seed, gif=False, plots=False,
                                  progress=False)
        status = summary["status"]
        error = summary.get("reason") if status != "completed" else None
        values = {k: jsonable(summary.get(k)) for k in outputs}
    except Exception as err:  # noqa: BLE001 - a failed sample is data, the run goes on
        status, error, values = "error", f"{type(err).__name__}: {err}", None
    return {"status": status, "error": error, "outputs": values,
            "wall_time_s": wallclock.perf_counter() - start}


# ---------------------------------------------------------------------------------------
# The results file

class _Appender:
    """Appends whole lines atomically: one os.write of the line on an O_APPEND fd, fsync."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def write(self, record: dict) -> None:
        line = (json.dumps(jsonable(record), separators=(",", ":"), allow_nan=False) + "\n").encode()
        written = os.write(self.fd, line)
        if written != len(line):      # a regular file only does this when the disk is full
            raise OSError(f"short write to the samples file ({written} of {len(line)} bytes)")
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


RECORD_KEYS = ("variant", "index", "seed", "definition", "parameters", "status", "error",
               "outputs", "wall_time_s")


def read_samples(path: str | Path, repair: bool = False) -> list[dict]:
    """The records of a samples file, in file order.

    A last line without its newline, or that does not parse (a write torn by a crash),
    is dropped, and with ``repair`` cut off the file so that its sample is redone.  Any
    other unparsable line is an `OutputError` (the file is damaged).
    """
    path = Path(path)
    if not path.exists():
        return []
    records: list[dict] = []
    offset = 0
    torn_at = None
    with open(path, "rb") as fh:
        lines = fh.readlines()
    for no, line in enumerate(lines, start=1):
        last = no == len(lines)
        try:
            if not line.endswith(b"\n"):
                raise ValueError("unterminated line")
            record = json.loads(line)
            if not isinstance(record, dict) or any(k not in record for k in RECORD_KEYS):
                raise ValueError("not a sample record")
        except (ValueError, UnicodeDecodeError):
            if last:
                torn_at = offset
                break
            raise OutputError(str(path), f"line {no}: expected a JSON sample record (the file "
                                         "is damaged; move it away to start again)") from None
        records.append(record)
        offset += len(line)
    if torn_at is not None:
        log.warning("%s: dropping a torn last line (%d bytes); its sample is redone",
                    path, len(lines[-1]))
        if repair:
            os.truncate(path, torn_at)
    return records


# ---------------------------------------------------------------------------------------
# Running

class _Bar:
    """Samples done, failures and time left, on stderr when it is a terminal."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool | None, stream=None):
        self.total, self.done0, self.done, self.failed = total, done, done, failed
        self.stream = sys.stderr if stream is None else stream
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.start = wallclock.perf_counter()
        self.first = None            # time of the first result: the rate excludes start-up
        self.last = 0.0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += bool(failed)
        if not self.enabled:
            return
        now = wallclock.perf_counter()
        if self.first is None:
            self.first = now
        if now - self.last < 0.2 and self.done < self.total:
            return
        self.last = now
        elapsed = now - self.start
        new = self.done - self.done0 - 1
        left = (self.total - self.done) * (now - self.first) / new if new > 0 else float("nan")
        frac = self.done / self.total if self.total else 1.0
        self.stream.write(f"\r[{'#' * int(30 * frac):<30}] {self.done}/{self.total} samples, "
                          f"{self.failed} failed, {elapsed:7.1f} s, {left:7.1f} s left ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _lock(out: Path) -> int:
    import fcntl

    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputError(str(out), "another `cellshape montecarlo` is writing to this "
                                    "output directory") from None
    return fd


#: Dask settings of the local cluster's workers.  Dask's statistical profiler samples a
#: worker's stack every 10 ms and keeps one call tree a second for the last 1000 s
#: (``profile_history`` and ``profile_keys_history``): ~30 KB a tree for our call stacks,
#: ~100 MB a worker after 1000 s of work.  Workers started by the user for
#: ``--scheduler`` need ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` in their
#: environment for the same (README).
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False}


def _open_client(workers: int | None, scheduler: str | None):
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="30s")
        except (OSError, ValueError) as err:
            raise MonteCarloError("--scheduler", scheduler, f"the address of a running Dask "
                                  f"scheduler ({type(err).__name__}: {err})") from None
        try:
            client.wait_for_workers(1, timeout=120)
        except TimeoutError:
            client.close()
            raise MonteCarloError("--scheduler", scheduler, "a scheduler with at least one "
                                  "worker (none joined within 120 s)") from None
        return client, None, max(1, sum(client.nthreads().values()))
    n = workers or os.cpu_count() or 1
    warm_up()        # compile (or load) the kernels here, before the workers read the cache
    import dask

    # Without LOCAL_WORKER_CONFIG a worker grew from ~240 MB to 310 MB over 2000 samples;
    # each Nanny hands the config of its creation to its worker process (also on restart).
    # No dashboard; the scheduler's small HTTP server (health routes) on a free local port.
    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    return Client(cluster), cluster, n


def run(mc: MonteCarlo, out_dir: str | Path, *, samples: int | None = None,
        workers: int | None = None, scheduler: str | None = None,
        variants: Sequence[str] | None = None, progress: bool | None = None,
        plots: bool = True, experiment: dict | None = None) -> dict:
    """Run (or resume) the Monte Carlo `mc` on Dask, streaming samples to `out_dir`.

    samples : samples per variant (default the file's); workers : processes of the local
    cluster (default os.cpu_count()); scheduler : address of an existing Dask scheduler
    (instead of a local cluster); variants : names to run (default all).  Samples
    already in ``out_dir/samples.jsonl`` are skipped.  Writes summary.json (and plots)
    from every sample in the file, also when interrupted, and returns the summary.
    """
    out = Path(out_dir)
    names = list(mc.variants) if variants is None else list(variants)
    for v in names:
        if v not in mc.variants:
            raise ScenarioError(mc.source, "variants", f"a variant of the file (one of "
                                f"{', '.join(mc.variants)})", v)
    n = mc.samples if samples is None else int(samples)
    if not 1 <= n <= MAX_SAMPLES:
        raise ScenarioError("--samples", "", f"an integer in [1, {MAX_SAMPLES}]", n)
    out.mkdir(parents=True, exist_ok=True)
    path = out / SAMPLES_FILE
    lock = _lock(out)
    try:
        records = read_samples(path, repair=True)
        done: set[tuple[str, int]] = set()
        failed = 0
        for r in records:
            v = mc.variants.get(r["variant"])
            if v is not None and r["definition"] != v.fingerprint:
                raise OutputError(str(path), f"variant {r['variant']}: expected samples of the "
                                             "same Monte Carlo definition (the file or its base "
                                             "scenario changed since these samples; use another "
                                             "--out)")
            if r["variant"] in names and r["index"] < n:
                done.add((r["variant"], r["index"]))
                failed += r["status"] != "completed"
        del records
        todo = [(v, i) for v, i in mc.plan(names, n) if (v, i) not in done]
        total = n * len(names)
        interrupted = False
        if todo:
            interrupted = _execute(mc, todo, path, workers, scheduler,
                                   _Bar(total, len(done), failed, progress))
        summary = summarise(mc, read_samples(path), n)
        from .output import write_json_atomic

        write_json_atomic(out / SUMMARY_FILE, summary)
        if plots:
            write_plots(mc, summary, out, n, experiment=experiment)
    finally:
        os.close(lock)
    if interrupted:
        raise KeyboardInterrupt
    return summary


def _execute(mc: MonteCarlo, todo: list, path: Path, workers, scheduler, bar: _Bar) -> bool:
    """Submit `todo` with a bounded number in flight; append each result as it arrives."""
    from concurrent.futures import CancelledError

    from distributed import as_completed

    appender = _Appender(path)
    client, cluster, n_workers = _open_client(workers, scheduler)
    pending = iter(todo)
    meta: dict[str, Sample] = {}
    ac = as_completed()

    def submit() -> bool:
        try:
            v, i = next(pending)
        except StopIteration:
            return False
        s = mc.sample(v, i)
        key = f"cellshape-mc-{mc.variants[v].fingerprint[:8]}-{v}-{i}"
        future = client.submit(run_sample, s.data, s.seed, list(mc.outputs),
                               f"{mc.source} [variant {v}, sample {i}]", key=key, pure=False)
        meta[future.key] = s
        ac.add(future)
        return True

    try:
        for _ in range(IN_FLIGHT_PER_WORKER * n_workers):
            if not submit():
                break
        for future in ac:
            s = meta.pop(future.key)
            try:
                result = future.result()
            except CancelledError as err:
                raise MonteCarloError(str(path), "", "a cluster that keeps the tasks (Dask "
                                      f"cancelled sample {s.index} of {s.variant}: {err}); "
                                      "re-run the same command to resume") from None
            except Exception as err:  # noqa: BLE001 - e.g. KilledWorker: record, go on
                result = {"status": "error", "error": f"{type(err).__name__}: {err}",
                          "outputs": None, "wall_time_s": None}
            del future
            if result["status"] != "interrupted":          # an interrupted run is redone
                appender.write({"variant": s.variant, "index": s.index, "seed": s.seed,
                                "definition": mc.variants[s.variant].fingerprint,
                                "parameters": s.parameters, "status": result["status"],
                                "error": result["error"], "outputs": result["outputs"],
                                "wall_time_s": result["wall_time_s"]})
                bar.update(result["status"] != "completed")
            submit()
        return False
    except KeyboardInterrupt:
        return True
    finally:
        bar.close()
        appender.close()
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------------------------
# Summaries

def _stats(values: Sequence[float]) -> dict:
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "sd": None, "median": None, "q1": None, "q3": None,
                "min": None, "max": None}
    q1, med, q3 = np.percentile(x, [25, 50, 75])
    return {"n": int(x.size), "mean": float(x.mean()),
            "sd": float(x.std(ddof=1)) if x.size > 1 else None,
            "median": float(med), "q1": float(q1), "q3": float(q3),
            "min": float(x.min()), "max": float(x.max())}


def _by_variant(mc: MonteCarlo, records: Iterable[dict], samples: int) -> dict[str, list[dict]]:
    """Records of the current definition with index < samples, once per (variant, index)."""
    out: dict[str, dict[int, dict]] = {v: {} for v in mc.variants}
    for r in records:
        v = mc.variants.get(r["variant"])
        if v is None or r["definition"] != v.fingerprint or r["index"] >= samples:
            continue
        out[r["variant"]].setdefault(r["index"], r)
    return {v: [rs[i] for i in sorted(rs)] for v, rs in out.items()}


def _ok(record: dict) -> bool:
    return record["status"] == "completed" and record["outputs"] is not None


def _durations(ok: list[dict]) -> tuple[list[dict], str]:
    """Samples whose phase durations are final (transit complete) when that is recorded."""
    if ok and all("transit_complete" in r["outputs"] for r in ok):
        return [r for r in ok if r["outputs"]["transit_complete"]], "completed transits"
    return ok, "all completed runs"


def summarise(mc: MonteCarlo, records: Iterable[dict], samples: int | None = None) -> dict:
    """Per-variant statistics of the recorded samples (see the module docstring)."""
    from .phases import phase3_probability

    n_target = mc.samples if samples is None else samples
    grouped = _by_variant(mc, records, n_target)
    out = {"name": mc.name, "description": mc.description, "source": mc.source,
           "base": mc.base, "root_seed": mc.seed, "samples": n_target,
           "tolerances": list(mc.tolerances), "variants": {}}
    for name, recs in grouped.items():
        if not recs:
            continue
        variant = mc.variants[name]
        ok = [r for r in recs if _ok(r)]
        bad = [r for r in recs if not _ok(r)]
        entry: dict[str, Any] = {
            "description": variant.description,
            "n": len(ok), "records": len(recs), "samples_planned": n_target,
            "complete": len(recs) == n_target,
            "failures": len(bad),
            "failure_examples": [{"index": r["index"], "status": r["status"], "error": r["error"]}
                                 for r in bad[:5]],
            "tolerance": variant.tolerance,
            "parameters": {k: d.spec() for k, d in variant.distributions.items()},
        }
        if ok and "phase3" in mc.outputs:
            p = float(np.mean([bool(r["outputs"]["phase3"]) for r in ok]))
            entry["p_phase3"] = p
            entry["mc_error"] = math.sqrt(p * (1.0 - p) / len(ok))
        if ok and "transit_complete" in mc.outputs:
            entry["n_transit_complete"] = int(sum(bool(r["outputs"]["transit_complete"]) for r in ok))
        if ok and "max_fallback" in mc.outputs:
            m = [r["outputs"]["max_fallback"] for r in ok if r["outputs"]["max_fallback"] is not None]
            if m:
                p_tol, err_tol = phase3_probability(m, np.asarray(mc.tolerances))
                entry["phase3_vs_tolerance"] = {"tolerance": list(mc.tolerances),
                                                "p": p_tol.tolist(), "mc_error": err_tol.tolist(),
                                                "n": len(m)}
        if ok and "phase_durations" in mc.outputs:
            chosen, over = _durations(ok)
            entry["phase_durations"] = {
                ph: _stats([(r["outputs"]["phase_durations"] or {}).get(ph) for r in chosen])
                for ph in ("1", "2", "3", "4")}
            entry["phase_durations_over"] = f"{over} ({len(chosen)} samples)"
        scalars = {}
        for o in mc.outputs:
            if o in ("phase3", "phase_durations", "phase_intervals", "phase_events",
                     "transit_complete", "cells", "sources_on"):
                continue
            values = [r["outputs"].get(o) for r in ok]
            if values and all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                              for v in values):
                scalars[o] = _stats(values)
        entry["outputs"] = scalars
        wall = [r["wall_time_s"] for r in recs if r["wall_time_s"] is not None]
        entry["wall_time_s"] = {"total": float(sum(wall)),
                                "mean": float(np.mean(wall)) if wall else None}
        out["variants"][name] = entry
    return out


# ---------------------------------------------------------------------------------------
# Plots (matplotlib, Agg; only after a run)

def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_phase3(summary: dict, path: str | Path, experiment: dict | None = None) -> Path:
    """Fig 7.14: P(phase 3) per variant with its Monte Carlo error as error bars.

    experiment : optional ``{"p": float, "error": float | None, "label": str,
    "source": str}`` drawn beside the model (Mak et al. 2013 values from a cited data
    file; None: the plot says that no experimental value was given).
    """
    plt = _pyplot()
    names = [v for v, e in summary["variants"].items() if e.get("p_phase3") is not None]
    p = [summary["variants"][v]["p_phase3"] for v in names]
    err = [summary["variants"][v]["mc_error"] for v in names]
    tols = {summary["variants"][v]["tolerance"] for v in names}
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(names))
    ax.bar(x, p, yerr=err, capsize=4, color="tab:blue", label="model (+- MC error)")
    for xi, v in zip(x, names):
        ax.annotate(f"n = {summary['variants'][v]['n']}", (xi, 0.01), ha="center", fontsize=7,
                    color="white")
    labels = list(names)
    if experiment is not None:
        ax.bar(len(names), experiment["p"], yerr=experiment.get("error"), capsize=4,
               color="tab:gray", hatch="//", label=experiment.get("source", "experiment"))
        labels.append(experiment.get("label", "experiment"))
    else:
        ax.text(0.99, 0.97, "experiment: no data file given", transform=ax.transAxes,
                ha="right", va="top", fontsize=8, color="gray")
    ax.set_xticks(np.arange(len(labels)), labels, rotation=20)
    ax.set_ylabel("P(phase 3)")
    ax.set_ylim(0, 1)
    tol = ", ".join("drawn" if t is None else f"{t:g} um" for t in sorted(tols, key=str))
    ax.set_title(f"{summary['name']}: probability of phase 3 (tolerance {tol})")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_durations(durations: dict[str, dict[str, list[float]]], path: str | Path,
                   title: str = "") -> Path:
    """Fig 7.15: box plots of the phase durations (min), one panel per phase.

    durations : {variant: {"1": [...], ..., "4": [...]}}.
    """
    plt = _pyplot()
    names = list(durations)
    fig, axes = plt.subplots(1, 4, figsize=(13, 4), sharey=False)
    for ax, ph in zip(axes, ("1", "2", "3", "4")):
        data = [durations[v][ph] for v in names]
        keep = [i for i, d in enumerate(data) if d]
        if keep:
            ax.boxplot([data[i] for i in keep], positions=[i + 1 for i in keep])
        ax.set_xticks(np.arange(1, len(names) + 1), names, rotation=30, fontsize=8)
        ax.set_title(f"phase {ph}")
        ax.set_ylabel("duration (min)")
        ax.grid(alpha=0.3)
    fig.suptitle(title or "phase durations")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_tolerance(summary: dict, path: str | Path) -> Path:
    """P(phase 3) against the fall-back tolerance (um), +- MC error band, per variant."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for v, e in summary["variants"].items():
        curve = e.get("phase3_vs_tolerance")
        if not curve:
            continue
        t, p, err = (np.asarray(curve[k], float) for k in ("tolerance", "p", "mc_error"))
        line, = ax.plot(t, p, "o-", label=f"{v} (n = {curve['n']})")
        ax.fill_between(t, p - err, p + err, color=line.get_color(), alpha=0.2)
    for t in {e.get("tolerance") for e in summary["variants"].values()} - {None}:
        ax.axvline(t, color="gray", ls="--", lw=1)
        ax.annotate(f"scenario tolerance {t:g} um", (t, 0.95), fontsize=7, color="gray",
                    xytext=(3, 0), textcoords="offset points")
    ax.set_xlabel("fall-back tolerance (um)")
    ax.set_ylabel("P(phase 3)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{summary['name']}: sensitivity of P(phase 3) to the tolerance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_plots(mc: MonteCarlo, summary: dict, out: Path, samples: int,
                experiment: dict | None = None) -> list[Path]:
    """The three figures, for the variants with phase outputs."""
    written = []
    if any(e.get("p_phase3") is not None for e in summary["variants"].values()):
        written.append(plot_phase3(summary, out / "phase3_probability.png", experiment))
    if any("phase3_vs_tolerance" in e for e in summary["variants"].values()):
        written.append(plot_tolerance(summary, out / "phase3_tolerance.png"))
    if "phase_durations" in mc.outputs:
        grouped = _by_variant(mc, read_samples(out / SAMPLES_FILE), samples)
        durations = {}
        for v, recs in grouped.items():
            ok = [r for r in recs if _ok(r)]
            if not ok:
                continue
            chosen, _ = _durations(ok)
            durations[v] = {ph: [d for d in ((r["outputs"]["phase_durations"] or {}).get(ph)
                                             for r in chosen) if d is not None]
                            for ph in ("1", "2", "3", "4")}
        if durations:
            written.append(plot_durations(durations, out / "phase_durations.png",
                                          f"{mc.name}: phase durations"))
    return written
