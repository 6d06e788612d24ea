"""A Monte Carlo file read and checked: key paths, sets, distributions, sweeps (`load`).

Loading builds one scenario per variant (and per distribution end point / listed value)
so that a bad file fails at once with a one-line `ScenarioError` naming the file and the
key path.
"""
from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import re
import types
import typing
from pathlib import Path
from typing import Any, Iterator

from ...scenario import schema as sc
from ...scenario import keypath, shipped, yamlfile
from ...support.errors import ScenarioError
from ...scenario.schema import Scenario
from . import observed as observed_csv
from .distributions import Distribution
from .spec import (CELL_OUTPUTS, CHANNEL_OUTPUTS, DEFAULT_OUTPUTS, GENERAL_OUTPUTS, MAX_POINTS,
                   MAX_SAMPLES, MonteCarlo, Variant, _fingerprint, _MonteCarloFile, _VariantFile,
                   variant_stream)

_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


# ---------------------------------------------------------------------------------------
# Key paths into a scenario

def _leaf_type(scenario: Scenario, parts: tuple, source: str, key: str, *, section_ok: bool):
    """Walk the typed scenario along `parts`; return the type hint of the value reached.

    Raises a ScenarioError (at `key` of `source`) for a path that does not exist in the
    schema, runs through an absent optional section (a channel the base has not got), or
    (unless `section_ok`) ends on a whole section instead of a value.
    """
    obj: Any = scenario
    hint: Any = Scenario
    for depth, part in enumerate(parts):
        here = keypath.format(parts[:depth]) or "(top level)"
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
    if not sets:
        return data, []
    data = copy.deepcopy(data)
    applied = []
    for path, value in sets.items():
        k = f"{key}.{path}"
        parts = keypath.parse(path, source, k)
        _leaf_type(scenario, parts, source, k, section_ok=True)
        keypath.assign(data, parts, value, source, merge=True)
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
            p = keypath.format(parts)
            if err.key == p or err.key.startswith(p + ".") or err.key.startswith(p + "["):
                raise _remap(err, source, k + err.key[len(p):]) from None
        raise _remap(err, source, fallback_key, "") from None


def _parse_distributions(spec: Any, scenario: Scenario, source: str, prefix: str) -> dict:
    key = f"{prefix}parameters" if prefix else "parameters"
    if not spec:
        return {}
    out = {}
    for path, dspec in spec.items():
        k = f"{key}.{path}"
        parts = keypath.parse(path, source, k)
        dist = Distribution.parse(dspec, source, k)
        hint = _leaf_type(scenario, parts, source, k, section_ok=False)
        if dist.continuous and hint is not float:
            raise ScenarioError(source, f"{k}.{dist.kind}", f"a distribution of values the key "
                                f"takes ({keypath.format(parts)} takes {_describe(hint)}, not any number: "
                                "use fixed or choice)")
        canonical = keypath.format(parts)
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


def _check_draws(data: dict, dists: dict, source: str, prefix: str, where: str = "") -> None:
    """Build the scenario with each value each distribution can take, alone, then with
    every distribution at its first value: a bad draw fails at load, not in a sample."""
    for p, (dist, k) in dists.items():
        for value in dist.candidates():              # each value the draws can take, alone
            trial = copy.deepcopy(data)
            keypath.assign(trial, keypath.parse(p, source, k), value, source, merge=True)
            try:
                _build(trial, source)
            except ScenarioError as err:
                context = None if err.key == p and not where else f"{where}with {p} = {value!r}: "
                raise _remap(err, source, f"{k}.{dist.kind}", context) from None
    if dists:                                        # and all together
        trial = copy.deepcopy(data)
        for p, (dist, k) in dists.items():
            keypath.assign(trial, keypath.parse(p, source, k), dist.candidates()[0], source,
                           merge=True)
        try:
            _build(trial, source)
        except ScenarioError as err:
            raise _remap(err, source, f"{prefix}parameters",
                         f"{where}with every distribution at its first value: ") from None


def _points(sweep: dict | None, scenario: Scenario, data: dict, dists: dict, source: str,
            prefix: str) -> Iterator[tuple[dict, dict, Scenario]]:
    """(point, data, scenario) for each point of the sweep's grid over one variant (one
    point, {}, without a sweep); each point's scenario is built and checked."""
    if not sweep:
        _check_draws(data, dists, source, prefix)
        yield {}, data, scenario
        return
    keys = []
    for path, values in sweep.items():
        k = f"sweep.{path}"
        parts = keypath.parse(path, source, k)
        _leaf_type(scenario, parts, source, k, section_ok=False)
        canonical = keypath.format(parts)
        if canonical in dists:
            raise ScenarioError(source, k, f"a key that is not drawn ({canonical} has a "
                                "distribution in parameters)")
        if not isinstance(values, list) or not values:
            raise ScenarioError(source, k, "a non-empty list of values", values)
        if len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            raise ScenarioError(source, k, "each value once", values)
        keys.append((canonical, parts, k, values))
    for choice in itertools.product(*(range(len(values)) for *_, values in keys)):
        trial, applied, point = copy.deepcopy(data), [], {}
        for (canonical, parts, k, values), j in zip(keys, choice):
            keypath.assign(trial, parts, values[j], source, merge=True)
            applied.append((parts, f"{k}[{j}]"))
            point[canonical] = values[j]
        built = _check_built(trial, applied, source, "sweep")
        pdata = built.to_dict()
        _check_draws(pdata, dists, source, prefix, f"at the sweep point {point}: ")
        yield point, pdata, built


def _point_name(variant: str, point: dict, implicit: bool) -> str:
    """A sweep point's name (its seeds' stream): its values, after its variant's name
    unless the file has no variants; stable when points are added to the sweep."""
    if not point:
        return variant
    label = ", ".join(f"{k}={json.dumps(v)}" for k, v in point.items())
    return label if implicit else f"{variant}: {label}"


def _load_base(path: Path, source: str) -> Scenario:
    """The base scenario of a Monte Carlo file.  `base:` may name any path, so nothing of
    the file is quoted until it is recognisably a scenario: a ``.yaml``/``.yml`` file holding a
    YAML mapping of scenario keys (`scenario.read_unquoted`).  Then its errors name the base
    file and its key (and the value, as for any scenario)."""
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise ScenarioError(source, "base", "a scenario file ending in .yaml or .yml", str(path))
    raw = sc.read_unquoted(path, f"{path} (the base of {source})")
    return sc.from_data(raw, str(path))       # errors name the base file and its key


def load(path: str | Path, *, observed: bool = True) -> MonteCarlo:
    """Read and check a Monte Carlo file; build one scenario per variant to check it.

    `path` may also be the name of a shipped file (``mak2013_snb10``) when no such file
    exists (:mod:`cellshape.scenario.shipped`).  The file's ``observed`` CSV file is read too
    unless `observed` is False (then `MonteCarlo.observed` is None).
    """
    path = shipped.resolve(path)
    return from_data(yamlfile.read(path), path, observed=observed)


def from_data(raw: Any, path: Path, *, observed: bool = True) -> MonteCarlo:
    """As `load`, from the file's plain data (`path` names it and anchors ``base`` and
    ``observed``)."""
    path = Path(path)
    source = str(path)
    if not isinstance(raw, dict):
        raise ScenarioError(source, "(top level)", "a YAML mapping of Monte Carlo keys", raw)
    f = sc._Builder(source).build(_MonteCarloFile, raw)
    obs = _observed(f.observed, path, source) if observed else None    # a bad CSV: at once
    name = path.stem if f.name is None else f.name
    seed = f.seed
    if f.samples is None:
        raise ScenarioError(source, "samples", f"an integer in [1, {MAX_SAMPLES}]",
                            None if "samples" in raw else "nothing (missing)")
    samples = f.samples
    if not f.base:
        raise ScenarioError(source, "base", "the path of a scenario file, relative to this file",
                            f.base if "base" in raw else "nothing (missing)")
    base_path = path.parent / f.base
    if not base_path.is_file():
        raise ScenarioError(source, "base", f"an existing scenario file ({base_path} not found)",
                            f.base)
    base_scenario = _load_base(base_path, source)
    base_data = base_scenario.to_dict()

    common_data, common_applied = _apply_sets(base_scenario, base_data, f.set, source, "")
    common = _check_built(common_data, common_applied, source, "set")
    common_data = common.to_dict()
    common_dists = _parse_distributions(f.parameters, common, source, "")

    outputs = f.outputs
    if outputs is None:
        outputs = list(DEFAULT_OUTPUTS) if common.channel is not None else ["steps", "t_end"]
    for i, o in enumerate(outputs):
        if o not in CHANNEL_OUTPUTS + GENERAL_OUTPUTS + CELL_OUTPUTS:
            raise ScenarioError(source, f"outputs[{i}]", "one of "
                                + ", ".join(CHANNEL_OUTPUTS + GENERAL_OUTPUTS + CELL_OUTPUTS), o)
        if outputs.index(o) != i:
            raise ScenarioError(source, f"outputs[{i}]", "each output once", o)
    tolerances = tuple(f.tolerances)
    variants_raw = {"base": _VariantFile()} if f.variants is None else f.variants
    _check_names(source, "variants", variants_raw)

    variants = {}
    streams: dict[int, str] = {}
    for vname, vf in variants_raw.items():
        prefix = f"variants.{vname}."
        data, applied = _apply_sets(common, common_data, vf.set, source, prefix)
        scenario = _check_built(data, applied, source, f"{prefix}set")
        data = scenario.to_dict()                    # explicit and normalised (10 -> 10.0)
        own = _parse_distributions(vf.parameters, scenario, source, prefix)
        set_paths = {keypath.format(p) for p, _ in applied}
        dists = {p: dk for p, dk in common_dists.items() if p not in set_paths and p not in own}
        dists.update(own)
        for p, (dist, k) in dists.items():
            _leaf_type(scenario, keypath.parse(p, source, k), source, k, section_ok=False)
        for parts, k in common_applied + applied:
            shadow = _shadowed(scenario, parts)
            if shadow:
                raise ScenarioError(source, k, f"a key that takes effect ({shadow} of the base "
                                    "scenario overrides it; set that instead)")
        for p, (dist, k) in dists.items():
            shadow = _shadowed(scenario, keypath.parse(p, source, k))
            if shadow:
                raise ScenarioError(source, k, f"a key that takes effect ({shadow} of the base "
                                    "scenario overrides it; draw that instead)")
        plain = {p: d for p, (d, _) in dists.items()}
        for point, pdata, pscenario in _points(f.sweep, scenario, data, dists, source, prefix):
            pname = _point_name(vname, point, f.variants is None)
            for i, o in enumerate(outputs):
                if o in CHANNEL_OUTPUTS and pscenario.channel is None:
                    raise ScenarioError(source, f"outputs[{i}]", f"an output the scenario "
                                        f"gives ({o} needs a channel; variant {pname} has none)", o)
            stream = variant_stream(pname)
            if stream in streams:  # pragma: no cover - a 1 in 4e9 accident
                raise ScenarioError(source, f"variants.{vname}", f"a name whose seed stream "
                                    f"differs from variant {streams[stream]}'s (rename one)")
            streams[stream] = pname
            variants[pname] = Variant(pname, vf.description, stream, pdata, pscenario, plain,
                                      _fingerprint(pname, pdata, plain, seed, outputs),
                                      group=vname, point=point)
    if len(variants) > MAX_POINTS:
        raise ScenarioError(source, "sweep", f"at most {MAX_POINTS} points (variants times the "
                            "grid of the swept values)", len(variants))
    return MonteCarlo(name=name, description=f.description, source=source, base=str(base_path),
                      seed=seed, samples=samples, variants=variants, outputs=tuple(outputs),
                      tolerances=tolerances, sweep=dict(f.sweep or {}),
                      keep=tuple(dict.fromkeys(f.keep)),
                      observed=obs)


def _observed(value: str | None, path: Path, source: str) -> observed_csv.Observed | None:
    """The ``observed`` CSV file (relative to the Monte Carlo file at `path`), read."""
    if value is None:
        return None
    csv_path = path.parent / value
    if not csv_path.is_file():
        raise ScenarioError(source, "observed", f"an existing CSV file of observed transits "
                            f"({csv_path} not found)", value)
    return observed_csv.read(csv_path)
