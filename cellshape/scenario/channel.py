"""Whole-scenario rules of the channel profile and of the sources placed on it,
for :mod:`cellshape.scenario.schema`: the profile's keys, its fit in the domain and its wall
solids (to refuse cells overlapping a wall), the ``at: channel_exit`` placement of a
source, the refusal of a chemotactic source short of the exit, and the run name that
lists ``--set`` overrides.  Units: um.  It takes the built (frozen) scenario objects and
imports nothing of cellshape, so :mod:`cellshape.scenario.schema` can import it.
"""
from __future__ import annotations

import dataclasses
import typing

#: The SNB shorthand keys of `channel` (one LC / SNB / LC device).
SNB_KEYS = ("lc_width", "snb_width", "snb_length", "lc_length_before", "lc_length_after")


def check_channel(s: "Scenario", fail, inside) -> None:
    """The channel's keys (segments or the SNB shorthand, not both), its fit in the domain
    (``inside(x, y)``), and no chemotactic source short of the exit with stop_at_exit."""
    W, H = s.domain.width, s.domain.height
    if s.channel is None:
        return
    c = s.channel
    if c.segments is not None:
        defaults = {f.name: f.default for f in dataclasses.fields(c)}
        given = [k for k in SNB_KEYS if getattr(c, k) != defaults[k]]
        if given:
            fail(f"channel.{given[0]}", "either channel.segments or the SNB shorthand keys "
                 f"({', '.join(SNB_KEYS)}), not both", getattr(c, given[0]))
        if not c.segments:
            fail("channel.segments", "a list of at least one {length, width}", [])
        for k, g in enumerate(c.segments):
            for key in ("length", "width"):
                if getattr(g, key) is None:
                    fail(f"channel.segments[{k}].{key}", "a number > 0 (required)")
    elif c.snb_width > c.lc_width:
        fail("channel.snb_width", f"a width <= channel.lc_width ({c.lc_width:g})", c.snb_width)
    half = c.max_width / 2
    if not (inside(c.x_start, c.y_axis - half) and inside(c.x_end, c.y_axis + half)):
        fail("channel", f"a channel inside the domain [0, {W:g}] x [0, {H:g}]")
    for i, src in enumerate(s.signal.sources):
        if (c.stop_at_exit and s.signal.enabled and s.motility.mechanism == "chemotaxis"
                and src.k > 0 and src.x < c.x_end - 1e-9):
            fail(f"signal.sources[{i}].x", "a chemotactic source at or beyond the channel exit "
                 f"x = {c.x_end:g} um (channel.stop_at_exit ends the run when the cell "
                 "reaches the exit; a source inside or upstream of it parks the cell there): "
                 f"e.g. signal.sources[{i}].at: channel_exit", src.x)


def wall_solids(s: "Scenario", Polygon) -> tuple[list, tuple[float, float] | None]:
    """The channel's wall material |y - y_axis| > w(x)/2 as named shapely polygons, one
    above and one below each section (sloped in a taper), and the channel's x-range."""
    H = s.domain.height
    walls, channel_x = [], None
    if s.channel is not None:
        c = s.channel
        secs = c.sections()
        if c.segments is None and c.repeat == 1:
            names = ["the first large channel", "the subnuclear barrier", "the second large channel"]
        else:
            n_one = len(secs) // c.repeat
            names = [f"channel segment {k % n_one}" + (f" (repeat {k // n_one})" if c.repeat > 1 else "")
                     for k in range(len(secs))]
        x0 = c.x_start
        for sec, name in zip(secs, names):
            x1 = x0 + sec[0]
            w0, w1 = sec[1], sec[-1] if len(sec) == 3 else sec[1]
            walls.append((f"the upper wall of {name}",
                          Polygon([(x0, c.y_axis + w0 / 2), (x1, c.y_axis + w1 / 2), (x1, H), (x0, H)])))
            walls.append((f"the lower wall of {name}",
                          Polygon([(x0, 0.0), (x1, 0.0), (x1, c.y_axis - w1 / 2), (x0, c.y_axis - w0 / 2)])))
            x0 = x1
        channel_x = (c.x_start, c.x_end)
    return walls, channel_x


def place_sources(s: "Scenario", data: dict, fail) -> "Scenario":
    """The sources with ``at`` put at their anchor on the channel (x = entrance or exit x +
    dx, y = y_axis + dy; um).  An explicit x or y that disagrees is an error (a dumped
    scenario, which holds the computed x and y, loads unchanged)."""
    if not any(src.at is not None for src in s.signal.sources):
        return s
    raw = data.get("signal") or {}
    raw = raw.get("sources") if isinstance(raw, dict) else None
    placed = []
    for i, src in enumerate(s.signal.sources):
        if src.at is None:
            placed.append(src)
            continue
        key = f"signal.sources[{i}]"
        if s.channel is None:
            fail(f"{key}.at", "a scenario with a channel (at places the source on it)", src.at)
        anchor = s.channel.x_start if src.at == "channel_entrance" else s.channel.x_end
        x, y = anchor + src.dx, s.channel.y_axis + src.dy
        given = raw[i] if isinstance(raw, list) and i < len(raw) and isinstance(raw[i], dict) else {}
        for name, value in (("x", x), ("y", y)):
            if name in given and abs(getattr(src, name) - value) > 1e-9 * max(1.0, abs(value)):
                fail(f"{key}.{name}", f"either {name} or at (at: {src.at} puts the source at "
                     f"{name} = {value:g} um), not both", getattr(src, name))
        placed.append(dataclasses.replace(src, x=x, y=y))
    return s.replace(signal=dataclasses.replace(s.signal, sources=placed))


def named_with_overrides(name: str, overrides: typing.Sequence[str], width: int = 24) -> str:
    """`name` with a short suffix listing the ``--set`` overrides, e.g. ``microtube_snb10
    (--set channel.snb_length=30)``: each ``key=value`` with the value cut to `width`
    characters (``...`` marks a cut), so a run's name and figure titles say what changed."""
    items = []
    for assignment in overrides:
        key, _, value = " ".join(str(assignment).split()).partition("=")
        value = value.strip()
        items.append(f"{key.strip()}={value if len(value) <= width else value[:width] + '...'}")
    return f"{name} (--set {', '.join(items)})" if items else name
