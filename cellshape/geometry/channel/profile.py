"""The channel's width profile w(x) (:class:`Channel`) and the point queries on it:
which nodes touch a wall, the wall normal, clamping into the free region.

Units: um.  See :mod:`cellshape.geometry.channel` for the wall rule.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ...params import model as _params
from ...support.tolerances import WALL_CONTACT_TOL

#: kPa per model stress unit: 1 kg/(um min^2) = 1 kg / (1e-6 m * 3600 s^2) = 277.78 Pa.
KPA_PER_STRESS_UNIT: float = 1.0 / (1.0e-6 * 3600.0) / 1000.0

def _d(key: str) -> float:
    """The scenario schema's default of channel key `key` (stated there once)."""
    return _params.default(_params.ChannelParams, key)


_SNB_FIELDS = ("lc_width", "snb_width", "snb_length", "lc_length_before", "lc_length_after")


@dataclass(frozen=True)
class Channel:
    """A straight channel along +x with a piecewise-linear width profile w(x).

    Default: the SNB10 device of Mak et al. 2013 as used in thesis section 7.3.5 -
    LC (``lc_length_before``) + SNB (``snb_length`` x ``snb_width``) + LC
    (``lc_length_after``), all ``lc_width`` wide.  The thesis does not state the LC
    lengths; the defaults here are 40 um before and 40 um after the barrier (a choice
    of this project, long enough for a R = 9 um cell to be fully inside an LC before
    and after the SNB).  The defaults are the scenario schema's (``channel``;
    :func:`cellshape.params.model.default`), stated there once.  The SNB keys are the
    shorthand of the three sections ``(lc_length_before, lc_width), (snb_length,
    snb_width), (lc_length_after, lc_width)``: the same edges and widths, bit for bit.

    Parameters
    ----------
    x_start : float
        x of the channel entrance (um); for x < x_start is the reservoir (no walls).
    y_axis : float
        y of the channel's centre line (um).
    lc_width, snb_width : float
        Widths (um) of the large channel and of the subnuclear barrier.
    snb_length : float
        Barrier length (um) (10 for SNB10, 30 for SNB30, ...).
    lc_length_before, lc_length_after : float
        Lengths (um) of the LCs before and after the barrier (defaults 40, 40: not in the
        thesis, chosen here).
    sections : sequence of (length, width) or (length, width, width_end), optional
        A general profile, entrance to exit (um).  A section of three numbers tapers
        linearly from ``width`` at its start to ``width_end`` at its end (sloped walls).
        When given it *replaces* the SNB dimensions above, which must then be left at
        their defaults.

    Width convention at a section boundary: w takes the smaller of the two one-sided
    values (the narrow side is closed, e.g. the SNB is [s_0, s_1]), and the channel
    itself is the closed interval [x_start, x_end]; outside it w = inf.

    Barriers (:attr:`barriers`): every narrowing is a barrier - a maximal run of
    consecutive sections narrower somewhere than the channel's widest width (its LC),
    tapers included.  A channel of one width has its first section as its barrier.
    ``snb_start``/``snb_end`` are barrier 0's span.
    """

    x_start: float
    y_axis: float
    lc_width: float = _d("lc_width")
    snb_width: float = _d("snb_width")
    snb_length: float = _d("snb_length")
    lc_length_before: float = _d("lc_length_before")
    lc_length_after: float = _d("lc_length_after")
    sections: tuple[tuple[float, ...], ...] | None = None
    _edges: np.ndarray = field(init=False, repr=False, compare=False)
    _widths: np.ndarray = field(init=False, repr=False, compare=False)
    _widths_end: np.ndarray = field(init=False, repr=False, compare=False)
    _half_pad: np.ndarray = field(init=False, repr=False, compare=False)
    _half_pad_end: np.ndarray = field(init=False, repr=False, compare=False)
    _barriers: tuple[tuple[float, float], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.sections is None:
            secs = (
                (float(self.lc_length_before), float(self.lc_width)),
                (float(self.snb_length), float(self.snb_width)),
                (float(self.lc_length_after), float(self.lc_width)),
            )
        else:
            defaults = {f.name: f.default for f in fields(self) if f.name in _SNB_FIELDS}
            changed = [k for k, v in defaults.items() if getattr(self, k) != v]
            if changed:
                raise ValueError(
                    "Channel: pass either `sections` or the SNB dimensions, not both "
                    f"(also given: {', '.join(changed)})"
                )
            secs = []
            for sec in self.sections:
                sec = tuple(float(v) for v in sec)
                if len(sec) not in (2, 3):
                    raise ValueError("Channel: a section is (length, width) or (length, width, "
                                     f"width_end), got {sec}")
                secs.append(sec)
            secs = tuple(secs)
            if not secs:
                raise ValueError("Channel: `sections` must hold at least one (length, width)")
        lengths = np.array([s[0] for s in secs])
        widths = np.array([s[1] for s in secs])
        widths_end = np.array([s[2] if len(s) == 3 else s[1] for s in secs])
        if np.any(~np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError(f"Channel: section lengths must be finite and > 0, got {lengths}")
        for w in (widths, widths_end):
            if np.any(~np.isfinite(w)) or np.any(w <= 0):
                raise ValueError(f"Channel: section widths must be finite and > 0, got {w}")
        edges = float(self.x_start) + np.concatenate([[0.0], np.cumsum(lengths)])
        if self.sections is not None:
            object.__setattr__(self, "sections", secs)  # normalise lists to tuples
        object.__setattr__(self, "_edges", edges)
        object.__setattr__(self, "_widths", widths)
        object.__setattr__(self, "_widths_end", widths_end)
        # half widths at each section's start and end, padded with inf for the reservoir
        # and the outlet (see `half_width`)
        object.__setattr__(self, "_half_pad", 0.5 * np.concatenate([[np.inf], widths, [np.inf]]))
        object.__setattr__(self, "_half_pad_end",
                           0.5 * np.concatenate([[np.inf], widths_end, [np.inf]]))
        object.__setattr__(self, "_barriers", _find_barriers(edges, widths, widths_end))

    # ----------------------------------------------------------------- constructors
    @classmethod
    def snb(cls, length: float = _d("snb_length"), *, x_start: float = 0.0, y_axis: float = 0.0,
            **kwargs) -> "Channel":
        """LC + SNB of the given ``length`` (um) + LC: SNB10, SNB30, SNB50 ..."""
        return cls(x_start=x_start, y_axis=y_axis, snb_length=length, **kwargs)

    @classmethod
    def periodic(cls, n_barriers: int, *, x_start: float = 0.0, y_axis: float = 0.0,
                 lc_length: float = _d("lc_length_before"), snb_length: float = _d("snb_length"),
                 lc_width: float = _d("lc_width"), snb_width: float = _d("snb_width")) -> "Channel":
        """A periodic device LC, (SNB, LC) x n_barriers, as in Mak et al.'s chips (um)."""
        if n_barriers < 1:
            raise ValueError(f"Channel.periodic: n_barriers must be >= 1, got {n_barriers}")
        secs = [(lc_length, lc_width)] + [(snb_length, snb_width), (lc_length, lc_width)] * n_barriers
        return cls(x_start=x_start, y_axis=y_axis, sections=tuple(secs))

    # ----------------------------------------------------------------- geometry
    @property
    def profile(self) -> tuple[tuple[float, ...], ...]:
        """The width profile as sections (um), entrance to exit: (length, width), or
        (length, width, width_end) for a tapered section."""
        out = []
        for length, w0, w1 in zip(np.diff(self._edges).tolist(), self._widths.tolist(),
                                  self._widths_end.tolist()):
            out.append((length, w0) if w0 == w1 else (length, w0, w1))
        return tuple(out)

    @property
    def edges(self) -> np.ndarray:
        """Section boundaries x (um), shape (n_sections + 1,), from x_start to x_end."""
        return self._edges.copy()

    @property
    def widths(self) -> np.ndarray:
        """Section widths at each section's start (um), shape (n_sections,)."""
        return self._widths.copy()

    @property
    def widths_end(self) -> np.ndarray:
        """Section widths at each section's end (um), shape (n_sections,); equal to
        :attr:`widths` except in tapered sections."""
        return self._widths_end.copy()

    @property
    def tapered(self) -> bool:
        """Whether any section tapers (has sloped walls)."""
        return bool(np.any(self._widths != self._widths_end))

    @property
    def x_end(self) -> float:
        """x of the channel exit (um)."""
        return float(self._edges[-1])

    @property
    def length(self) -> float:
        """Total channel length (um)."""
        return float(self._edges[-1] - self._edges[0])

    @property
    def barriers(self) -> tuple[tuple[float, float], ...]:
        """The barriers' spans (s0, s1) (um), entrance to exit (class docstring)."""
        return self._barriers

    @property
    def snb_start(self) -> float:
        """s_0: x where barrier 0 begins (um)."""
        return float(self._barriers[0][0])

    @property
    def snb_end(self) -> float:
        """s_1: x where barrier 0 ends (um)."""
        return float(self._barriers[0][1])

    def contains(self, x) -> np.ndarray:
        """True where the x-coordinate lies in the channel, x_start <= x <= x_end."""
        x = np.asarray(x, dtype=float)
        return (x >= self._edges[0]) & (x <= self._edges[-1])

    def width(self, x) -> np.ndarray:
        """Channel width w(x) (um) at x-coordinates ``x`` (any shape); inf outside.

        At a section boundary the smaller one-sided width applies (closed narrow sections).
        """
        w = self._at(x, np.concatenate([[np.inf], self._widths, [np.inf]]),
                     np.concatenate([[np.inf], self._widths_end, [np.inf]]))
        return w if w.ndim else float(w)

    def half_width(self, x) -> np.ndarray:
        """w(x)/2 (um); inf outside the channel.  The arithmetic of the kernels'
        ``_half_width_at`` (cellshape.geometry.channel.kernels)."""
        w = self._at(x, self._half_pad, self._half_pad_end)
        return w if w.ndim else float(w)

    def _at(self, x, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """min of the two one-sided values of the padded profile (start, end) at x."""
        x = np.asarray(x, dtype=float)
        e = self._edges
        right = np.searchsorted(e, x, side="right")  # section [e_i, e_i+1)
        left = np.searchsorted(e, x, side="left")    # section (e_i, e_i+1]
        return np.minimum(self._piece(right, x, start, end), self._piece(left, x, start, end))

    def _piece(self, p, x, start, end):
        """Value of padded section p at x: start[p] + (end[p] - start[p]) t, t the
        fraction of the section (0 at its start, 1 at its end; clipped to the ends)."""
        a, b = start[p], end[p]
        if not self.tapered:
            return a
        e = self._edges
        lo = np.concatenate([[-np.inf], e])[p]
        hi = np.concatenate([e, [np.inf]])[p]
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (x - lo) / (hi - lo)
            mid = a + (b - a) * t
        return np.where(a == b, a, np.where(t <= 0.0, a, np.where(t >= 1.0, b, mid)))


def _find_barriers(edges: np.ndarray, widths: np.ndarray,
                   widths_end: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Maximal runs of sections whose narrowest width is below the widest width (um)."""
    narrow = np.minimum(widths, widths_end) < max(widths.max(), widths_end.max())
    spans = []
    i, n = 0, widths.size
    while i < n:
        if narrow[i]:
            j = i
            while j + 1 < n and narrow[j + 1]:
                j += 1
            spans.append((float(edges[i]), float(edges[j + 1])))
            i = j + 1
        else:
            i += 1
    if not spans:
        spans.append((float(edges[0]), float(edges[1])))
    return tuple(spans)


# --------------------------------------------------------------------------- walls
def _norm(t: np.ndarray) -> np.ndarray:
    """Row norms of (n, 2) vectors (``np.linalg.norm(t, axis=1)``, same arithmetic)."""
    return np.sqrt(t[:, 0] * t[:, 0] + t[:, 1] * t[:, 1])


def _points(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"expected node positions of shape (n, 2), got {x.shape}")
    return x


def in_contact(channel: Channel, x, tol: float = WALL_CONTACT_TOL) -> np.ndarray:
    """Nodes touching a wall: in the channel and ``|y - y_axis| >= w(x)/2 - tol``.

    x : (n, 2) node positions (um); tol (um).  Returns bool (n,).  Nodes in the reservoir
    or past the exit never touch (no walls there).
    """
    x = _points(x)
    return _in_contact(channel, x[:, 0], x[:, 1], tol)


def _in_contact(channel: Channel, x: np.ndarray, y: np.ndarray, tol: float) -> np.ndarray:
    # outside [x_start, x_end] the half width is inf, so the comparison is False there:
    # the channel test is implied
    return np.abs(y - channel.y_axis) >= channel.half_width(x) - tol


def wall_normal(channel: Channel, x) -> np.ndarray:
    """Outward obstacle normal n_ob (Eq 7.13) of the nearer wall: +e_y above the axis,
    -e_y below (on the axis, +e_y), also on a sloped (tapered) wall: the squeeze rule
    (:mod:`cellshape.geometry.channel`).  x : (n, 2) um.  Returns (n, 2)."""
    x = _points(x)
    n = np.zeros_like(x)
    n[:, 1] = np.where(x[:, 1] >= channel.y_axis, 1.0, -1.0)
    return n


def clamp(channel: Channel, x) -> np.ndarray:
    """Put nodes that lie inside a wall back on it: for nodes in the channel,
    y <- clip(y, y_axis - w(x)/2, y_axis + w(x)/2).  x : (n, 2) um.  Returns a copy."""
    x = _points(x).copy()
    hw = channel.half_width(x[:, 0])
    inside = channel.contains(x[:, 0])
    y = np.clip(x[:, 1], channel.y_axis - hw, channel.y_axis + hw)
    x[:, 1] = np.where(inside, y, x[:, 1])
    return x
