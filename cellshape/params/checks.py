"""Range checks attached to parameter fields, and the field declaration `_f` carrying a key's
default, check, meaning and unit.  Each check returns None for a valid value, else the
expectation text that the scenario layer's errors quote."""
from __future__ import annotations

import re
from dataclasses import field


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


