"""Scenario files: a YAML mapping read into the run's parameters (`cellshape.params.model`).

`load(path, overrides)` turns a file into a frozen `Scenario`;
anything wrong (unknown key, wrong type, value out of range, a cell outside the domain,
overlapping cells, ...) raises one `ScenarioError` whose message names the file, the dotted
key path (``cells[1].shape.a``) and what was expected.

The defaults, units and ranges are the parameters' (`cellshape.params.model`, thesis Table 7.1);
scenario files state only what differs.  Units: um, min, kg; stresses in kg/(um min^2).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import re
import types
import warnings
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Union

import yaml

from . import keypath, shipped
from . import channel as _channel
from .channel import SNB_KEYS, named_with_overrides  # noqa: F401 (re-exported)
from ..support.errors import (ScenarioError, ScenarioWarning,  # noqa: F401 (re-exported)
                              _repr_prefix, _show)
from .limits import (DEFAULT_LIMITS, MEMORY_BASE, MEMORY_PER_ROW,  # noqa: F401 (re-exported)
                     MEMORY_PER_VERTEX, Limits, check_limits, estimate, mesh_vertices)
from .yamlfile import (MAX_FILE_BYTES, MAX_PARSE_SECONDS, MAX_YAML_ALIASES,  # noqa: F401
                       MAX_YAML_DEPTH, _LINE_BREAKS, _Dumper, _bounded, _one_line, _parse,
                       _yaml)
from .yamlfile import read as _read_yaml
from ..params.checks import (LENGTH_MAX, _check, _f, _sub, at_least, between,  # noqa: F401
                             pair_within, poisson, range_text, up_to, within, zero_to)
from ..params.model import (SHAPES, CellDefaults, CellParams, ChannelParams, Circle,  # noqa: F401
                            Contact, Differentiation, Domain, Ellipse, Hypocycloid, Mesh,
                            Motility, PhasesParams, RunParams, Segment, Shape, SignalParams,
                            Source, SubstrateParams, Time, Wound, default)


def _label(key: Any) -> str:
    text = str(key)
    return repr(text) if not text or any(c in text for c in _LINE_BREAKS) else text


@dataclass(frozen=True)
class Scenario(RunParams):
    """A run's parameters (`cellshape.params.model.RunParams`) as a scenario file states them:
    checked at load, changed with `with_` as ``--set`` does, written back with `dump`."""

    def replace(self, **changes) -> "Scenario":
        """A copy with top-level fields replaced, unchecked (internal use: a run's seed or
        name).  To change a scenario, use `with_`, which checks as ``--set`` does."""
        return dataclasses.replace(self, **changes)

    def with_(self, overrides: typing.Sequence[str] = (), /, **changes) -> "Scenario":
        """A new scenario with values changed at key paths, checked exactly as ``--set``.

        `overrides` are ``"key.path=value"`` strings (the value read as YAML);
        `changes` map key paths to Python values: ``s.with_(**{"cells[0].E_c": 3,
        "time.t_end": 5})``.  Raises the one-line `ScenarioError` that ``--set`` gives,
        e.g. for ``time.dt = -0.1``.
        """
        import json

        assignments = list(overrides)
        for key, value in changes.items():
            try:
                text = json.dumps(value, allow_nan=False)
            except (TypeError, ValueError):
                raise ScenarioError(getattr(self, "_source", "<scenario>"), key,
                                    "a number, string, boolean, list or mapping", value) from None
            assignments.append(f"{key}={text}")
        source = getattr(self, "_source", "<scenario>")
        return from_data(self.to_dict(), source, assignments,
                         getattr(self, "_limits", None))

    def to_dict(self) -> dict:
        """Plain data; a source placed with ``at`` is written without its computed x, y
        (so data edited afterwards, e.g. a Monte Carlo's channel change, places it anew)."""
        data = _plain(self)
        for src in data["signal"]["sources"]:
            if src.get("at") is not None:
                del src["x"], src["y"]
        return data

    def dump(self) -> str:
        """The scenario as YAML, every value explicit: `load` of it gives the same object."""
        return yaml.dump(self.to_dict(), Dumper=_Dumper, sort_keys=False)


def explain(scenario: Scenario) -> str:
    """`Scenario.dump` with each key's meaning, unit and range as a YAML comment (``cellshape
    check --explain``: ``[um; 0 < value <= 1e5]``); `load` of the text gives the same
    scenario."""
    lines: list[str] = []

    def scalar(value) -> str:
        return yaml.dump(value, Dumper=_Dumper, default_flow_style=True,
                         width=10_000).strip().removesuffix("...").strip()

    def comment(f) -> str:
        doc, unit = f.metadata.get("doc", ""), f.metadata.get("unit")
        bounds = range_text(f.metadata.get("check"))
        unit = "; ".join(x for x in (unit, bounds) if x)
        text = " ".join(x for x in (doc, f"[{unit}]" if unit else "") if x)
        return f"  # {text}" if text else ""

    def walk(obj, indent: str, first: str | None = None) -> None:
        for n, f in enumerate(dataclasses.fields(obj)):
            pre = first if (first is not None and n == 0) else indent
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                lines.append(f"{pre}{f.name}:" + comment(f))
                walk(value, indent + "  ")
            elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
                lines.append(f"{pre}{f.name}:" + comment(f))
                for item in value:
                    walk(item, indent + "    ", first=indent + "  - ")
            else:
                lines.append(f"{pre}{f.name}: {scalar(_plain(value))}" + comment(f))

    walk(scenario, "")
    return "\n".join(lines) + "\n"


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------------
# Building typed objects from plain YAML data.

def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


@functools.lru_cache(maxsize=None)
def _hints(cls) -> dict:
    """``typing.get_type_hints`` of a schema class, evaluated once per class: the string
    annotations (``from __future__ import annotations``) cost ~1 ms of the ~1.6 ms that
    building a Monte Carlo sample's scenario took (cProfile).  Read only."""
    return typing.get_type_hints(cls)


class _Builder:
    def __init__(self, source: str):
        self.source = source

    def fail(self, key, expected, got=dataclasses.MISSING):
        raise ScenarioError(self.source, key, expected, got)

    def build(self, cls, data, path=""):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            self.fail(path or "(top level)", f"a mapping of {cls.__name__.removesuffix('Params').lower()} keys", data)
        hints = _hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for key in data:
            if not isinstance(key, str) or key not in fields:
                self.fail(_join(path, _label(key)), f"one of the keys {', '.join(fields)} (unknown key)")
        values = {}
        for name, value in data.items():
            f = fields[name]
            key = _join(path, name)
            converted = self.convert(hints[name], value, key, f.default)
            check = f.metadata.get("check")
            if check is not None and converted is not None:
                problem = check(converted)
                if problem:
                    self.fail(key, problem, value)
            values[name] = converted
        return cls(**values)

    def convert(self, hint, value, key, default=None):
        origin = typing.get_origin(hint)
        args = typing.get_args(hint)
        if origin in (Union, types.UnionType):
            if type(None) in args and value is None:
                return None
            options = [a for a in args if a is not type(None)]
            if all(dataclasses.is_dataclass(a) and "kind" in {f.name for f in dataclasses.fields(a)}
                   for a in options):
                return self.tagged(options, value, key, default)
            return self.convert(options[0], value, key)
        if origin is Literal:
            if value not in args:
                self.fail(key, "one of " + ", ".join(repr(a) for a in args), value)
            return value
        if hint is Any:
            return value
        if origin is dict:                  # free keys (Monte Carlo: key path -> value)
            if not isinstance(value, dict):
                self.fail(key, "a mapping", value)
            for k in value:
                if not isinstance(k, str):
                    self.fail(_join(key, _label(k)), "a string key")
            return {k: self.convert(args[1], v, _join(key, k)) for k, v in value.items()}
        if origin is list:
            if not isinstance(value, list):
                self.fail(key, "a list", value)
            return [self.convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value)]
        if origin is tuple:
            if not isinstance(value, (list, tuple)) or len(value) != len(args):
                self.fail(key, f"a list of {len(args)} numbers", value)
            return tuple(self.convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        if dataclasses.is_dataclass(hint):
            if "kind" in {f.name for f in dataclasses.fields(hint)}:
                return self.tagged([hint], value, key, default)
            return self.build(hint, value, key)
        if hint is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.fail(key, "a number", value)
            try:
                number = float(value)
            except OverflowError:
                self.fail(key, "a finite number", value)
            if not math.isfinite(number):
                self.fail(key, "a finite number", value)
            return number
        if hint is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
                    return int(value)
                self.fail(key, "an integer", value)
            return value
        if hint is bool:
            if not isinstance(value, bool):
                self.fail(key, "true or false", value)
            return value
        if hint is str:
            if not isinstance(value, str):
                self.fail(key, "a string", value)
            try:
                value.encode("utf-8")
            except UnicodeEncodeError:                 # a lone surrogate ("\ud83d")
                self.fail(key, "a string of valid Unicode (no lone surrogate "
                          "\\ud800-\\udfff)", value)
            return value
        raise TypeError(f"unsupported schema type {hint!r} at {key}")  # a bug, not bad input

    def tagged(self, options, value, key, default=None):
        """A mapping whose `kind` picks the type; without `kind`, the default's kind."""
        kinds = {typing.get_args(_hints(o)["kind"])[0]: o for o in options}
        if not isinstance(value, dict):
            self.fail(key, "a mapping with kind: " + " | ".join(kinds), value)
        kind = value.get("kind", getattr(default, "kind", None))
        if not isinstance(kind, str) or kind not in kinds:
            self.fail(_join(key, "kind"), "one of " + ", ".join(repr(k) for k in kinds), kind)
        return self.build(kinds[kind], {**value, "kind": kind}, key)


# ---------------------------------------------------------------------------------------
# Whole-scenario checks that no single field can make.

def _check_scenario(s: Scenario, fail, warn) -> None:
    from ..geometry import (polygon as  # local: scenario loading must not pull in the FE stack
                            geometry, shapes)

    W, H = s.domain.width, s.domain.height

    def inside(x, y):
        return 0.0 <= x <= W and 0.0 <= y <= H

    if s.mesh.h > min(W, H) / 2:
        fail("mesh.h", f"an element size <= half the domain's shorter side ({min(W, H) / 2:g})", s.mesh.h)
    if s.mesh.h_coarse is not None and s.mesh.h_coarse < s.mesh.h:
        fail("mesh.h_coarse", f"a size >= mesh.h ({s.mesh.h:g})", s.mesh.h_coarse)
    for axis, band, length in (("x_band", s.mesh.x_band, W), ("y_band", s.mesh.y_band, H)):
        if band is not None and not (0 <= band[0] < band[1] <= length):
            fail(f"mesh.{axis}", f"an increasing pair within [0, {length:g}]", list(band))
    for i, src in enumerate(s.signal.sources):
        if not inside(src.x, src.y):
            fail(f"signal.sources[{i}]", f"a position inside the domain [0, {W:g}] x [0, {H:g}]",
                 [src.x, src.y])
    if s.wound is not None:
        w = s.wound
        if not (inside(w.x - w.width / 2, w.y - w.height / 2) and inside(w.x + w.width / 2, w.y + w.height / 2)):
            fail("wound", f"a rectangle inside the domain [0, {W:g}] x [0, {H:g}]")
    _channel.check_channel(s, fail, inside)
    shaped = [(f"cells[{i}].shape", c.shape) for i, c in enumerate(s.cells)]
    for key, shape in shaped + [("differentiation.target", s.differentiation.target)]:
        if shape.kind == "hypocycloid":
            k = shape.a / shape.b
            if abs(k - round(k)) > 1e-9 * k or round(k) < 3:
                fail(key, f"a hypocycloid with a/b an integer >= 3 (a/b = {k:g})")
    if s.motility.mechanism == "velocity" and math.hypot(*s.motility.direction) == 0:
        fail("motility.direction", "a non-zero vector", list(s.motility.direction))
    stiffness = [("cell_defaults.E_c", s.cell_defaults.E_c)]
    stiffness += [(f"cells[{i}].E_c", c.E_c) for i, c in enumerate(s.cells) if c.E_c is not None]
    for key, E_c in stiffness:
        if E_c * s.time.dt >= 2:
            fail(key, f"E_c * time.dt < 2 for a stable spring update (E_c dt = {E_c * s.time.dt:g})", E_c)
        if E_c * s.time.dt >= 1:
            warn(f"{key}: E_c * time.dt = {E_c * s.time.dt:g} >= 1: the spring update of Eq 7.12 "
                 "overshoots the template each step (decaying oscillation); use a smaller time.dt")

    from shapely.geometry import Polygon, box

    walls, channel_x = _channel.wall_solids(s, Polygon)
    polygons = []
    for i, cell in enumerate(s.cells):
        params = {k: v for k, v in dataclasses.asdict(cell.shape).items() if k != "kind"}
        xhat = shapes.template(cell.shape.kind, s.cell_param(i, "n_nodes"), **params)
        nodes = xhat @ geometry.rotation(cell.angle).T + [cell.centre]
        if not (nodes[:, 0].min() >= 0 and nodes[:, 0].max() <= W
                and nodes[:, 1].min() >= 0 and nodes[:, 1].max() <= H):
            fail(f"cells[{i}].centre", f"a cell wholly inside the domain [0, {W:g}] x [0, {H:g}]",
                 list(cell.centre))
        polygon = Polygon(nodes)
        if not polygon.is_valid:
            fail(f"cells[{i}].shape", "parameters that give a simple (non-self-intersecting) polygon")
        overlaps = [(polygon.intersection(wall).area, name, wall) for name, wall in walls]
        area, name, wall = max(overlaps, key=lambda o: o[0], default=(0.0, None, None))
        if area > 1e-12:                               # named: the wall it overlaps most
            x0, y0, x1, y1 = wall.bounds
            side = f"y >= {y0:g}" if y1 >= H else f"y <= {y1:g}"
            fail(f"cells[{i}].centre", "a cell in the channel's free region or wholly outside "
                 f"the channel (x in [{channel_x[0]:g}, {channel_x[1]:g}] um), not overlapping "
                 f"its walls: cell {i} overlaps {name} (x in [{x0:g}, {x1:g}], {side} um)",
                 list(cell.centre))
        for j, other in enumerate(polygons):
            if polygon.intersects(other):
                fail(f"cells[{i}].centre", f"a cell that does not overlap cells[{j}]", list(cell.centre))
        polygons.append(polygon)


# ---------------------------------------------------------------------------------------
# Reading files and overrides.

def read_unquoted(path: Path, where: str) -> dict:
    """The plain data of a scenario file that the user did not name (a Monte Carlo
    file's ``base:``, a run directory's ``scenario.yaml``), quoting nothing of the file
    until it is recognisably a scenario: a YAML mapping of scenario keys.  A YAML error
    gives its line and column only; a file of anything else is told so without its
    contents.  One ScenarioError naming `where`."""
    try:
        raw = _read_yaml(path)
    except ScenarioError as err:
        if not err.expected.startswith("valid YAML"):
            raise              # unreadable, not a regular file, too big, binary: no content
        mark = re.search(r" at line \d+, column \d+\)$", err.expected)   # the parser's
        raise ScenarioError(where, "", "valid YAML" + (mark.group(0)[:-1] if mark else "")  # words
                            + " (its contents are not quoted)") from None            # quote it
    if not isinstance(raw, dict) or not all(
            isinstance(k, str) and k in Scenario.__dataclass_fields__ for k in raw):
        raise ScenarioError(where, "", "a scenario file: a YAML mapping of scenario keys "
                            "(its contents are not quoted)")
    return raw


def apply_override(data: dict, assignment: str, source: str) -> dict:
    """Apply one ``key.path=value`` (value read as YAML) to plain scenario data, in place.

    The key path grammar is :mod:`cellshape.scenario.keypath`'s (shared with Monte Carlo files).
    """
    origin = f"{source} (--set {_one_line(assignment)})"
    if "=" not in assignment:
        raise ScenarioError(origin, "", "an override of the form key.path=value")
    path, text = assignment.split("=", 1)
    path = path.strip()
    parts = keypath.parse(path, origin)
    try:
        if text.strip():
            _bounded(text, origin)
        value = _yaml(text) if text.strip() else None
    except yaml.YAMLError:
        value = text
    return keypath.assign(data, parts, value, origin)


def from_data(data: Any, source: str = "<scenario>", overrides: typing.Sequence[str] = (),
              limits: Limits | None = None) -> Scenario:
    """Build and check a Scenario from plain data (as read from YAML); `limits` (default
    None: no caps; `cellshape run` passes `DEFAULT_LIMITS`) bounds what the run may need
    (`check_limits`)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(source, "(top level)", "a YAML mapping of scenario keys", data)
    if overrides:
        data = dict(data)
    for assignment in overrides:
        apply_override(data, assignment, source)
    where = source if not overrides else f"{source} (with --set)"
    builder = _Builder(where)
    scenario = builder.build(Scenario, data)
    scenario = _channel.place_sources(scenario, data, builder.fail)

    def warn(message):
        warnings.warn(f"{where}: {message}", ScenarioWarning, stacklevel=4)

    _check_scenario(scenario, builder.fail, warn)
    if limits is not None:
        check_limits(scenario, limits, where)
    object.__setattr__(scenario, "_source", source)     # what `with_` names in its errors
    object.__setattr__(scenario, "_limits", limits)
    return scenario


def load(path: str | Path, overrides: typing.Sequence[str] = (),
         limits: Limits | None = None) -> Scenario:
    """Read, check and freeze the scenario in `path`, after applying `overrides`.

    `path` may also be the name of a shipped scenario (``migration``; see
    :mod:`cellshape.scenario.shipped`) when no such file exists.
    """
    path = shipped.resolve(path)
    return from_data(_read_yaml(path), str(path), overrides, limits)


def is_montecarlo_file(path: str | Path) -> bool:
    """True for a YAML mapping (a file, or a shipped file by name) with the Monte Carlo keys
    ``base`` and ``parameters``, ``variants`` or ``samples``: what `cellshape check` and
    `cellshape run` tell apart from a scenario."""
    try:
        data = _read_yaml(shipped.resolve(path))
    except ScenarioError:
        return False                  # the scenario loader reports it with the key
    return isinstance(data, dict) and "base" in data and (
        "parameters" in data or "variants" in data or "samples" in data)


def loads(text: str, source: str = "<string>", overrides: typing.Sequence[str] = (),
          limits: Limits | None = None) -> Scenario:
    """As `load`, from YAML text."""
    return from_data(_parse(text, source), source, overrides, limits)
