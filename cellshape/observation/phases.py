"""Transit phases of a cell through a subnuclear barrier (Mak et al. 2013; docs/model.md s.6).

Thesis section 7.3.5.  The channel's first LC begins at ``x_start``, the barrier (SNB)
spans ``[s0, s1]`` and the second LC ends at ``x_end``.  From a sampled trajectory -
times t, centre x_c, front (largest node x) and rear (smallest node x) - the phases are

1. from the front entering the first LC (front >= x_start) until the front reaches s0;
2. from the front reaching s0 until the rear passes s1, unless phase 3 starts first;
3. from the first time, while the cell overlaps the SNB (front >= s0 and rear <= s1),
   that its centre falls back by more than ``tolerance`` behind its running maximum,
   until the rear passes s1;
4. from the rear passing s1 until the front reaches x_end or the run ends.

**Observation.**  The phases are detected on the transit *as observed*: with
``observe_every = tau`` (min; the scenario key ``phases.observe_every``) the centre,
front and rear are read at the fixed times ``t_0 + m tau`` (m = 0, 1, ...), the
trajectory linearly interpolated between the two time steps around each (an observation
time within 1e-9 tau of a step time takes that step's sample exactly), like the frames
of the experiment's time-lapse.  Everything below - events, fall-backs, labels - is then
defined on the observations, not on the time steps.  Why: the fall-back of phase 3 is a
running-maximum statistic of a path with a random walk (increment sigma_rw sqrt(dt) per
step, 0.26 um at dt = 0.07 against the 0.5 um tolerance), so read at every step it grows
as dt shrinks (the maximum of a Brownian path sampled every dt misses ~0.58 sigma
sqrt(dt)); read on a grid fixed in minutes it does not depend on dt.  When tau is a
multiple of dt the observations are step samples, whose random-walk part has the exact
distribution of the continuous path at those times for every dt, and only the O(dt)
error of the drift remains.  ``observe_every = None`` reads every step (the old
behaviour, dt-dependent); with ``observe_every == dt`` the labels are exactly those of
the per-step detection.  The default and its measurement: see
``cellshape.params.model.PhasesParams`` and validation/mak2013/convergence.py.

Decisions (the thesis leaves these open):

* **event times are the first observation time at which the condition holds** (no
  interpolation between observations), so every event is late by less than one
  observation interval.  "Reaches"
  and "passes" are ``>=``: front >= x_start, front >= s0, rear >= s1, front >= x_end.
* Events are first passages searched in order: each is looked for only at or after the
  previous one, so phases never overlap and a later re-crossing (a cell backing out of
  the SNB, say) does not reopen an earlier phase.
* The running maximum of the fall-back starts when the front first reaches s0 (the
  start of the overlap); fall-backs before that (phase 1) or after the rear passed s1
  (phase 4) never make phase 3.  Consequently phase 3 cannot start at the very sample
  the front reaches s0, and phase 2 is never of zero length when phase 3 occurs.
* A phase whose starting event never happened is ``None`` in ``intervals`` and
  ``durations`` (not 0.0), so absent phases are not mixed with short ones in statistics.
  A phase still running when the run ends is closed at the last sample time; see
  ``complete`` / ``last_phase`` to tell such censored durations apart.
* ``labels`` per sample: 0 before phase 1, 1-4 the phase, and 5 (:data:`EXITED`) from
  the sample at which the front reached x_end on (the transit is over).

None of these definitions looks ahead: an event is a first passage and the fall-back at
a sample depends on the samples up to it, so the label of a sample never changes when
later samples are added.  :class:`PhaseTracker` uses that to give the label of the
latest sample of a growing trajectory in O(1) a sample (the phase column written at each
output time of a run), equal to ``detect_phases(...).labels[-1]`` on the samples so far.

P(phase 3) can be recomputed for any tolerance from :func:`max_fallback` stored per run:
``phase3 == (max_fallback > tolerance)`` holds exactly (see :func:`phase3_probability`).
The trends of Fig 7.13 (where the cell is, its speed over a window) are in `trends`.

Units: um, min.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .stats import mc_error

__all__ = [
    "BEFORE",
    "EXITED",
    "PhaseTracker",
    "Phases",
    "detect_phases",
    "fallback_profile",
    "max_fallback",
    "observe",
    "phase3_probability",
]

#: Label of samples before the front entered the first LC.
BEFORE: int = 0
#: Label of samples from the front reaching x_end on (after phase 4).
EXITED: int = 5


@dataclass(frozen=True, eq=False)
class Phases:
    """Phases of one transit (see the module docstring for the definitions).

    Attributes
    ----------
    times : (n,) float array
        The observation times (min): the sample times, or the fixed grid of
        ``observe_every``.
    intervals : dict
        ``{"1": (start, end) | None, ..., "4": ...}`` times (min).
    durations : dict
        ``{"1": end - start | None, ...}`` (min); None for a phase that never started.
    phase3 : bool
        Whether the cell fell back by more than ``tolerance`` while in the SNB.
    labels : (n,) int array
        Per-observation phase: 0 before, 1-4, 5 after the front reached x_end.
    events : dict
        First-sample times (min) of "enter" (front >= x_start), "s0" (front >= s0),
        "phase3", "s1" (rear >= s1), "exit" (front >= x_end); None if not reached.
    max_fallback : float
        Largest fall-back of the centre behind its running maximum while in the SNB (um).
    tolerance : float
        The fall-back tolerance used (um).
    complete : bool
        The rear passed s1: phases 1-3 are closed and their durations final.
    exited : bool
        The front reached x_end: phase 4 is closed too.
    last_phase : int
        Label of the last sample (the phase the run ended in).
    """

    times: np.ndarray
    intervals: dict
    durations: dict
    phase3: bool
    labels: np.ndarray
    events: dict
    max_fallback: float
    tolerance: float
    complete: bool
    exited: bool
    last_phase: int


class _Grid:
    """Fixed observation times t_0 + m tau of a growing sampled trajectory (tau in min).

    :meth:`add` takes the next sample (t, values) and returns the observations (time,
    values) that fall in (t_previous, t]: the first sample is the observation at t_0,
    and an observation time within 1e-9 tau of t is taken at t with the sample itself
    (so with tau == dt the observations are the samples, bit for bit); the others are
    the linear interpolation between the previous sample and this one.  ``tau = None``:
    every sample is an observation.
    """

    __slots__ = ("tau", "eps", "t0", "m", "prev")

    def __init__(self, tau: float | None):
        if tau is not None and not (tau > 0.0 and np.isfinite(tau)):
            raise ValueError(f"observe_every must be a positive number of minutes or None, got {tau}")
        self.tau = None if tau is None else float(tau)
        self.eps = 0.0 if tau is None else 1e-9 * float(tau)
        self.t0 = None
        self.m = 0          # index of the next observation time
        self.prev = None    # previous sample (t, values)

    def add(self, t: float, values: tuple) -> list:
        if self.tau is None:
            return [(t, values)]
        out = []
        if self.t0 is None:
            self.t0, self.m = t, 1
            out.append((t, values))
        else:
            tp, vp = self.prev
            while True:
                tm = self.t0 + self.m * self.tau
                if tm > t + self.eps:
                    break
                if tm >= t - self.eps:
                    out.append((t, values))
                else:
                    w = (tm - tp) / (t - tp)
                    out.append((tm, tuple(a + w * (b - a) for a, b in zip(vp, values))))
                self.m += 1
        self.prev = (t, values)
        return out


def observe(t, *series, every: float | None):
    """The trajectory as observed every ``every`` minutes (see the module docstring).

    t : (n,) non-decreasing sample times (min); series : (n,) arrays (e.g. centre x,
    front, rear in um).  Returns (tau, *observed): the observation times t_0 + m every
    up to t[-1] (min) and each series linearly interpolated there.  ``every = None``
    returns the inputs unchanged.
    """
    t, *series = _as_series(t, *series)
    if every is None:
        return (t, *series)
    if np.any(np.diff(t) < 0.0):
        raise ValueError("observe: sample times t must be non-decreasing")
    grid = _Grid(every)
    times, values = [], []
    rows = np.column_stack(series).tolist() if series else [[]] * t.size
    for tk, row in zip(t.tolist(), rows):
        for tm, v in grid.add(tk, tuple(row)):
            times.append(tm)
            values.append(v)
    obs = np.asarray(values, dtype=float).reshape(len(times), len(series))
    return (np.asarray(times, dtype=float), *(obs[:, j].copy() for j in range(len(series))))


def _as_series(*arrays):
    out = [np.asarray(a, dtype=float) for a in arrays]
    n = out[0].shape
    for a in out:
        if a.ndim != 1 or a.shape != n:
            raise ValueError(
                f"phase detection needs 1-D series of equal length, got shapes "
                f"{[b.shape for b in out]}"
            )
    if n[0] == 0:
        raise ValueError("phase detection needs at least one sample")
    return out


def _first(mask: np.ndarray, start: int | None) -> int | None:
    """Index of the first True of ``mask`` at or after ``start`` (None if none/absent)."""
    if start is None or start >= mask.size:
        return None
    k = int(np.argmax(mask[start:]))
    return start + k if mask[start + k] else None


def _window(front, rear, s0, s1):
    """(i_s0, i_s1, overlap): first front >= s0, first rear >= s1 after it, overlap mask."""
    i_s0 = _first(front >= s0, 0)
    i_s1 = _first(rear >= s1, i_s0)
    overlap = (front >= s0) & (rear <= s1)
    return i_s0, i_s1, overlap


def _profile(centre_x, front, rear, s0, s1):
    i_s0, i_s1, overlap = _window(front, rear, s0, s1)
    fb = np.zeros_like(centre_x)
    if i_s0 is not None:
        stop = centre_x.size if i_s1 is None else i_s1
        seg = centre_x[i_s0:stop]
        back = np.maximum.accumulate(seg) - seg
        fb[i_s0:stop] = np.where(overlap[i_s0:stop], back, 0.0)
    return fb, i_s0, i_s1


def fallback_profile(centre_x, front, rear, *, s0: float, s1: float) -> np.ndarray:
    """Per-sample fall-back of the centre behind its running maximum while in the SNB.

    ``max(centre_x[i_s0:i]) - centre_x[i]`` for samples from the front first reaching
    ``s0`` until (excluding) the rear first passing ``s1`` at which the cell overlaps
    the SNB (front >= s0 and rear <= s1); 0 elsewhere.  Inputs (n,) in um; returns (n,) um.
    """
    centre_x, front, rear = _as_series(centre_x, front, rear)
    return _profile(centre_x, front, rear, float(s0), float(s1))[0]


def max_fallback(centre_x, front, rear, *, s0: float, s1: float, t=None,
                 observe_every: float | None = None) -> float:
    """Largest value of :func:`fallback_profile` (um); phase 3 <=> max_fallback > tolerance.

    With ``observe_every`` (min) the series are first observed at that interval
    (:func:`observe`; needs the sample times ``t``, min), as in :func:`detect_phases`.
    """
    if observe_every is not None:
        if t is None:
            raise ValueError("max_fallback: observe_every needs the sample times t")
        _, centre_x, front, rear = observe(t, centre_x, front, rear, every=observe_every)
    return float(np.max(fallback_profile(centre_x, front, rear, s0=s0, s1=s1)))


def phase3_probability(max_fallbacks, tolerances):
    """P(phase 3) and its Monte Carlo error sqrt(p (1-p) / n) for each tolerance.

    max_fallbacks : (n,) stored :func:`max_fallback` of n runs (um);
    tolerances : float or (k,) (um).  Returns (p, stderr), each shaped like ``tolerances``.
    """
    m = np.asarray(max_fallbacks, dtype=float).ravel()
    if m.size == 0:
        raise ValueError("phase3_probability needs at least one run")
    tol = np.asarray(tolerances, dtype=float)
    p = np.mean(m[:, None] > tol.reshape(1, -1), axis=0).reshape(tol.shape)
    return p, mc_error(p, m.size)


def detect_phases(t, centre_x, front, rear, *, x_start: float, s0: float, s1: float,
                  x_end: float, tolerance: float = 0.5,
                  observe_every: float | None = None) -> Phases:
    """Split one sampled transit into the phases of Mak et al. (docs/model.md section 6).

    Parameters
    ----------
    t : (n,) array
        Sample times (min), non-decreasing.
    centre_x, front, rear : (n,) arrays
        Cell centre x, largest and smallest node x (um).
    x_start, s0, s1, x_end : float
        Channel entrance, SNB start and end, channel exit (um); for a
        :class:`cellshape.geometry.channel.Channel` these are ``x_start``, ``snb_start``,
        ``snb_end``, ``x_end``.
    tolerance : float
        Fall-back tolerance for phase 3 (um, default 0.5; P(phase 3) is very sensitive
        to it - report it with every probability).
    observe_every : float or None
        Observation interval tau (min): the phases are detected on the trajectory
        observed at t_0 + m tau (:func:`observe`); None: at every sample.

    Returns
    -------
    Phases
        Its ``times`` are the observation times and ``labels`` are per observation.
    """
    t, centre_x, front, rear = _as_series(t, centre_x, front, rear)
    if np.any(np.diff(t) < 0.0):
        raise ValueError("detect_phases: sample times t must be non-decreasing")
    t, centre_x, front, rear = observe(t, centre_x, front, rear, every=observe_every)
    if not x_start <= s0 < s1 <= x_end:
        raise ValueError(
            f"detect_phases: need x_start <= s0 < s1 <= x_end, got {x_start}, {s0}, {s1}, {x_end}"
        )
    if tolerance < 0.0:
        raise ValueError(f"detect_phases: tolerance must be >= 0, got {tolerance}")

    n = t.size
    fb, i_s0, i_s1 = _profile(centre_x, front, rear, float(s0), float(s1))
    i_enter = _first(front >= x_start, 0)  # <= i_s0, as s0 >= x_start
    i_p3 = _first(fb > tolerance, i_s0)
    i_exit = _first(front >= x_end, i_s1)

    idx = np.arange(n)
    labels = np.zeros(n, dtype=int)
    for label, i in ((1, i_enter), (2, i_s0), (3, i_p3), (4, i_s1), (EXITED, i_exit)):
        if i is not None:
            labels[idx >= i] = label

    def time(i):
        return None if i is None else float(t[i])

    ends = {"1": i_s0, "2": i_p3 if i_p3 is not None else i_s1, "3": i_s1, "4": i_exit}
    starts = {"1": i_enter, "2": i_s0, "3": i_p3, "4": i_s1}
    intervals, durations = {}, {}
    for key, i0 in starts.items():
        if i0 is None:
            intervals[key] = durations[key] = None
            continue
        i1 = ends[key]
        t1 = float(t[-1]) if i1 is None else float(t[i1])
        intervals[key] = (float(t[i0]), t1)
        durations[key] = t1 - float(t[i0])

    return Phases(
        times=t,
        intervals=intervals,
        durations=durations,
        phase3=i_p3 is not None,
        labels=labels,
        events={"enter": time(i_enter), "s0": time(i_s0), "phase3": time(i_p3),
                "s1": time(i_s1), "exit": time(i_exit)},
        max_fallback=float(np.max(fb)),
        tolerance=float(tolerance),
        complete=i_s1 is not None,
        exited=i_exit is not None,
        last_phase=int(labels[-1]),
    )


class PhaseTracker:
    """The phase of the latest sample of a growing transit, updated one sample at a time.

    After samples ``0 .. n-1`` were given to :meth:`update` in order, :attr:`label` is
    ``detect_phases(t[:n], centre_x[:n], front[:n], rear[:n], ...).labels[-1]``,
    :attr:`max_fallback` its ``max_fallback`` and :attr:`phase3` its ``phase3`` (same
    arguments, same floating-point comparisons; docs/model.md section 6), at O(1) cost a sample
    instead of detect_phases' O(n) a call.  The running maximum of the centre and the
    first-passage indices are the state carried from sample to sample.

    Parameters are those of :func:`detect_phases`: x_start, s0, s1, x_end (um),
    tolerance (um) and observe_every (min).  With ``observe_every`` the samples given
    to :meth:`update` (the time steps) are observed on its fixed grid as in
    detect_phases, :attr:`n` counts observations and :attr:`label` is the label of the
    latest observation at or before the latest sample.
    """

    __slots__ = ("x_start", "s0", "s1", "x_end", "tolerance", "n", "max_fallback",
                 "_t_last", "_enter", "_s0", "_p3", "_s1", "_exit", "_run_max", "_grid", "front", "samples")

    def __init__(self, *, x_start: float, s0: float, s1: float, x_end: float,
                 tolerance: float = 0.5, observe_every: float | None = None):
        if not x_start <= s0 < s1 <= x_end:
            raise ValueError(
                f"PhaseTracker: need x_start <= s0 < s1 <= x_end, got {x_start}, {s0}, {s1}, {x_end}"
            )
        if tolerance < 0.0:
            raise ValueError(f"PhaseTracker: tolerance must be >= 0, got {tolerance}")
        self.x_start, self.s0, self.s1, self.x_end = (float(x_start), float(s0), float(s1),
                                                      float(x_end))
        self.tolerance = float(tolerance)
        #: number of samples seen
        self.n = 0
        #: largest fall-back in the SNB so far (um), as detect_phases' ``max_fallback``
        self.max_fallback = 0.0
        self._t_last = None
        # first-passage sample indices (None: not yet)
        self._enter = self._s0 = self._p3 = self._s1 = self._exit = None
        self._run_max = 0.0
        self._grid = _Grid(observe_every)
        #: samples given to :meth:`update` (time steps; n counts observations)
        self.samples = 0
        #: front (largest node x, um) at the latest observation; NaN before the first
        self.front = float("nan")

    def update(self, t: float, centre_x: float, front: float, rear: float) -> int:
        """Add the next sample (min, um, um, um) and return the current label (0-5)."""
        t, cx, front, rear = float(t), float(centre_x), float(front), float(rear)
        if self._t_last is not None and t < self._t_last:
            raise ValueError("PhaseTracker: sample times t must be non-decreasing")
        self._t_last = t
        self.samples += 1
        for _, (ox, of, orr) in self._grid.add(t, (cx, front, rear)):
            self._observe(ox, of, orr)
        return self.label if self.n else BEFORE

    @property
    def exited(self) -> bool:
        """Whether the front has been observed at or beyond x_end after phase 4 began."""
        return self._exit is not None

    @property
    def reached_s0(self) -> bool:
        """Whether the front has been observed at or beyond s0 (phase 2 began)."""
        return self._s0 is not None

    @property
    def complete(self) -> bool:
        """Whether the rear has been observed past s1 (the barrier is passed: phase 4)."""
        return self._s1 is not None

    def _observe(self, cx: float, front: float, rear: float) -> None:
        self.front = front
        k = self.n
        self.n = k + 1
        if self._enter is None and front >= self.x_start:
            self._enter = k
        if self._s0 is None and front >= self.s0:
            self._s0 = k
            self._run_max = cx
        if self._s0 is not None and self._s1 is None:
            if rear >= self.s1:
                self._s1 = k
            else:
                # numpy's maximum.accumulate from the s0 sample on (a NaN stays NaN)
                m = self._run_max
                if k > self._s0:
                    if m != m or cx != cx:
                        m = float("nan")
                    elif cx > m:
                        m = cx
                    self._run_max = m
                fb = m - cx if (front >= self.s0 and rear <= self.s1) else 0.0
                mf = self.max_fallback
                if fb != fb or mf != mf:
                    self.max_fallback = float("nan")
                elif fb > mf:
                    self.max_fallback = fb
                if self._p3 is None and fb > self.tolerance:
                    self._p3 = k
        if self._s1 is not None and self._exit is None and front >= self.x_end:
            self._exit = k

    @property
    def label(self) -> int:
        """Phase of the latest sample: 0 before, 1-4, :data:`EXITED` (5) after the exit."""
        if self.n == 0:
            raise ValueError("PhaseTracker: no sample yet")
        if self._exit is not None:
            return EXITED
        if self._s1 is not None:
            return 4
        if self._p3 is not None:
            return 3
        if self._s0 is not None:
            return 2
        return 1 if self._enter is not None else BEFORE

    @property
    def phase3(self) -> bool:
        """Whether phase 3 has started (the centre fell back by more than tolerance)."""
        return self._p3 is not None
