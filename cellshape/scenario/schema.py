"""Scenario files: one typed, frozen description of a run, with every default in one place.

A scenario is a YAML mapping.  `load(path, overrides)` turns it into a frozen `Scenario`;
anything wrong (unknown key, wrong type, value out of range, a cell outside the domain,
overlapping cells, ...) raises one `ScenarioError` whose message names the file, the dotted
key path (``cells[1].shape.a``) and what was expected.

The defaults below are those of thesis Table 7.1 (and docs/model.md section 7); scenario files
state only what differs.  Units: um, min, kg; stresses in kg/(um min^2) (= 277.78 Pa).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import re
import types
import warnings
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import yaml

from . import keypath, shipped
from . import channel as _channel
from .channel import SNB_KEYS, named_with_overrides  # noqa: F401 (re-exported)
from ..support.errors import ScenarioError, ScenarioWarning, _repr_prefix, _show  # noqa: F401 (re-exported)
from .limits import DEFAULT_LIMITS, MEMORY_BASE, MEMORY_PER_ROW, MEMORY_PER_VERTEX, Limits, check_limits, estimate, mesh_vertices
from .yamlfile import MAX_FILE_BYTES, MAX_PARSE_SECONDS, MAX_YAML_ALIASES, MAX_YAML_DEPTH, _LINE_BREAKS, _Dumper, _bounded, _one_line, _parse, _yaml
from .yamlfile import read as _read_yaml


def _label(key: Any) -> str:
    text = str(key)
    return repr(text) if not text or any(c in text for c in _LINE_BREAKS) else text


# ---------------------------------------------------------------------------------------
# Checks attached to fields: each returns None when fine, else the expectation text.

def _check(description: str, predicate, bounds: tuple | None = None):
    """A check: None for a valid value, else `description`.  `bounds` (low, high,
    low_open, high_open), when the check is a range, is shown by `explain`."""
    def check(value):
        return None if predicate(value) else description
    check.bounds = bounds
    return check


def within(low: float, high: float, low_open: bool = False, high_open: bool = False,
           noun: str = "a number", below: str | None = None):
    """The range check of a physical key: `low` <= (or <) value <= (or <) `high`.  Every
    float key of the schema has one whose bounds keep a run's fields finite (a physical
    range, orders of magnitude beyond the thesis's values); what they do not bound (a
    combination driving the fields out of range) the run's finite check at each output
    stops (`recorder.check_output_fields`).  A value above the range is told the range; one
    below it is told `below` when given (the lower bound alone: ``a number > 0``).  The
    pairs of numbers are bounded too: the mesh bands and the cells' centres by the domain
    (`_check_scenario`), the velocity's direction by `pair_within`."""
    text = f"{noun} in {'(' if low_open else '['}{_num(low)}, {_num(high)}{')' if high_open else ']'}"

    def check(v):
        if v <= low if low_open else v < low:
            return below or text
        return None if (v < high if high_open else v <= high) else text   # NaN: `text`
    check.bounds = (low, high, low_open, high_open)
    return check


def _num(x: float) -> str:
    """A bound as written in the schema: ``1e5``, ``1e-14``, ``0.5``, ``1000``."""
    return re.sub(r"e\+?(-?)0*(\d)", r"e\1\2", f"{x:.4g}")


def pair_within(low: float, high: float):
    """The range check of a pair of numbers: both in [low, high]."""
    text = f"two numbers in [{_num(low)}, {_num(high)}]"

    def check(pair):
        return None if all(low <= v <= high for v in pair) else text
    check.bounds = (low, high, False, False)
    return check


def range_text(check) -> str | None:
    """A range check as ``0 < value <= 10`` (None for other checks)."""
    bounds = getattr(check, "bounds", None)
    if bounds is None:
        return None
    low, high, low_open, high_open = bounds
    return (f"{_num(low)} {'<' if low_open else '<='} value "
            f"{'<' if high_open else '<='} {_num(high)}")


positive = _check("a number > 0", lambda v: v > 0)
non_negative = _check("a number >= 0", lambda v: v >= 0)
poisson = within(-1, 0.5, True, True, "a Poisson ratio")
unit_interval = within(0, 1)


def up_to(high: float):
    """(0, high]: a positive physical quantity."""
    return within(0, high, low_open=True, below="a number > 0")


def zero_to(high: float):
    """[0, high]: a non-negative physical quantity."""
    return within(0, high, below="a number >= 0")


#: The upper bound of every length and position (um): 10 cm
LENGTH_MAX = 1e5


def at_least(low):
    return _check(f"an integer >= {low}", lambda v: v >= low)


def between(low, high, noun="a number"):
    return _check(f"{noun} in [{low}, {high}]", lambda v: low <= v <= high,
                  (low, high, False, False))


def _f(default, check=None, doc="", unit=None):
    """A scenario field with its default, its range check, its meaning and its unit.

    `unit` is the unit of every physical (numeric) key: "um", "1/min", "-" for a
    dimensionless number, ...; None for switches, names and choices.
    """
    meta = {"check": check, "doc": doc, "unit": unit}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def _sub(cls, doc=""):
    return field(default_factory=cls, metadata={"doc": doc})


# ---------------------------------------------------------------------------------------
# The schema.  Every default lives here.

@dataclass(frozen=True)
class Time:
    dt: float = _f(0.1, up_to(1e4), "time step (min); Table 7.2", unit="min")
    t_end: float = _f(30.0, up_to(1e6), "simulated time (min)", unit="min")
    output_every: int = _f(1, at_least(1), "record every this many steps", unit="steps")


@dataclass(frozen=True)
class Domain:
    width: float = _f(120.0, up_to(LENGTH_MAX), "x-length x_0 of the rectangle [0, width] (um)", unit="um")
    height: float = _f(120.0, up_to(LENGTH_MAX), "y-length y_0 of the rectangle [0, height] (um)", unit="um")


@dataclass(frozen=True)
class Mesh:
    h: float = _f(2.0, up_to(LENGTH_MAX), "element size (um); the fine size where a refinement band exists", unit="um")
    h_coarse: float | None = _f(None, up_to(LENGTH_MAX), "element size far from the band (um); None: uniform mesh", unit="um")
    ratio: float = _f(1.25, between(1.0, 2.0), "growth of element size per element away from the band", unit="-")
    x_band: tuple[float, float] | None = _f(None, None, "x-range of fine elements (um); None: from the channel", unit="um")
    y_band: tuple[float, float] | None = _f(None, None, "y-range of fine elements (um); None: from the channel", unit="um")


@dataclass(frozen=True)
class Source:
    x: float = _f(60.0, zero_to(LENGTH_MAX), "position (um)", unit="um")
    y: float = _f(60.0, zero_to(LENGTH_MAX), "position (um)", unit="um")
    k: float = _f(2.5, zero_to(1e6), "secretion rate k_s of the point source (Eq 7.1); Table 7.1", unit="(signal unit) um^2/min")
    engulf: bool = _f(True, None, "switch the source off for good once a cell touches it")
    at: Literal["channel_entrance", "channel_exit"] | None = _f(
        None, None, "place the source relative to the channel: x = (entrance or exit x) + dx, "
        "y = channel.y_axis + dy, following the geometry (x and y are then computed, not given); "
        "null: at x, y")
    dx: float = _f(0.0, within(-LENGTH_MAX, LENGTH_MAX), "offset along x from the `at` anchor (um)", unit="um")
    dy: float = _f(0.0, within(-LENGTH_MAX, LENGTH_MAX), "offset along y from the channel axis with `at` (um)", unit="um")


@dataclass(frozen=True)
class Signal:
    enabled: bool = _f(True, None, "solve the concentration equation (Eq 7.1)")
    D: float = _f(200.0, up_to(1e7), "diffusion rate (um^2/min); Table 7.2", unit="um^2/min")
    kappa_s: float = _f(100.0, zero_to(1e6), "Robin coefficient (1/um); Table 7.1", unit="1/um")
    gamma: float = _f(1e-6, up_to(1e3), "regulariser of |grad c| in the chemotaxis term (Eq 7.9)", unit="(signal unit)/um")
    engulf_distance: float = _f(1.0, zero_to(LENGTH_MAX),
                                "a source within this distance of a cell's boundary (um) is touched", unit="um")
    sources: list[Source] = _f([], None, "point sources of the signal")


@dataclass(frozen=True)
class Substrate:
    enabled: bool = _f(True, None, "solve the morphoelastic substrate (Eq 7.2-7.3)")
    E_s: float = _f(100.0, up_to(1e7), "substrate Young's modulus (kg/(um min^2)); Table 7.1", unit="kg/(um min^2)")
    nu_s: float = _f(0.49, poisson, "substrate Poisson ratio; Table 7.1", unit="-")
    mu_1: float = _f(33.783, zero_to(1e7), "shear viscosity (kg/(um min)); Table 7.1", unit="kg/(um min)")
    mu_2: float = _f(22.523, zero_to(1e7), "bulk viscosity (kg/(um min)); Table 7.1", unit="kg/(um min)")
    rho: float = _f(0.0, zero_to(1e3), "density (kg/um^3); negligible at cell scale", unit="kg/um^3")
    alpha: float = _f(0.1, zero_to(1e3), "permanent-deformation rate (1/min); Table 7.1", unit="1/min")
    point_forces: Literal["dirac", "gaussian"] = _f("dirac", None, "how point forces enter the load")
    scheme: Literal["implicit", "lagged"] = _f(
        "implicit", None, "eps x L products with the new L (docs/model.md section 4) or last step's L "
                          "(constant operator: one triangular solve per step)")
    rtol: float = _f(1e-10, between(1e-14, 1e-2), "relative residual of the substrate solve (implicit scheme)", unit="-")
    gaussian_width: float = _f(1.0, up_to(LENGTH_MAX), "width of the smoothed delta (um), point_forces: gaussian", unit="um")


@dataclass(frozen=True)
class Motility:
    mechanism: Literal["chemotaxis", "velocity"] = _f(
        "chemotaxis", None, "active term of Eq 7.12: chemotaxis or a fixed velocity")
    beta_0: float = _f(10.0, zero_to(1e4), "maximal chemotactic mobility, a speed (Table 7.1 lists it in 1/min)", unit="um/min")
    mu_m: float = _f(1.0, zero_to(1e3), "mobility reduction coefficient; Table 7.1", unit="-")
    V: float = _f(10.0, zero_to(1e4), "speed of the fixed-velocity mechanism (um/min)", unit="um/min")
    direction: tuple[float, float] = _f((1.0, 0.0), pair_within(-1e6, 1e6), "direction of the fixed velocity", unit="-")
    sigma_rw: float = _f(1.0, zero_to(1e3), "weight of the random walk; Table 7.1", unit="um/min^(1/2)")
    noise: Literal["per_cell", "per_node"] = _f(
        "per_cell", None, "one Wiener increment per cell (default) or per node")


@dataclass(frozen=True)
class Circle:
    kind: Literal["circle"] = "circle"
    R: float = _f(5.0, up_to(LENGTH_MAX), "radius (um)", unit="um")


@dataclass(frozen=True)
class Ellipse:
    kind: Literal["ellipse"] = "ellipse"
    a: float = _f(6.25, up_to(LENGTH_MAX), "semi-axis along the cell's x (um); Table 7.3", unit="um")
    b: float = _f(4.0, up_to(LENGTH_MAX), "semi-axis along the cell's y (um); Table 7.3", unit="um")


@dataclass(frozen=True)
class Hypocycloid:
    kind: Literal["hypocycloid"] = "hypocycloid"
    a: float = _f(20 / math.sqrt(6), up_to(LENGTH_MAX), "base-circle radius (um); Table 7.3", unit="um")
    b: float = _f(5 / math.sqrt(6), up_to(LENGTH_MAX), "rolling-circle radius (um); Table 7.3", unit="um")


Shape = Union[Circle, Ellipse, Hypocycloid]
SHAPES = {"circle": Circle, "ellipse": Ellipse, "hypocycloid": Hypocycloid}


@dataclass(frozen=True)
class CellDefaults:
    E_c: float = _f(5.0, up_to(1e6), "cell elasticity, the spring constant of Eq 7.12 (1/min); Table 7.1", unit="1/min")
    nu_c: float = _f(0.32, poisson, "cell Poisson ratio; Table 7.1", unit="-")
    area_stiffness: float = _f(0.0, zero_to(1e6), "area (cytoplasm) stiffness k_A of the term "
                               "-k_A (A - A_0) dA/dx_j added to Eq 7.12 (1/(um^2 min); linearly implicit, "
                               "stable for any value); 0: the thesis model", unit="1/(um^2 min)")
    n_nodes: int = _f(40, between(3, 2000, "an integer"), "boundary nodes N; Table 7.1", unit="nodes")
    traction: float = _f(20.0, zero_to(1e6), "traction P per membrane length (kg/min^2), Eq 7.4; "
                         "not in the thesis: chosen for a visible permanent area loss (Fig 7.9)", unit="kg/min^2")
    phenotype: str = _f("fibroblast", None, "label written to the outputs")
    softening_per_passage: float = _f(
        1.0, within(0, 1, low_open=True),
        "passage memory, a HYPOTHESIS to test (thesis ref. [104]: Mak et al. 2013 saw easier "
        "deformation on later passages), not a fact: each time the cell's rear passes a "
        "barrier's end its E_c is multiplied by this factor; 1: none (the thesis model)", unit="-")


@dataclass(frozen=True)
class Cell:
    centre: tuple[float, float] = _f((60.0, 60.0), None, "initial centre (um)", unit="um")
    shape: Shape = _f(Circle(), None, "equilibrium template")
    angle: float = _f(0.0, within(-1e3, 1e3), "initial orientation (rad)", unit="rad")
    E_c: float | None = _f(None, up_to(1e6), "overrides cell_defaults.E_c", unit="1/min")
    nu_c: float | None = _f(None, poisson, "overrides cell_defaults.nu_c", unit="-")
    area_stiffness: float | None = _f(None, zero_to(1e6), "overrides cell_defaults.area_stiffness",
                                      unit="1/(um^2 min)")
    n_nodes: int | None = _f(None, between(3, 2000, "an integer"), "overrides cell_defaults.n_nodes", unit="nodes")
    traction: float | None = _f(None, zero_to(1e6), "overrides cell_defaults.traction", unit="kg/min^2")
    phenotype: str | None = _f(None, None, "overrides cell_defaults.phenotype")
    differentiates: bool = _f(True, None, "may differentiate when differentiation is enabled")


@dataclass(frozen=True)
class Differentiation:
    enabled: bool = _f(False, None, "fibroblast -> myofibroblast differentiation (Eq 7.15)")
    threshold: float = _f(1e-3, zero_to(1e6), "c at the cell centre that starts differentiation", unit="signal unit")
    lambda_w: float = _f(10.0, up_to(1e4), "rate of the blend w = 1 - exp(-lambda_w (t - t_w)) (1/min)", unit="1/min")
    target: Shape = _f(Hypocycloid(), None, "myofibroblast template")
    traction: float = _f(60.0, zero_to(1e6), "myofibroblast traction P (kg/min^2); 3x the fibroblast default", unit="kg/min^2")
    phenotype: str = _f("myofibroblast", None, "label of the differentiated cell")


@dataclass(frozen=True)
class Contact:
    enabled: bool = _f(True, None, "cells are obstacles to each other (Eq 7.5-7.7, 7.13)")


@dataclass(frozen=True)
class Segment:
    length: float | None = _f(None, up_to(LENGTH_MAX), "segment length along the channel (um); required", unit="um")
    width: float | None = _f(None, up_to(LENGTH_MAX), "width at the segment's start (um); required", unit="um")
    width_end: float | None = _f(None, up_to(LENGTH_MAX), "width at its end (um): the walls taper linearly "
                                 "from width to width_end; null: width (straight walls)", unit="um")


@dataclass(frozen=True)
class Channel:
    x_start: float = _f(155.0, zero_to(LENGTH_MAX), "x of the channel entrance (um); before it: the open reservoir", unit="um")
    y_axis: float = _f(200.0, zero_to(LENGTH_MAX), "y of the channel axis (um)", unit="um")
    lc_width: float = _f(15.0, up_to(LENGTH_MAX), "large-channel width (um); Mak et al. 2013", unit="um")
    snb_width: float = _f(3.3, up_to(LENGTH_MAX), "subnuclear-barrier width (um); Mak et al. 2013", unit="um")
    snb_length: float = _f(10.0, up_to(LENGTH_MAX), "subnuclear-barrier length (um); SNB10", unit="um")
    lc_length_before: float = _f(40.0, up_to(LENGTH_MAX), "LC length before the SNB (um); not in the thesis", unit="um")
    lc_length_after: float = _f(40.0, up_to(LENGTH_MAX), "LC length after the SNB (um); not in the thesis", unit="um")
    segments: list[Segment] | None = _f(
        None, None, "the width profile, entrance to exit: a list of {length, width[, width_end]} "
        "(um) replacing the SNB shorthand keys above (lc_width ... lc_length_after, which then "
        "must not be given); null: the shorthand's LC / SNB / LC")
    repeat: int = _f(1, at_least(1), "the profile (segments, or the shorthand's three sections) "
                     "repeated this many times in series (Mak et al.'s periodic device)", unit="-")
    mu_f: float = _f(0.03, zero_to(1e3), "wall friction coefficient (Eq 7.14); Table 7.1", unit="-")
    E_wall: float | None = _f(None, up_to(1e7), "wall Young's modulus; None: rigid wall", unit="kg/(um min^2)")
    nu_wall: float = _f(0.49, poisson, "wall Poisson ratio (only with E_wall; PDMS ~0.49)", unit="-")
    stop_at_exit: bool = _f(True, None, "end the run once the cell's front reaches the channel exit")
    depth: float = _f(1.0, up_to(1e6), "depth of the channel (um), only to turn the 2D model's "
                      "wall force per unit depth into a force (summary wall_force_max_nN); "
                      "1 um: the thesis's implicit value (the device height is not stated)",
                      unit="um")

    def sections(self) -> tuple[tuple[float, ...], ...]:
        """The profile as (length, width) or (length, width, width_end) sections (um),
        entrance to exit, repeated `repeat` times: `channel.Channel`'s ``sections``.  The
        shorthand is ((lc_length_before, lc_width), (snb_length, snb_width),
        (lc_length_after, lc_width))."""
        if self.segments is None:
            one = ((self.lc_length_before, self.lc_width), (self.snb_length, self.snb_width),
                   (self.lc_length_after, self.lc_width))
        else:
            one = tuple((g.length, g.width) if g.width_end is None or g.width_end == g.width
                        else (g.length, g.width, g.width_end) for g in self.segments)
        return one * self.repeat

    @property
    def x_end(self) -> float:
        """x of the channel exit (um): x_start plus the sections' lengths, summed as
        `channel.Channel` sums them."""
        import numpy as np  # noqa: PLC0415 (numpy only; the scenario stays light)

        return float(self.x_start + np.cumsum([sec[0] for sec in self.sections()])[-1])

    @property
    def max_width(self) -> float:
        """The widest width of the profile (um)."""
        return max(max(sec[1:]) for sec in self.sections())


@dataclass(frozen=True)
class Wound:
    x: float = _f(60.0, zero_to(LENGTH_MAX), "centre (um)", unit="um")
    y: float = _f(60.0, zero_to(LENGTH_MAX), "centre (um)", unit="um")
    width: float = _f(40.0, up_to(LENGTH_MAX), "x-length x_w (um); Table 7.2", unit="um")
    height: float = _f(40.0, up_to(LENGTH_MAX), "y-length y_w (um); Table 7.2", unit="um")


@dataclass(frozen=True)
class Phases:
    tolerance: float = _f(0.5, zero_to(LENGTH_MAX), "phase-3 fall-back tolerance of the centre (um); docs/model.md section 6", unit="um")
    observe_every: float | None = _f(
        0.07, up_to(1e6), "observation interval of the transit (min): centre, front and rear read "
        "at fixed times, interpolated between steps (phases.py); null: every step (dt-dependent). "
        "0.07 (4.2 s frames): P(phase 3) and the durations are the same at dt 0.07, 0.035, "
        "0.0175 (validation/mak2013/convergence.py)", unit="min")


@dataclass(frozen=True)
class Scenario:
    name: str = _f("scenario", None, "name written to the outputs")
    description: str = _f("", None, "free text")
    seed: int = _f(0, at_least(0), "seed of the run's random generator", unit="-")
    time: Time = _sub(Time)
    domain: Domain = _sub(Domain)
    mesh: Mesh = _sub(Mesh)
    signal: Signal = _sub(Signal)
    substrate: Substrate = _sub(Substrate)
    motility: Motility = _sub(Motility)
    cell_defaults: CellDefaults = _sub(CellDefaults)
    cells: list[Cell] = _f([], None, "the cells")
    differentiation: Differentiation = _sub(Differentiation)
    contact: Contact = _sub(Contact)
    channel: Channel | None = _f(None, None, "microtube (Section 7.3.5); absent: none")
    wound: Wound | None = _f(None, None, "tracked wound subdomain; absent: none")
    phases: Phases = _sub(Phases)

    def cell_param(self, i: int, name: str):
        """Parameter `name` of cell i: its own value, else cell_defaults'."""
        own = getattr(self.cells[i], name)
        return getattr(self.cell_defaults, name) if own is None else own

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


def default(section: type, key: str):
    """The schema's default of `key` in `section` (e.g. ``default(CellDefaults, "E_c")``):
    the one place a default is stated, for the modules that take the same parameter."""
    f = section.__dataclass_fields__[key]
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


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
            self.fail(path or "(top level)", f"a mapping of {cls.__name__.lower()} keys", data)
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
    from ..geometry import polygon as geometry, shapes  # local: scenario loading must not pull in the FE stack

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
