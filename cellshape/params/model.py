"""The parameters of a run as one tree of frozen dataclasses: every default stated here once
(thesis Table 7.1, docs/model.md section 7), with its unit and its range check.  Units:
um, min, kg; stresses in kg/(um min^2) (= 277.78 Pa).

The section classes share nothing but their names with the model's objects: the cell
parameters are `CellParams`, the signal's `SignalParams`, the substrate's
`SubstrateParams`, the channel's `ChannelParams`, the transit-phase rules' `PhasesParams`.
`RunParams` is the whole tree; `cellshape.scenario.schema.Scenario` adds to it what a
scenario file needs (`with_`, `dump`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal, Union

from .checks import (LENGTH_MAX, _f, _sub, at_least, between, pair_within, poisson,  # noqa: F401
                     up_to, within, zero_to)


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
class SignalParams:
    enabled: bool = _f(True, None, "solve the concentration equation (Eq 7.1)")
    D: float = _f(200.0, up_to(1e7), "diffusion rate (um^2/min); Table 7.2", unit="um^2/min")
    kappa_s: float = _f(100.0, zero_to(1e6), "Robin coefficient (1/um); Table 7.1", unit="1/um")
    gamma: float = _f(1e-6, up_to(1e3), "regulariser of |grad c| in the chemotaxis term (Eq 7.9)", unit="(signal unit)/um")
    engulf_distance: float = _f(1.0, zero_to(LENGTH_MAX),
                                "a source within this distance of a cell's boundary (um) is touched", unit="um")
    sources: list[Source] = _f([], None, "point sources of the signal")


@dataclass(frozen=True)
class SubstrateParams:
    enabled: bool = _f(True, None, "solve the morphoelastic substrate (Eq 7.2-7.3)")
    E_s: float = _f(100.0, up_to(1e7), "substrate Young's modulus (kg/(um min^2)); Table 7.1", unit="kg/(um min^2)")
    nu_s: float = _f(0.49, poisson, "substrate Poisson ratio; Table 7.1", unit="-")
    mu_1: float = _f(33.783, zero_to(1e7), "shear viscosity (kg/(um min)); Table 7.1", unit="kg/(um min)")
    mu_2: float = _f(22.523, zero_to(1e7), "bulk viscosity (kg/(um min)); Table 7.1", unit="kg/(um min)")
    rho: float = _f(0.0, zero_to(1e3), "density (kg/um^3); negligible at cell scale", unit="kg/um^3")
    alpha: float = _f(0.1, zero_to(1e3), "permanent-deformation rate (1/min); Table 7.1", unit="1/min")
    point_forces: Literal["dirac", "gaussian"] = _f("dirac", None, "how point forces enter the load")
    scheme: Literal["implicit", "lagged"] = _f(
        "lagged", None, "eps x L products with last step's L (constant operator: one triangular "
                        "solve per step) or the new L (docs/model.md section 4)")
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
class CellParams:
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
class ChannelParams:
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
class PhasesParams:
    tolerance: float = _f(0.5, zero_to(LENGTH_MAX), "phase-3 fall-back tolerance of the centre (um); docs/model.md section 6", unit="um")
    observe_every: float | None = _f(
        0.07, up_to(1e6), "observation interval of the transit (min): centre, front and rear read "
        "at fixed times, interpolated between steps (phases.py); null: every step (dt-dependent). "
        "0.07 (4.2 s frames): P(phase 3) and the durations are the same at dt 0.07, 0.035, "
        "0.0175 (validation/mak2013/convergence.py)", unit="min")


@dataclass(frozen=True)
class RunParams:
    name: str = _f("scenario", None, "name written to the outputs")
    description: str = _f("", None, "free text")
    seed: int = _f(0, at_least(0), "seed of the run's random generator", unit="-")
    time: Time = _sub(Time)
    domain: Domain = _sub(Domain)
    mesh: Mesh = _sub(Mesh)
    signal: SignalParams = _sub(SignalParams)
    substrate: SubstrateParams = _sub(SubstrateParams)
    motility: Motility = _sub(Motility)
    cell_defaults: CellDefaults = _sub(CellDefaults)
    cells: list[CellParams] = _f([], None, "the cells")
    differentiation: Differentiation = _sub(Differentiation)
    contact: Contact = _sub(Contact)
    channel: ChannelParams | None = _f(None, None, "microtube (Section 7.3.5); absent: none")
    wound: Wound | None = _f(None, None, "tracked wound subdomain; absent: none")
    phases: PhasesParams = _sub(PhasesParams)

    def cell_param(self, i: int, name: str):
        """Parameter `name` of cell i: its own value, else cell_defaults'."""
        own = getattr(self.cells[i], name)
        return getattr(self.cell_defaults, name) if own is None else own


def default(section: type, key: str):
    """The schema's default of `key` in `section` (e.g. ``default(CellDefaults, "E_c")``):
    the one place a default is stated, for the modules that take the same parameter."""
    f = section.__dataclass_fields__[key]
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


