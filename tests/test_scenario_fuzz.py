"""Property-based input suite of the scenario loader (issue 8, "Reliability").

Every valid scenario document loads (and `Scenario.dump()` of it reloads equal); every
invalid one gives one `ScenarioError` whose one-line message is
``SOURCE: key.path: expected WHAT[, got VALUE]`` and, through the CLI, exit code 2.

How the documents are made:

- Valid documents come from the schema itself: `dataclasses.fields`, `typing.get_type_hints`
  and the range each field's ``metadata["check"]`` states (read from the check's own
  description, "a number > 0", "an integer in [3, 2000]", ...).  Fields that constrain
  each other (domain, mesh size and bands, sources, wound, channel, velocity direction,
  E_c dt < 2, cells) have explicit strategies: the cells sit in the slots of a coarse
  lattice, each inside a circle of 0.45 pitch around its slot centre, so they never
  overlap and never leave the domain; the other geometry uses dyadic fractions of the
  domain so that the containment checks are exact.
- Invalid documents are a valid one with ONE site mutated (wrong type, out of range,
  NaN/inf, huge, unknown or unicode key, wrong list length, bad shape kind, or a
  cross-field violation); the oracle below states the exact key path and expectation.

Valid scenarios with 1 <= E_c dt < 2 load with a one-line ScenarioWarning naming the key;
the valid-document and CLI tests check those warnings, the other tests ignore them.

The loader bugs this suite found (17, all fixed) have regression tests at the end.  The
strategies were written to stay clear of them while they were open: valid strings never look like
floats (`_PLAIN_ONLY_FLOAT`), unknown keys hold no line break (`_LINE_BREAKS`) and are not
empty at the top level, hypocycloids have integer a/b, bad shape kinds are hashable, and
no generated YAML nests deeply, holds > 4300-digit integers, dates or explicit tags.

Runtime: 1060 scenario documents / --set lists and 150 junk files, ~30-45 s on 2 cores.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import io
import math
import os
import re
import resource
import subprocess
import sys
import threading
import time
import types
import typing
import warnings
from pathlib import Path
from typing import Any, Literal, Union

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cellshape.scenario import schema as sc
from cellshape.cli import main
from cellshape.cli.program import EXIT_BAD_INPUT
from cellshape.support.errors import escape

# Examples per property test: 1060 scenario documents and --set lists, and 150 junk files, per run.
N_VALID, N_LOCAL, N_CROSS, N_OVERRIDE, N_CLI, N_JUNK = 250, 350, 150, 250, 60, 150


def fuzz(n):
    """n derandomized examples (the same ones on every run: CI-reproducible), no deadline."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


MISSING = dataclasses.MISSING
# E_c dt in [1, 2) is valid but warns; the valid-document and CLI tests check those warnings.
pytestmark = pytest.mark.filterwarnings("ignore::cellshape.scenario.schema.ScenarioWarning")

# ---------------------------------------------------------------------------------------
# The schema, read from the dataclasses.

_HINTS: dict = {}


def hints(cls) -> dict:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def field_of(cls, name) -> dataclasses.Field:
    return {f.name: f for f in dataclasses.fields(cls)}[name]


def strip_optional(hint):
    """(inner hint, optional?) of ``X | None``; a tagged union of shapes stays whole."""
    if typing.get_origin(hint) in (Union, types.UnionType):
        args = typing.get_args(hint)
        inner = tuple(a for a in args if a is not type(None))
        optional = len(inner) < len(args)
        if len(inner) == 1:
            return inner[0], optional
        return Union[inner], optional
    return hint, False


def shape_classes(hint) -> list | None:
    """The classes of a tagged union (dataclasses with a `kind` field), else None."""
    hint, _ = strip_optional(hint)
    options = typing.get_args(hint) if typing.get_origin(hint) in (Union, types.UnionType) else ()
    if options and all(dataclasses.is_dataclass(o) and "kind" in names(o) for o in options):
        return list(options)
    return None


def kind_of(cls) -> str:
    return typing.get_args(hints(cls)["kind"])[0]


SHAPE_CLASSES = shape_classes(sc.Shape)
SHAPE_KINDS = [kind_of(c) for c in SHAPE_CLASSES]


def check_range(check):
    """(low, high, low_open, high_open, integer?) from a check's description, or None.

    The description is what the check returns for a value that fails it (NaN fails every
    comparison): "a number > 0", "an integer in [3, 2000]", "a Poisson ratio in (-1, 0.5)".
    """
    if check is None:
        return None
    text = check(float("nan"))
    integer = text.startswith("an integer")
    m = re.search(r"(>=|>) (\S+)$", text)
    if m:
        return float(m.group(2)), math.inf, m.group(1) == ">", False, integer
    m = re.search(r"in ([\[(])(\S+), (\S+)([\])])$", text)
    if m:
        return float(m.group(2)), float(m.group(3)), m.group(1) == "(", m.group(4) == ")", integer
    raise AssertionError(f"cannot read the range of the check {text!r}; teach check_range")


# ---------------------------------------------------------------------------------------
# Strategies for valid values.

# Strings `yaml.safe_dump` writes unquoted although the loader reads them as floats
# (test_dump_quotes_strings_that_look_like_floats): kept out of the valid strings.
_PLAIN_ONLY_FLOAT = re.compile(r"^[-+]?[0-9][0-9_]*(\.[0-9_]*)?[eE][-+]?[0-9]+$")
_LINE_BREAKS = "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"

texts = st.text(max_size=16).filter(lambda s: not _PLAIN_ONLY_FLOAT.match(s.strip()))


def floats_in(low, high, low_open=False, high_open=False, integer=False):
    """Finite numbers in the range: ordinary ones, the edges, extremes, and integers."""
    if integer:
        top = 10**30 if high == math.inf else int(high)
        bottom = int(math.floor(low)) + (1 if low_open and low == math.floor(low) else 0)
        return st.one_of(st.integers(bottom, min(top, bottom + 100)), st.integers(bottom, top))
    parts = []
    hi_cap = min(high, 1e6)
    if hi_cap > low:
        parts.append(st.floats(low, hi_cap, exclude_min=low_open, exclude_max=high_open and hi_cap == high))
    edges = [low + (5e-324 if low_open else 0.0), 1e300, 5e-324, 1.7e308, 1.0, 0.5, -0.0, -0.99, 1e-12]
    edges += [high] if not high_open and high < math.inf else []
    ok = [e for e in edges if (low < e if low_open else low <= e) and (e < high if high_open else e <= high)]
    parts.append(st.sampled_from(ok))
    lo_i = math.ceil(low) + (1 if low_open and low == math.ceil(low) else 0)
    hi_i = 10**6 if high == math.inf else min(
        math.floor(high) - (1 if high_open and high == math.floor(high) else 0), 10**6)
    if lo_i <= hi_i:
        parts.append(st.integers(lo_i, hi_i))  # YAML integers in float fields
    return st.one_of(parts)


def valid_value(hint, check=None):
    """A strategy of valid plain (YAML-like) values of a field that constrains nothing else."""
    inner, optional = strip_optional(hint)
    shapes = shape_classes(inner)
    if shapes:
        base = shape_docs(20.0)
    elif inner is bool:
        base = st.booleans()
    elif inner is str:
        base = texts
    elif inner in (int, float):
        r = check_range(check)
        if r is None:
            base = floats_in(-1e300, 1e300) if inner is float else st.integers(-10**30, 10**30)
        else:
            low, high, lo_open, hi_open, integer = r
            base = floats_in(low, high, lo_open, hi_open, integer or inner is int)
    elif typing.get_origin(inner) is Literal:
        base = st.sampled_from(typing.get_args(inner))
    elif typing.get_origin(inner) is tuple:
        base = st.tuples(*[valid_value(a) for a in typing.get_args(inner)]).map(list)
    elif dataclasses.is_dataclass(inner):
        base = section(inner)
    elif typing.get_origin(inner) is list:
        base = st.lists(valid_value(typing.get_args(inner)[0]), max_size=3)
    else:
        raise AssertionError(f"no strategy for {hint!r}; teach valid_value")
    return st.one_of(st.none(), base) if optional else base


@functools.lru_cache(maxsize=None)
def section(cls, skip=frozenset()):
    """A mapping of some of cls's keys (each valid on its own), leaving out `skip`."""
    return st.fixed_dictionaries({}, optional={
        f.name: valid_value(hints(cls)[f.name], f.metadata.get("check"))
        for f in dataclasses.fields(cls) if f.name not in skip})


def _unit_shape(cls):
    """(kind, lengths in units of the lattice pitch, hypocycloid ratio) of one shape class."""
    kind = kind_of(cls)
    length = st.floats(0.05, 0.4)
    if kind == "circle":
        return st.tuples(st.just(kind), st.fixed_dictionaries({"R": length}), st.none())
    if kind == "ellipse":
        return st.tuples(st.just(kind), st.fixed_dictionaries({"a": length, "b": length}), st.none())
    if kind == "hypocycloid":  # a/b an integer >= 3: a closed simple star within radius a
        return st.tuples(st.just(kind), st.fixed_dictionaries({"a": st.floats(0.1, 0.4)}), st.integers(3, 8))
    raise AssertionError(f"new shape kind {kind!r}; teach _unit_shape")


UNIT_SHAPES = st.one_of([_unit_shape(c) for c in SHAPE_CLASSES])


def scaled_shape(draw, pitch, default_kind=None):
    """A shape mapping whose outline lies within 0.4 pitch of its centre."""
    kind, lengths, ratio = draw(UNIT_SHAPES)
    doc = {k: v * pitch for k, v in lengths.items()}
    if ratio is not None:
        doc["b"] = doc["a"] / ratio
    if kind != default_kind or draw(st.booleans()):
        doc = {"kind": kind, **doc}
    return doc


@st.composite
def shape_docs(draw, pitch):
    return scaled_shape(draw, pitch)


# The lattice: domain sides are small dyadic numbers, so fractions k/2^n of them are exact.
PITCHES = [10.0, 12.5, 16.0, 20.0, 25.0, 40.0]
EXTRAS = [0.0, 0.5, 3.0, 10.25]
CHANNEL_FIELDS = frozenset({"x_start", "y_axis", "lc_width", "snb_width", "snb_length",
                            "lc_length_before", "lc_length_after", "segments", "repeat"})
COUPLED = {  # fields the checks of the whole scenario tie to others: drawn in `documents`
    sc.Scenario: frozenset({"time", "domain", "mesh", "signal", "motility", "cell_defaults", "cells",
                            "channel", "wound"}),
    sc.Time: frozenset({"dt"}), sc.Mesh: frozenset({"h", "h_coarse", "x_band", "y_band"}),
    sc.SignalParams: frozenset({"sources"}), sc.Source: frozenset({"x", "y", "at", "dx", "dy"}),
    sc.Motility: frozenset({"mechanism", "direction"}), sc.CellDefaults: frozenset({"E_c", "n_nodes"}),
    sc.CellParams: frozenset({"centre", "shape", "angle", "E_c", "n_nodes"}), sc.ChannelParams: CHANNEL_FIELDS,
}
unit = st.floats(0.0, 1.0)
maybe = st.booleans()


def frac(n):
    return st.integers(0, n).map(lambda k: k / n)


@st.composite
def documents(draw):
    """A valid scenario document (plain data, as read from YAML)."""
    pitch = draw(st.sampled_from(PITCHES))
    nx, ny = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    W = nx * pitch + draw(st.sampled_from(EXTRAS))
    H = ny * pitch + draw(st.sampled_from(EXTRAS))
    dt = draw(st.one_of(st.none(), st.floats(1e-4, 1.0)))
    dt_eff = 0.1 if dt is None else dt

    def stiff():  # E_c dt < 2
        return draw(st.floats(5e-4, 0.95)) * 2 / dt_eff

    doc = draw(section(sc.Scenario, COUPLED[sc.Scenario]))
    time_ = draw(section(sc.Time, COUPLED[sc.Time]))
    if dt is not None:
        time_["dt"] = dt
    if time_ or draw(maybe):
        doc["time"] = time_
    doc["domain"] = {"width": W, "height": H}
    if draw(maybe):  # the same scenario, stated in another order
        doc = {"domain": doc.pop("domain"), **doc}

    mesh = draw(section(sc.Mesh, COUPLED[sc.Mesh]))
    h_eff = 2.0
    if draw(maybe):
        mesh["h"] = h_eff = min(W, H) / 2 * draw(st.floats(1e-3, 1.0))
    if draw(maybe):
        mesh["h_coarse"] = draw(st.one_of(st.none(), st.floats(1.0, 10.0).map(lambda f: h_eff * f)))
    for axis, length in (("x_band", W), ("y_band", H)):
        if draw(maybe):
            k0, k1 = sorted(draw(st.lists(st.integers(0, 16), min_size=2, max_size=2, unique=True)))
            mesh[axis] = draw(st.sampled_from([None, [length * k0 / 16, length * k1 / 16]]))
    if mesh or draw(maybe):
        doc["mesh"] = mesh

    signal = draw(section(sc.SignalParams, COUPLED[sc.SignalParams]))
    sources = []
    for _ in range(draw(st.integers(0, 3))):
        source = draw(section(sc.Source, COUPLED[sc.Source]))
        source.update(x=draw(unit) * W, y=draw(unit) * H)
        sources.append(source)
    if sources or draw(maybe):
        signal["sources"] = sources
    doc["signal"] = signal

    motility = draw(section(sc.Motility, COUPLED[sc.Motility]))
    mechanism = draw(st.one_of(st.none(), st.sampled_from(typing.get_args(hints(sc.Motility)["mechanism"]))))
    if mechanism is not None:
        motility["mechanism"] = mechanism
    if draw(maybe):
        direction = draw(st.one_of(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), st.just((0.0, 0.0))))
        if mechanism == "velocity" and math.hypot(*direction) == 0:
            direction = (0.0, 1e-300)
        motility["direction"] = list(direction)
    doc["motility"] = motility

    defaults = draw(section(sc.CellDefaults, COUPLED[sc.CellDefaults]))
    if dt_eff * 5.0 >= 1.9 or draw(maybe):  # 5.0: the default E_c
        defaults["E_c"] = stiff()
    defaults["n_nodes"] = draw(st.one_of(st.integers(3, 60), st.integers(3, 2000)))
    doc["cell_defaults"] = defaults

    slots = draw(st.lists(st.tuples(st.integers(0, nx - 1), st.integers(0, ny - 1)),
                          unique=True, max_size=min(6, nx * ny)))
    default_kind = field_of(sc.CellParams, "shape").default.kind
    cells = []
    for i, j in slots:
        cell = draw(section(sc.CellParams, COUPLED[sc.CellParams]))
        jitter = st.floats(-0.05, 0.05)
        cell["centre"] = [(i + 0.5 + draw(jitter)) * pitch, (j + 0.5 + draw(jitter)) * pitch]
        if not (5.0 <= 0.4 * pitch and draw(st.integers(0, 3)) == 0):  # else: the default circle, R = 5
            cell["shape"] = scaled_shape(draw, pitch, default_kind)
        if draw(maybe):
            cell["angle"] = draw(st.floats(-1e3, 1e3))
        if draw(maybe):
            cell["E_c"] = stiff() if draw(maybe) else None
        if draw(maybe):
            cell["n_nodes"] = draw(st.one_of(st.none(), st.integers(3, 200)))
        cells.append(cell)
    if cells or draw(maybe):
        doc["cells"] = cells

    if draw(st.integers(0, 2)) == 0:
        lc = H * draw(st.integers(1, 16)) / 32
        snb = lc * draw(st.integers(1, 16)) / 16
        x_start = W * draw(st.integers(0, 8)) / 16
        rest = W - x_start
        k = sorted(draw(st.lists(st.integers(1, 62), min_size=2, max_size=2, unique=True)))
        channel = draw(section(sc.ChannelParams, COUPLED[sc.ChannelParams]))
        channel.update(x_start=x_start, y_axis=lc / 2 + (H - lc) * draw(frac(16)),
                       lc_width=lc, snb_width=snb, lc_length_before=rest * k[0] / 64,
                       snb_length=rest * (k[1] - k[0]) / 64, lc_length_after=rest * (64 - k[1]) / 64)
        doc["channel"] = channel
        x_end, r = W, 0.4 * pitch               # every outline lies within 0.4 pitch
        # a chemotactic source short of the exit is refused with stop_at_exit; whether the
        # source is chemotactic (signal.enabled, motility.mechanism, k) a --set may change
        if any(src["x"] < W for src in doc["signal"].get("sources", [])):
            channel["stop_at_exit"] = False

        def clear_of_the_walls(cell):           # outside the channel, or in its narrowest lumen
            cx, cy = cell["centre"]
            return cx + r < x_start or cx - r > x_end or abs(cy - channel["y_axis"]) + r < snb / 2
        if "cells" in doc:
            doc["cells"] = [c for c in doc["cells"] if clear_of_the_walls(c)]
    elif draw(maybe):
        doc["channel"] = None
    if draw(st.integers(0, 2)) == 0:
        w, hh = W * draw(st.integers(1, 16)) / 16, H * draw(st.integers(1, 16)) / 16
        doc["wound"] = {"x": w / 2 + (W - w) * draw(frac(16)), "y": hh / 2 + (H - hh) * draw(frac(16)),
                        "width": w, "height": hh}
    elif draw(maybe):
        doc["wound"] = None
    return doc


# ---------------------------------------------------------------------------------------
# Walking a document alongside the schema.

@dataclasses.dataclass
class Site:
    parts: list            # path in the document: ["cells", 0, "shape", "a"]
    path: str              # the key path the loader reports: "cells[0].shape.a"
    hint: Any              # schema type at the site (with `| None`)
    check: Any = None      # the field's range check
    cls: Any = None        # for mappings: the dataclass read there
    value: Any = None
    in_tuple: bool = False  # an element of a tuple (compared with its tuple)


def join(path, key):
    return f"{path}[{key}]" if isinstance(key, int) else (f"{path}.{key}" if path else str(key))


def walk(node, cls, parts=(), path=""):
    """Every site of a valid document: its mappings and every present value."""
    yield Site(list(parts), path, cls, cls=cls, value=node)
    for name, value in node.items():
        f = field_of(cls, name)
        yield from walk_value(value, hints(cls)[name], f.metadata.get("check"),
                              [*parts, name], join(path, name), f.default, cls)


def walk_value(value, hint, check, parts, path, default=MISSING, owner=None, in_tuple=False):
    inner, _ = strip_optional(hint)
    if owner in SHAPE_CLASSES and parts[-1] == "kind":
        return  # `kind` picks the class: mutated through its shape (see mutate_value)
    yield Site(parts, path, hint, check, value=value, in_tuple=in_tuple)
    if value is None:
        return
    shapes = shape_classes(inner)
    if shapes:
        kind = value.get("kind", getattr(default, "kind", None))
        yield from walk(value, dict(zip(SHAPE_KINDS, SHAPE_CLASSES))[kind], parts, path)
    elif dataclasses.is_dataclass(inner):
        yield from walk(value, inner, parts, path)
    elif typing.get_origin(inner) is list:
        (item,) = typing.get_args(inner)
        for i, v in enumerate(value):
            yield from walk_value(v, item, None, [*parts, i], join(path, i))
    elif typing.get_origin(inner) is tuple:
        for i, (a, v) in enumerate(zip(typing.get_args(inner), value)):
            yield from walk_value(v, a, None, [*parts, i], join(path, i), in_tuple=True)


def get(node, parts):
    for p in parts:
        node = node[p]
    return node


def put(doc, parts, value):
    doc = copy.deepcopy(doc)
    if not parts:
        return value
    get(doc, parts[:-1])[parts[-1]] = value
    return doc


# ---------------------------------------------------------------------------------------
# The oracle: the one message an invalid document must give.

def shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def message(source, key, expected, got=MISSING) -> str:
    """The one line of a ScenarioError, control characters escaped as on the terminal."""
    text = f"{source}: {key}: expected {expected}" if key else f"{source}: expected {expected}"
    return escape(text if got is MISSING else f"{text}, got {shown(got)}")


NAN, INF = float("nan"), float("inf")
WRONG_NUMBER = ["abc", "1.0", "nan", "", True, False, [1.0], {"x": 1.0}]
NON_FINITE = [NAN, INF, -INF, 10**400, -10**400]
WRONG_INT = ["3", True, False, 2.5, -0.5, 1e20, NAN, INF, [3], {"n": 3}]
WRONG_BOOL = [1, 0, 1.0, "true", "yes", "", [True], {"a": True}]
WRONG_STR = [1, 1.5, True, NAN, [], ["a"], {"a": "b"}]
WRONG_MAPPING = [5, 0, 0.5, "x", "", True, False, [], [1]]
WRONG_LIST = [5, "x", True, {"a": 1}]
BAD_KINDS = ["square", "", "Circle", " circle", 3, 1.5, True, None]
KEYS_ODD = ["Dü", "κ_s", "名前", "🦠", "ＤＴ", "\u200b", " ", "seed ", "Seed", "<<", "null",
            "true", "~", "1", "-", "é" * 40, "\t", "a.b", "a=b", "[0]", 0, 7, -1, None, True, 1.5]
unknown_keys = st.one_of(
    st.sampled_from(KEYS_ODD),
    st.text(min_size=1, max_size=12).filter(lambda k: not any(c in _LINE_BREAKS for c in k)))


def wrong_types(site, inner, optional):
    """[(bad value, expectation)] of the wrong type for the site's hint."""
    none = [] if optional else [None]
    if inner is float:
        return [(v, "a number") for v in WRONG_NUMBER + none] + [(v, "a finite number") for v in NON_FINITE]
    if inner is int:
        return [(v, "an integer") for v in WRONG_INT + none]
    if inner is bool:
        return [(v, "true or false") for v in WRONG_BOOL + none]
    if inner is str:
        return [(v, "a string") for v in WRONG_STR + none]
    if typing.get_origin(inner) is Literal:
        args = typing.get_args(inner)
        text = "one of " + ", ".join(repr(a) for a in args)
        return [(v, text) for v in ["", "x", args[0].upper() + "_", f" {args[0]}", 1, True, [args[0]]] + none]
    if typing.get_origin(inner) is tuple:
        n = len(typing.get_args(inner))
        text = f"a list of {n} numbers"
        return [(v, text) for v in [[], [1.0] * (n - 1), [1.0] * (n + 1), 5, "ab", {"x": 1}] + none]
    if typing.get_origin(inner) is list:
        return [(v, "a list") for v in WRONG_LIST + [None]]
    return []


MODES = ["unknown key", "type", "range", "non-finite", "tuple", "shape", "mapping", "list"]


def category(site) -> list[str]:
    """The kinds of mutation a site admits."""
    if site.cls is not None:
        return ["unknown key"]
    inner, _ = strip_optional(site.hint)
    if shape_classes(inner):
        return ["shape"]
    if dataclasses.is_dataclass(inner):
        return ["mapping"]
    if typing.get_origin(inner) is list:
        return ["list"]
    if typing.get_origin(inner) is tuple:
        return ["tuple"]
    out = ["type"]
    out += ["non-finite"] if inner is float else []
    out += ["range"] if inner in (int, float) and site.check is not None else []
    return out


def mutate_value(site, draw, mode=None):
    """(mutated value, key path, expectation, got) for a value site and mutation kind."""
    inner, optional = strip_optional(site.hint)
    mode = mode or draw(st.sampled_from(category(site)))
    if mode == "shape":
        kinds = [kind_of(c) for c in shape_classes(inner)]
        if draw(st.booleans()):
            bad = draw(st.sampled_from(WRONG_MAPPING))
            return bad, site.path, "a mapping with kind: " + " | ".join(kinds), bad
        bad = draw(st.sampled_from(BAD_KINDS))
        return ({**site.value, "kind": bad}, join(site.path, "kind"),
                "one of " + ", ".join(repr(k) for k in kinds), bad)
    if mode == "mapping":
        bad = draw(st.sampled_from(WRONG_MAPPING))
        return bad, site.path, f"a mapping of {inner.__name__.removesuffix('Params').lower()} keys", bad
    if mode == "list" and site.value and draw(st.booleans()):
        (item,) = typing.get_args(inner)
        i = draw(st.integers(0, len(site.value) - 1))
        bad = draw(st.sampled_from([5, "x", True, 1.5, [1]]))
        value = list(site.value)
        value[i] = bad
        return value, join(site.path, i), f"a mapping of {item.__name__.removesuffix('Params').lower()} keys", bad
    if mode == "range":
        low, high, lo_open, hi_open, _ = check_range(site.check)
        outside = [low - 1, low - 1e-9 * max(1, abs(low)), -1e300, -10**30]
        outside += [low] if lo_open else []
        outside += [high + 1, high * 10 + 1, 1e300, 10**30] if high < math.inf else []
        outside += [high] if hi_open else []
        if inner is int:
            outside = [int(v) for v in outside if float(v).is_integer()]
        bad = draw(st.sampled_from(outside))
        assert site.check(float(bad) if inner is float else bad) is not None
        return bad, site.path, site.check(bad), bad
    if mode == "non-finite":
        bad = draw(st.sampled_from(NON_FINITE))
        return bad, site.path, "a finite number", bad
    bad, text = draw(st.sampled_from([o for o in wrong_types(site, inner, optional)
                                      if o[0] not in NON_FINITE or o[1] != "a finite number"]))
    return bad, site.path, text, bad


@st.composite
def local_mutations(draw):
    """(valid doc, mutated doc, key path, expectation, got): one site made invalid.

    Half the time the site is drawn first, half the time the kind of mutation (unknown key,
    wrong type, out of range, NaN/inf/huge, tuple length, shape, section, list), so that
    every kind is tried often however many sites of each kind a document has.
    """
    doc = draw(documents())
    every = list(walk(doc, sc.Scenario))
    pick = draw(st.randoms(use_true_random=True))  # uniform (seeded by hypothesis: reproducible)
    if pick.random() < 0.5:  # any site, then a kind of mutation it admits
        site = pick.choice(every)
        mode = pick.choice(category(site))
    else:  # a kind of mutation, then a site that admits it
        mode = pick.choice(sorted({m for s in every for m in category(s)}, key=MODES.index))
        site = pick.choice([s for s in every if mode in category(s)])
    if mode == "unknown key":
        key = draw(unknown_keys.filter(lambda k, c=site.cls: str(k) not in names(c)))
        if site.parts == [] and key == "":
            key = "x"  # at the top an empty key would leave no key path (see the report)
        mutated = put(doc, site.parts, {**site.value, key: draw(st.sampled_from([1, "x", None, [1]]))})
        expectation = f"one of the keys {', '.join(names(site.cls))} (unknown key)"
        return doc, mutated, join(site.path, str(key)), expectation, MISSING
    bad, path, expectation, got = mutate_value(site, draw, mode)
    return doc, put(doc, site.parts, bad), path, expectation, got


class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """libyaml's emitter when present (the test's side only), quoting the strings that the
    scenario loader reads as numbers (YAML 1.2 floats such as ``0E0``, ``1e5``): a generated
    key '0E0' is a string, written unquoted it would be read back as the number 0.0."""


_Dumper.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+)$"""),
    list("-+0123456789"))


def dump(doc, **options) -> str:
    """YAML text of a document (see `_Dumper`)."""
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, allow_unicode=True, **options)


def expect_error(fn, source, path, expectation, got):
    with pytest.raises(sc.ScenarioError) as info:
        fn()
    text = str(info.value)
    assert text == message(source, path, expectation, got)
    assert len(text.splitlines()) == 1
    assert info.value.key == path
    return text


# ---------------------------------------------------------------------------------------
# Valid documents load, say what they said, and survive dump -> load.

def expected_leaf(value, hint):
    inner, _ = strip_optional(hint)
    if value is None:
        return None
    if inner is float:
        return float(value)
    if inner is int:
        return int(value)
    if typing.get_origin(inner) is tuple:
        return tuple(float(v) for v in value)
    return value


def attr(obj, parts):
    for p in parts:
        obj = obj[p] if isinstance(p, int) else getattr(obj, p)
    return obj


def assert_says_what_the_document_says(scenario, doc):
    for site in walk(doc, sc.Scenario):
        inner, _ = strip_optional(site.hint)
        if site.cls is not None or site.in_tuple or dataclasses.is_dataclass(inner) \
                or shape_classes(inner) or typing.get_origin(inner) is list:
            continue
        got = attr(scenario, site.parts)
        want = expected_leaf(site.value, site.hint)
        assert got == want and type(got) is type(want), (site.path, got, want)


@fuzz(N_VALID)
@given(doc=documents(), flow=st.booleans())
def test_every_valid_document_loads_and_round_trips(doc, flow):
    original = copy.deepcopy(doc)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s = sc.from_data(doc, "<doc>")
    assert doc == original  # from_data does not change its input
    assert all(issubclass(w.category, sc.ScenarioWarning) for w in caught)
    warned = [str(w.message) for w in caught]
    assert all(len(w.splitlines()) == 1 and w.startswith("<doc>: ") for w in warned), warned
    stiffness = [("cell_defaults.E_c", s.cell_defaults.E_c)]
    stiffness += [(f"cells[{i}].E_c", c.E_c) for i, c in enumerate(s.cells) if c.E_c is not None]
    for key, E_c in stiffness:  # valid (E_c dt < 2) but oscillating: one warning naming the key
        assert any(w.startswith(f"<doc>: {key}: ") for w in warned) == (E_c * s.time.dt >= 1)
    assert_says_what_the_document_says(s, doc)
    text = dump(doc, default_flow_style=flow)
    assert sc.loads(text, "<yaml>") == s
    dumped = s.dump()
    again = sc.loads(dumped, "<dump>")
    assert again == s
    assert again.dump() == dumped


# ---------------------------------------------------------------------------------------
# One bad site: the error names exactly that key path and what was expected.

@fuzz(N_LOCAL)
@given(case=local_mutations())
def test_one_bad_value_or_key_gives_its_key_path(case):
    doc, bad, path, expectation, got = case
    expect_error(lambda: sc.from_data(copy.deepcopy(bad), "<doc>"), "<doc>", path, expectation, got)
    text = dump(bad)
    expect_error(lambda: sc.loads(text, "f.yaml"), "f.yaml", path, expectation, got)


def cross_violations(doc, s: sc.Scenario):
    """[(mutated doc, key path, start of the expectation)] breaking one whole-scenario rule."""
    W, H = s.domain.width, s.domain.height
    out = []
    if s.cells:
        i = len(s.cells) - 1
        x, y = s.cells[i].centre
        for centre in ([W + 50.0, y], [x, -50.0], [-1e300, y], [x, 1e300]):
            out.append((put(doc, ["cells", i, "centre"], centre), f"cells[{i}].centre",
                        "a cell wholly inside the domain"))
    if len(s.cells) >= 2:
        j = len(s.cells) - 1
        out.append((put(doc, ["cells", j, "centre"], list(s.cells[0].centre)), f"cells[{j}].centre",
                    "a cell that does not overlap cells[0]"))
    mesh = dict(doc.get("mesh") or {})
    out.append((put(doc, ["mesh"], {**mesh, "h": min(W, H) / 2 * 1.5, "h_coarse": None}), "mesh.h",
                "an element size <= half the domain's shorter side"))
    out.append((put(doc, ["mesh"], {**mesh, "h_coarse": s.mesh.h / 2}), "mesh.h_coarse", "a size >= mesh.h"))
    out.append((put(doc, ["mesh"], {**mesh, "x_band": [W / 2, W / 4]}), "mesh.x_band", "an increasing pair"))
    out.append((put(doc, ["mesh"], {**mesh, "y_band": [0.0, H * 2]}), "mesh.y_band", "an increasing pair"))
    signal = dict(doc["signal"])
    outside = {"x": W * 1.5, "y": 0.0}
    out.append((put(doc, ["signal"], {**signal, "sources": [*signal.get("sources", []), outside]}),
                f"signal.sources[{len(s.signal.sources)}]", "a position inside the domain"))
    out.append((put(doc, ["wound"], {"x": W, "y": H / 2, "width": W / 4, "height": H / 4}), "wound",
                "a rectangle inside the domain"))
    out.append((put(doc, ["channel"], {"y_axis": H / 2, "x_start": 0.0, "lc_width": H / 4, "snb_width": H / 8,
                                       "lc_length_before": W, "snb_length": 1.0, "lc_length_after": 1.0}),
                "channel", "a channel inside the domain"))
    out.append((put(doc, ["channel"], {"y_axis": H / 2, "x_start": 0.0, "lc_width": H / 8,
                                       "snb_width": H / 4, "lc_length_before": W / 4,
                                       "snb_length": W / 4, "lc_length_after": W / 4}),
                "channel.snb_width", "a width <= channel.lc_width"))
    out.append((put(doc, ["motility"], {**doc["motility"], "mechanism": "velocity", "direction": [0, 0.0]}),
                "motility.direction", "a non-zero vector"))
    E_c = s.cell_defaults.E_c
    out.append((put(doc, ["time"], {**doc.get("time", {}), "dt": 2.0 / E_c * 1.5}), "cell_defaults.E_c",
                "E_c * time.dt < 2 for a stable spring update"))
    if s.cells:
        out.append((put(doc, ["cells", 0, "E_c"], 2.5 / s.time.dt), "cells[0].E_c",
                    "E_c * time.dt < 2 for a stable spring update"))
    return out


@fuzz(N_CROSS)
@given(doc=documents(), pick=st.randoms(use_true_random=True))
def test_one_broken_whole_scenario_rule_gives_its_key_path(doc, pick):
    bad, path, start = pick.choice(cross_violations(doc, sc.from_data(copy.deepcopy(doc))))
    with pytest.raises(sc.ScenarioError) as info:
        sc.from_data(bad, "<doc>")
    text = str(info.value)
    assert info.value.key == path
    assert text.startswith(f"<doc>: {path}: expected {start}"), text
    assert len(text.splitlines()) == 1


# ---------------------------------------------------------------------------------------
# --set overrides.

def flow(value) -> str:
    """A value as one line of YAML flow text, as a user would type it after `key=`.

    (yaml.safe_dump folds long or multi-line strings over several lines even in flow
    style; this writes every string double-quoted with escapes instead.)
    """
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        return {INF: ".inf", -INF: "-.inf"}.get(value, repr(value))
    if isinstance(value, str):
        out = []
        for ch in value:
            if ch in '"\\':
                out.append("\\" + ch)
            elif " " <= ch <= "~":
                out.append(ch)
            else:
                out.append(f"\\u{ord(ch):04x}" if ord(ch) < 0x10000 else f"\\U{ord(ch):08x}")
        return '"' + "".join(out) + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(flow(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{flow(k)}: {flow(v)}" for k, v in value.items()) + "}"
    raise AssertionError(f"flow() of {value!r}")


def path_text(parts, dotted_indices=False) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out = f"{out}.{p}" if dotted_indices else f"{out}[{p}]"
        else:
            out = f"{out}.{p}" if out else p
    return out


def free_leaves(doc):
    """Value sites whose every valid value keeps the scenario valid (no coupling)."""
    coupled = {"dt", "width", "height", "h", "h_coarse", "x_band", "y_band", "sources", "x", "y",
               "mechanism", "direction", "E_c", "centre", "shape", "angle", "n_nodes", "kind",
               "x_start", "y_axis", "lc_width", "snb_width", "snb_length", "lc_length_before",
               "lc_length_after", "target"}
    for site in walk(doc, sc.Scenario):
        inner, _ = strip_optional(site.hint)
        if site.cls is None and site.parts and isinstance(site.parts[-1], str) \
                and not {"shape", "target"} & set(site.parts) \
                and site.parts[-1] not in coupled and (inner in (int, float, bool, str)
                                                       or typing.get_origin(inner) is Literal):
            yield site


@st.composite
def override_cases(draw):
    """(doc, overrides, expected scenario changes or None, error (source suffix, path, text, got))."""
    doc = draw(documents())
    leaves = list(free_leaves(doc))
    chosen = draw(st.lists(st.sampled_from(leaves), unique_by=lambda s: s.path, max_size=3)) if leaves else []
    dotted = draw(st.booleans())
    overrides, changes = [], []
    for site in chosen:
        value = draw(valid_value(site.hint, site.check))
        overrides.append(f"{path_text(site.parts, dotted)}={flow(value)}")
        changes.append((site.parts, expected_leaf(value, site.hint)))
    kind = draw(st.sampled_from(["none", "value", "value", "unknown", "index", "syntax", "scalar"]))
    error = None
    used = {s.path for s in chosen}
    if kind == "value":
        sites = [s for s in walk(doc, sc.Scenario) if s.cls is None and s.parts and s.path not in used
                 and not any(s.path.startswith(u + ".") or s.path.startswith(u + "[") for u in used)]
        site = draw(st.sampled_from(sites))
        bad, path, expectation, got = mutate_value(site, draw)
        if isinstance(bad, dict) and path != site.path:  # a bad shape kind: set the kind only
            overrides.append(f"{path_text(site.parts, dotted)}.kind={flow(bad['kind'])}")
        else:
            overrides.append(f"{path_text(site.parts, dotted)}={flow(bad)}")
        error = ("(with --set)", path, expectation, got)
    elif kind == "unknown":
        site = draw(st.sampled_from([s for s in walk(doc, sc.Scenario) if s.cls is not None]))
        key = draw(st.text(st.characters(categories=["L", "N"]), min_size=1, max_size=8).filter(
            lambda k, c=site.cls: k not in names(c) and not k[0].isdigit()))  # a digit: an index
        overrides.append(f"{path_text([*site.parts, key], dotted)}={flow(draw(st.sampled_from([1, 'x'])))}")
        error = ("(with --set)", join(site.path, key),
                 f"one of the keys {', '.join(names(site.cls))} (unknown key)", MISSING)
    elif kind == "index":
        n = len(doc.get("cells", []))
        i = n + draw(st.integers(0, 3))
        a = f"cells[{i}].E_c=1"
        overrides.append(a)
        error = (f"(--set {a})", f"cells[{i}]", f"an index below {n} (the list's length)", MISSING)
    elif kind == "syntax":
        a, path, text = draw(st.sampled_from([
            ("signal.D", "", "an override of the form key.path=value"),
            ("cells[x].E_c=1", "cells[x].E_c", "a key path like cells[1].shape.a"),
            ("cells[1.E_c=1", "cells[1.E_c", "a key path like cells[1].shape.a"),
            ("cells[].E_c=1", "cells[].E_c", "a key path like cells[1].shape.a"),
            ("cells[-1].E_c=1", "cells[-1].E_c", "a key path like cells[1].shape.a"),
            ("=3", "", "a key path like cells[1].shape.a"),
            (" = 3", "", "a key path like cells[1].shape.a"),
        ]))
        overrides.append(a)
        error = (f"(--set {a})", path, text, MISSING)
    elif kind == "scalar":  # a key below a number: `time.t_end.x=1`
        time_ = doc.get("time") or {}
        overrides.append("time.t_end.x=1")
        if "t_end" in time_ or "time.t_end" in used:
            error = ("(--set time.t_end.x=1)", "time.t_end.x", "a key of a mapping", MISSING)
        else:
            error = ("(with --set)", "time.t_end", "a number", {"x": 1})
    return doc, overrides, changes, error


@fuzz(N_OVERRIDE)
@given(case=override_cases())
def test_set_overrides_apply_or_name_the_key(case):
    doc, overrides, changes, error = case
    if error is None:
        s = sc.from_data(copy.deepcopy(doc), "<doc>", overrides)
        for parts, want in changes:
            got = attr(s, parts)
            assert got == want and type(got) is type(want), (parts, got, want)
        if not overrides:
            assert s == sc.from_data(copy.deepcopy(doc), "<doc>")
        return
    suffix, path, expectation, got = error
    expect_error(lambda: sc.from_data(copy.deepcopy(doc), "<doc>", overrides),
                 f"<doc> {suffix}", path, expectation, got)


# ---------------------------------------------------------------------------------------
# The real command, in process: exit code, stdout, the one stderr line.

@contextlib.contextmanager
def captured():
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        yield out, err


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@fuzz(N_CLI)
@given(case=local_mutations(), valid=st.booleans(), n=st.integers(0, 10**9))
def test_cellshape_check_prints_the_scenario_or_one_error_line(workdir, case, valid, n):
    doc, bad, path, expectation, got = case
    file = workdir / f"s{n}.yaml"
    file.write_text(dump(doc if valid else bad), encoding="utf-8")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        expected = sc.from_data(copy.deepcopy(doc), str(file)) if valid else None
    with warnings.catch_warnings(), captured() as (out, err):
        warnings.simplefilter("always")
        code = main(["check", str(file)])
    if valid:
        assert code == 0
        assert err.getvalue() == "".join(f"cellshape: warning: {w.message}\n" for w in caught)
        assert sc.loads(out.getvalue()) == expected
    else:
        assert code == EXIT_BAD_INPUT
        assert out.getvalue() == ""
        assert err.getvalue() == f"cellshape: error: {message(file, path, expectation, got)}\n"
    file.unlink()


# ---------------------------------------------------------------------------------------
# Junk: any bytes, any text, YAML-looking noise -> a Scenario or one ScenarioError line.

TOKENS = ["{", "}", "[", "]", ":", ": ", "- ", ",", "\n", "  ", "\t", "#", "&a ", "*a", "!!str ",
          "!!binary ", "!!python/object ", "'", '"', "? ", "---\n", "...\n", "%YAML 1.1\n",
          "|\n", ">\n", "~", "null", ".nan", ".inf", "-.inf", "1e400", "0x1F", "0o7", "1_000", "12:30",
          "2001-12-14", "yes", "no", "seed", "time", "dt", "cells", "shape", "kind", "circle", "signal",
          "D", "x", "é", "🦠", "<<", "1", "-1", "0.5", "\ufeff", "\x00", "\x85", "\r\n"]
junk = st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200).map(lambda t: t.encode("utf-8", "surrogatepass")),
    st.lists(st.sampled_from(TOKENS), max_size=60).map(lambda ts: "".join(ts).encode("utf-8")),
)


@fuzz(N_JUNK)
@given(data=junk, n=st.integers(0, 10**9))
def test_junk_files_load_or_give_one_error_line(workdir, data, n):
    file = workdir / f"j{n}.yaml"
    file.write_bytes(data)
    try:
        sc.load(file)
    except sc.ScenarioError as err:
        text = str(err)
        assert text.startswith(f"{file}"), text
        assert ": expected " in text
        assert len(text.splitlines()) == 1, text
    file.unlink()


# ---------------------------------------------------------------------------------------
# Files: the named hazards of the issue.

def check_file(path) -> tuple[int, str, str]:
    with captured() as (out, err):
        code = main(["check", str(path)])
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("name, data, expectation", [pytest.param(*case, id=case[0]) for case in [
    ("latin1", "seed: 3 # d\xe9j\xe0 vu\n".encode("latin-1"), "UTF-8 text (this looks like a binary file)"),
    ("utf16", "seed: 3\n".encode("utf-16"), "UTF-8 text (this looks like a binary file)"),
    ("png", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)),
     "UTF-8 text (this looks like a binary file)"),
    ("empty", b"", "a YAML mapping (the file is empty)"),
    ("whitespace", b" \n\t\n  \r\n", "a YAML mapping (the file is empty)"),
    ("nul", b"seed: \x00\n", "valid YAML"),
    ("tabs", b"time:\n\tdt: 1\n", "valid YAML"),
    ("two_documents", b"seed: 1\n---\nseed: 2\n", "valid YAML"),
    ("python_tag", b"seed: !!python/object/apply:os.system ['true']\n", "valid YAML"),
    ("unhashable_key", b"? [1, 2]\n: 3\n", "valid YAML"),
    ("list", b"- seed: 1\n", "a YAML mapping of scenario keys"),
    ("scalar", b"42\n", "a YAML mapping of scenario keys"),
]])
def test_unreadable_files_give_one_error_line_and_exit_code_2(tmp_path, name, data, expectation):
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(data)
    code, out, err = check_file(path)
    assert (code, out) == (EXIT_BAD_INPUT, "")
    assert err.startswith(f"cellshape: error: {path}: ") and err.endswith("\n") and err.count("\n") == 1
    assert f"expected {expectation}" in err


def test_a_directory_and_a_missing_file(tmp_path):
    for path, reason in ((tmp_path, "Is a directory"), (tmp_path / "nope.yaml", "No such file or directory")):
        code, out, err = check_file(path)
        assert (code, out) == (EXIT_BAD_INPUT, "")
        assert err == f"cellshape: error: {path}: expected a readable file, got {reason!r}\n"


def test_file_size_cap(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_bytes(b"# padding\n" * 200_000)  # 2 MB
    t0 = time.perf_counter()
    code, out, err = check_file(big)
    assert time.perf_counter() - t0 < 1.0
    assert (code, out) == (EXIT_BAD_INPUT, "")
    assert err == (f"cellshape: error: {big}: expected a scenario file under {sc.MAX_FILE_BYTES} bytes, "
                   f"got '2000000 bytes'\n")
    at_cap = tmp_path / "at_cap.yaml"  # exactly the cap: still read
    body = b"seed: 7\n"
    at_cap.write_bytes(body + b"#" * (sc.MAX_FILE_BYTES - len(body) - 1) + b"\n")
    assert at_cap.stat().st_size == sc.MAX_FILE_BYTES
    assert sc.load(at_cap).seed == 7


@pytest.mark.parametrize("text, key, expectation, got", [
    pytest.param(*case, id=f"{i}-{case[1]}") for i, case in enumerate([
    ("substrate: {E_s: .nan}", "substrate.E_s", "a finite number", NAN),
    ("substrate: {E_s: .NaN}", "substrate.E_s", "a finite number", NAN),
    ("substrate: {E_s: .inf}", "substrate.E_s", "a finite number", INF),
    ("substrate: {E_s: -.Inf}", "substrate.E_s", "a finite number", -INF),
    ("substrate: {E_s: 1e400}", "substrate.E_s", "a finite number", INF),
    ("substrate: {E_s: -1.0e+999}", "substrate.E_s", "a finite number", -INF),
    ("substrate: {E_s: " + "9" * 400 + "}", "substrate.E_s", "a finite number", int("9" * 400)),
    ("cells: [{centre: [.nan, 60]}]", "cells[0].centre[0]", "a finite number", NAN),
    ("cells: [{angle: .inf}]", "cells[0].angle", "a finite number", INF),
    ("mesh: {x_band: [0, .inf]}", "mesh.x_band[1]", "a finite number", INF),
    ("cell_defaults: {n_nodes: " + "1" * 300 + "}", "cell_defaults.n_nodes", "an integer in [3, 2000]",
     int("1" * 300)),
    ("cell_defaults: {n_nodes: 1e300}", "cell_defaults.n_nodes", "an integer", 1e300),
    ("cell_defaults: {n_nodes: .nan}", "cell_defaults.n_nodes", "an integer", NAN),
    ("seed: -0x" + "F" * 200, "seed", "an integer >= 0", -int("F" * 200, 16)),
    ("time: {dt: 5e-324}", None, None, None),  # the smallest positive float is a valid dt
    ("seed: " + "7" * 4000, None, None, None),  # a huge seed is a valid seed
])])
def test_nan_inf_and_huge_numbers(text, key, expectation, got):
    if key is None:
        sc.loads(text)
        return
    expect_error(lambda: sc.loads(text, "n.yaml"), "n.yaml", key, expectation, got)


@pytest.mark.parametrize("key", ["Dü", "κ", "名前", "🦠", "\u200b", "ＤＴ", "e\u0301", "\U0001F600x"])
def test_unicode_keys_are_unknown_keys_named_in_full(tmp_path, key):
    path = tmp_path / "u.yaml"
    path.write_text(f"signal:\n  {key}: 1\n", encoding="utf-8")
    code, out, err = check_file(path)
    assert (code, out) == (EXIT_BAD_INPUT, "")
    assert err == (f"cellshape: error: {path}: signal.{key}: expected one of the keys "
                   f"{', '.join(names(sc.SignalParams))} (unknown key)\n")


def alias_bomb(levels, fan, where="x"):
    lines = [f"{where}0: &a0 [" + ", ".join(["1"] * fan) + "]"]
    lines += [f"{where}{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * fan) + "]" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def test_alias_bomb_above_the_cap_is_refused_quickly(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb(levels=40, fan=10))  # 390 aliases, 10^40 leaves
    t0 = time.perf_counter()
    code, out, err = check_file(path)
    assert time.perf_counter() - t0 < 2.0
    assert (code, out) == (EXIT_BAD_INPUT, "")
    assert err == f"cellshape: error: {path}: expected at most {sc.MAX_YAML_ALIASES} YAML aliases, got 390\n"


def test_a_few_legitimate_aliases_and_merge_keys_load(tmp_path):
    path = tmp_path / "aliases.yaml"
    path.write_text(
        "cell_defaults: &defaults {E_c: 4.0, n_nodes: 24}\n"
        "cells:\n"
        "  - {centre: [30, 30], shape: &oval {kind: ellipse, a: 6.25, b: 4}}\n"
        "  - {centre: [90, 30], shape: *oval}\n"
        "  - {centre: [30, 90], shape: {<<: *oval, a: 5}}\n"
        "  - centre: &middle [90, 90]\n"
        "signal: {sources: [{x: 60, y: 60}, {x: 10, y: 10, k: 1.0}]}\n")
    s = sc.load(path)
    assert s.cells[0].shape == s.cells[1].shape == sc.Ellipse(a=6.25, b=4.0)
    assert s.cells[2].shape == sc.Ellipse(a=5.0, b=4.0)
    assert s.cell_defaults.E_c == 4.0 and s.cells[3].centre == (90.0, 90.0)
    assert sc.loads(s.dump()) == s


# ---------------------------------------------------------------------------------------
# Regression tests of the loader bugs this suite found (all fixed in scenario.py).

def test_hypocycloid_with_a_non_integer_ratio_names_the_shape():
    with pytest.raises(sc.ScenarioError) as info:
        sc.from_data({"cells": [{"shape": {"kind": "hypocycloid", "a": 6, "b": 4}}]})
    assert info.value.key.startswith("cells[0].shape")


def test_differentiation_target_with_a_non_integer_ratio_is_refused():
    with pytest.raises(sc.ScenarioError) as info:
        sc.from_data({"differentiation": {"target": {"kind": "hypocycloid", "a": 6, "b": 4}}})
    assert info.value.key.startswith("differentiation.target")


@pytest.mark.parametrize("kind", [[1], {"a": 1}])
def test_unhashable_shape_kind_names_the_kind(kind):
    with pytest.raises(sc.ScenarioError) as info:
        sc.from_data({"cells": [{"shape": {"kind": kind}}]})
    assert info.value.key == "cells[0].shape.kind"


@pytest.mark.parametrize("assignment", ["cells[²].E_c=1", "cells.²=1"])
def test_override_path_with_a_superscript_digit(assignment):
    with pytest.raises(sc.ScenarioError):
        sc.from_data({}, overrides=[assignment])


UNBUILDABLE = {  # YAML that parses but that PyYAML's constructor cannot turn into Python values
    "huge_int": "1" * 5000,              # ValueError: int() of > 4300 digits (Python >= 3.11)
    "deep": "[" * 1000 + "]" * 1000,     # RecursionError in the composer
    "bad_date": "2001-02-30",            # ValueError: day is out of range for month
    "bad_float_tag": "!!float abc",      # ValueError
    "bad_int_tag": "!!int 0x_",          # ValueError
    "bad_bool_tag": "!!bool maybe",      # KeyError
    "bad_timestamp_tag": "!!timestamp x",  # AttributeError
}


def outcome(run) -> str:
    """What a call does with bad input: "one line" (a one-line ScenarioError) or what else."""
    try:
        run()
    except sc.ScenarioError as err:
        return "one line" if len(str(err).splitlines()) == 1 else "a message of several lines"
    except (Exception, RecursionError) as err:  # noqa: BLE001 - the point of the test
        return type(err).__name__
    return "accepted"


@pytest.mark.parametrize("how", ["load", "loads", "set"])
@pytest.mark.parametrize("what", sorted(UNBUILDABLE))
def test_yaml_that_pyyaml_cannot_build_gives_one_error(tmp_path, how, what):
    value = UNBUILDABLE[what]
    path = tmp_path / "x.yaml"
    path.write_text(f"seed: {value}\n")
    run = {"load": lambda: sc.load(path), "loads": lambda: sc.loads(f"seed: {value}\n"),
           "set": lambda: sc.from_data({}, overrides=[f"seed={value}"])}[how]
    assert outcome(run) == "one line"


@pytest.mark.parametrize("text", ["seed: -0x" + "F" * 4000, "cell_defaults: {n_nodes: 0x" + "F" * 4000 + "}",
                                  "substrate: {E_s: 0x" + "F" * 4000 + "}"], ids=["seed", "n_nodes", "E_s"])
def test_error_shows_a_huge_integer(text):
    with pytest.raises(sc.ScenarioError):
        sc.loads(text)


@pytest.mark.parametrize("key", ["a\nb", "a\rb", "a\u2028b"])
@pytest.mark.parametrize("where", ["file", "set"])
def test_unknown_key_with_a_line_break_stays_one_line(key, where):
    with pytest.raises(sc.ScenarioError) as info:
        if where == "file":
            sc.from_data({"signal": {key: 1}})
        else:
            sc.from_data({}, overrides=[f"signal.{key}=1"])
    assert len(str(info.value).splitlines()) == 1


def test_loads_of_a_control_character_gives_one_line():
    with pytest.raises(sc.ScenarioError) as info:
        sc.loads("seed: \x00\n")
    assert len(str(info.value).splitlines()) == 1


@pytest.mark.parametrize("name", ["1e5", "1.5e3", "-2E-7", "1_0e1"])
def test_dump_quotes_strings_that_look_like_floats(name):
    s = sc.from_data({"name": name})
    assert sc.loads(s.dump()) == s


def test_loads_caps_aliases_too():
    with pytest.raises(sc.ScenarioError) as info:
        sc.loads(alias_bomb(levels=40, fan=10))
    assert "aliases" in str(info.value)


def test_alias_bomb_below_the_cap_in_an_error_message_returns_quickly(tmp_path):
    items = ["&l0 [1, 1]"] + [f"&l{i} [*l{i - 1}, *l{i - 1}]" for i in range(1, 46)]
    path = tmp_path / "bomb.yaml"
    path.write_text("seed: [" + ", ".join(items) + "]\n")
    aliases = sum(1 for e in yaml.parse(path.read_text()) if isinstance(e, yaml.AliasEvent))
    assert aliases <= sc.MAX_YAML_ALIASES

    def limits():  # if the bug is back, fail by memory error rather than exhaust the machine
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "cellshape", "check", str(path)], capture_output=True,
                              text=True, timeout=3, preexec_fn=limits, cwd=Path(__file__).parent.parent)
    except subprocess.TimeoutExpired:
        pytest.fail("cellshape check did not return within 3 s")
    assert time.perf_counter() - t0 < 3
    assert proc.returncode == EXIT_BAD_INPUT and proc.stderr.count("\n") == 1, proc.stderr[-300:]
    assert proc.stderr.startswith(f"cellshape: error: {path}: seed: expected an integer")


def test_size_cap_does_not_wait_for_the_end_of_a_stream(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)

    def writer():  # write past the cap, then hold the stream open for 1.5 s
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline:
            try:
                fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
                break
            except OSError:
                time.sleep(0.01)
        else:
            return
        os.set_blocking(fd, True)
        try:
            os.write(fd, b"#" * (sc.MAX_FILE_BYTES + 10))
            time.sleep(1.5)
        except BrokenPipeError:
            pass
        finally:
            os.close(fd)

    thread = threading.Thread(target=writer)
    thread.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(sc.ScenarioError) as info:
            sc.load(fifo)
        elapsed = time.perf_counter() - t0
    finally:
        thread.join()
    assert len(str(info.value).splitlines()) == 1
    assert elapsed < 1.0


def test_duplicate_keys_are_refused():
    with pytest.raises(sc.ScenarioError) as info:
        sc.loads("signal: {D: 1}\nsignal: {kappa_s: 2}\n")
    assert "signal" in str(info.value)


def test_override_through_an_alias_changes_only_its_key(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text("cells:\n  - {centre: [30, 30], shape: &s {kind: circle, R: 5}}\n"
                    "  - {centre: [90, 90], shape: *s}\n")
    s = sc.load(path, ["cells[0].shape.R=4"])
    assert (s.cells[0].shape.R, s.cells[1].shape.R) == (4.0, 5.0)


@pytest.mark.parametrize("assignment", ["signal..D=5", ".seed=3", "seed.=3"])
def test_override_path_with_an_empty_piece_is_refused(assignment):
    with pytest.raises(sc.ScenarioError):
        sc.from_data({}, overrides=[assignment])


def test_empty_top_level_key_is_named():
    with pytest.raises(sc.ScenarioError) as info:
        sc.loads("'': 1\n")
    assert info.value.key != ""


def test_from_data_with_overrides_leaves_its_input_alone():
    data = {"time": {"t_end": 5.0}}
    sc.from_data(data, overrides=["time.t_end=7", "seed=3"])
    assert data == {"time": {"t_end": 5.0}}
