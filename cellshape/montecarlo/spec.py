"""The Monte Carlo file: key paths, loading and checking, variants and their samples.

See the package docstring for the format.  Loading builds one scenario per variant (and
per distribution end point / listed value) so that a bad file fails at once with a
one-line `ScenarioError` naming the file and the key path.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import re
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from .. import scenario as sc
from .. import shipped
from ..errors import ScenarioError
from ..scenario import Scenario
from .distributions import Distribution, _number

FORMAT = 1
MAX_SAMPLES = 10_000_000
DEFAULT_TOLERANCES = (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0)
CHANNEL_OUTPUTS = ("phase3", "phase_durations", "phase_intervals", "phase_events",
                   "phase3_tolerance", "max_fallback", "transit_complete", "pressure_max_kpa")
GENERAL_OUTPUTS = ("steps", "t_end", "cells", "sources_on", "wound_area_ratio")
DEFAULT_OUTPUTS = ("phase3", "phase_durations", "max_fallback", "transit_complete",
                   "pressure_max_kpa")
TOP_KEYS = ("name", "description", "base", "set", "seed", "samples", "parameters",
            "variants", "outputs", "tolerances")
VARIANT_KEYS = ("description", "set", "parameters")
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

    @property
    def fingerprints(self) -> dict[str, str]:
        """{variant name: definition fingerprint}: what a samples file of this file holds."""
        return {name: v.fingerprint for name, v in self.variants.items()}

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
    """Read and check a Monte Carlo file; build one scenario per variant to check it.

    `path` may also be the name of a shipped file (``mak2013_snb10``) when no such file
    exists (:mod:`cellshape.shipped`).
    """
    path = shipped.resolve(path)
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


