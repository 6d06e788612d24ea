"""A simulation's trajectory and transit phases, observed from outside the time loop.

A :class:`TransitObserver` is created beside a `simulation.Simulation` and told the state
once before the first step and after every step, ``observer.collect(sim)`` (as Mesa's
``DataCollector.collect(model)``).  It keeps the per-step trajectory ``track`` (t, centre
x, y, front = largest node x, rear = smallest node x; um, min) and, with a channel, one
`phases.PhaseTracker` per cell and barrier fed from it, from which it answers the
queries of a run: the phases so far (docs/model.md 6), the phase label and barrier at
the current step, whether every cell has left the channel (the ``channel.stop_at_exit``
rule), the largest fall-back and the barriers passed (``passages``, the count the
passage memory of ``cell_defaults.softening_per_passage`` reads).  The wound's area
ratio is :func:`wound_area_ratio`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..geometry import polygon as geometry
from .phases import PhaseTracker, Phases, detect_phases

if TYPE_CHECKING:
    from ..geometry.channel import Channel
    from ..simulation.loop import Simulation

__all__ = ["TransitObserver", "barrier_stretches", "wound_area_ratio"]


def barrier_stretches(ch: "Channel") -> list[tuple[float, float, float, float]]:
    """Per barrier b (`channel.Channel.barriers`, entrance to exit) the geometry of its
    phases (um): (x_from, s0, s1, x_to), x_from the start of the LC before it (x_start
    for b = 0, else barrier b-1's s1) and x_to the end of the LC after it (barrier
    b+1's s0, x_end for the last).  With one barrier: (x_start, s0, s1, x_end)."""
    spans = ch.barriers
    out = []
    for b, (s0, s1) in enumerate(spans):
        x_from = ch.x_start if b == 0 else spans[b - 1][1]
        x_to = ch.x_end if b == len(spans) - 1 else spans[b + 1][0]
        out.append((x_from, s0, s1, x_to))
    return out


def wound_area_ratio(sim: "Simulation") -> float | None:
    """The wound's area over its initial area (1), or None without a wound."""
    if sim.wound is None:
        return None
    return float(geometry.area(sim.wound)) / sim.wound_area_initial


class TransitObserver:
    """The trajectory of a simulation's cells and their transit phases (module docstring).

    ``collect(sim)`` must be called at step 0 (before the first step) and after every
    step; the first call sizes the record for ``sim.n_steps`` steps.
    """

    def __init__(self) -> None:
        #: per step and cell: t, centre x, centre y, front, rear (min, um); NaN not yet
        self.track: np.ndarray | None = None
        #: the last step collected (-1: none)
        self.step_index = -1
        self.channel: "Channel | None" = None
        self._phases = None               # the scenario's `phases` (tolerance, observe_every)
        self._stop_at_exit = False
        self._trackers: list[list[PhaseTracker]] = []   # per cell, fed lazily (`trackers`)

    # ---------------------------------------------------------------- collecting
    def collect(self, sim: "Simulation") -> None:
        """Record the step's trajectory row of every cell (once a step; again at the same
        step it does nothing)."""
        k = sim.step_index
        if self.track is None:
            if k != 0:
                raise ValueError("TransitObserver.collect: the first call must be at step 0")
            s = sim.scenario
            self.track = np.full((sim.n_steps + 1, len(sim.cells), 5), np.nan)
            self.channel = sim.channel
            self._phases = s.phases
            self._stop_at_exit = s.channel is not None and s.channel.stop_at_exit
        elif k == self.step_index:
            return
        elif k != self.step_index + 1:
            raise ValueError(f"TransitObserver.collect: step {k} after step {self.step_index} "
                             "(collect after every step)")
        row = self.track[k]
        if k == 0:
            for i, cell in enumerate(sim.cells):
                x = cell.nodes
                row[i, 0] = sim.t
                row[i, 1:3] = x.sum(axis=0) / x.shape[0]   # the centre (node mean)
                row[i, 3] = x[:, 0].max()
                row[i, 4] = x[:, 0].min()
        else:
            for i, cell in enumerate(sim.cells):
                x0, _, x1, _, _, cx, cy = geometry.extent(cell.nodes)
                row[i] = (sim.t, cx, cy, x1, x0)
        self.step_index = k

    # ---------------------------------------------------------------- queries
    def barrier_stretches(self) -> list[tuple[float, float, float, float]]:
        """The channel's `barrier_stretches`."""
        return barrier_stretches(self.channel)

    def barrier_phases(self, i: int = 0) -> list[Phases] | None:
        """Transit phases of cell i so far as observed, one `phases.Phases` per barrier
        (docs/model.md 6: each barrier's phases 1-4 on its stretch `barrier_stretches`),
        or None without a channel."""
        if self.channel is None:
            return None
        tr = self.track[: self.step_index + 1, i]
        ph = self._phases
        return [detect_phases(tr[:, 0], tr[:, 1], tr[:, 3], tr[:, 4], x_start=a, s0=s0, s1=s1,
                              x_end=z, tolerance=ph.tolerance, observe_every=ph.observe_every)
                for a, s0, s1, z in self.barrier_stretches()]

    def phases(self, i: int = 0) -> Phases | None:
        """Transit phases of cell i at barrier 0 so far as observed (docs/model.md 6), or
        None without a channel (with one barrier: the whole channel's)."""
        if self.channel is None:
            return None
        return self.barrier_phases(i)[0]

    def trackers(self, i: int = 0, upto: int | None = None) -> list[PhaseTracker]:
        """Cell i's `phases.PhaseTracker` per barrier (channel only) fed the trajectory up
        to the last collected step (or to step `upto`, collected): barrier b's ``label``
        is ``barrier_phases(i)[b].labels[-1]``."""
        ph = self._phases
        while len(self._trackers) < self.track.shape[1]:
            self._trackers.append([PhaseTracker(x_start=a, s0=s0, s1=s1, x_end=z,
                                                tolerance=ph.tolerance,
                                                observe_every=ph.observe_every)
                                   for a, s0, s1, z in self.barrier_stretches()])
        mine = self._trackers[i]
        last = self.step_index if upto is None else upto
        if last > self.step_index:
            raise ValueError(f"TransitObserver: step {last} is not collected yet "
                             f"(last: {self.step_index})")
        if mine[0].samples <= last:        # rows not fed yet (none when asked again)
            for t, cx, _, front, rear in self.track[mine[0].samples: last + 1, i].tolist():
                for tracker in mine:
                    tracker.update(t, cx, front, rear)
        return mine

    def tracker(self, i: int = 0) -> PhaseTracker:
        """Cell i's barrier-0 `phases.PhaseTracker` (`trackers`): its ``label`` is
        ``phases(i).labels[-1]`` and ``front`` the latest observed front."""
        return self.trackers(i)[0]

    def current_barrier(self, i: int = 0) -> tuple[int, int]:
        """(b, label): the barrier whose phases cell i is in - the last one whose s0 its
        front has reached (0 before the first) - and its phase label there (0-5).  With
        one barrier: (0, ``phases(i).labels[-1]``)."""
        mine = self.trackers(i)
        b = 0
        for k, tracker in enumerate(mine):
            if tracker.reached_s0:
                b = k
        return b, mine[b].label

    def transit_done(self) -> bool:
        """True once every cell's front has been observed at the channel exit (at an
        observation time of ``phases.observe_every``; at this step if that is None)."""
        if self.channel is None:
            return False
        x_end = self.channel.x_end
        return all(self.tracker(i).front >= x_end for i in range(self.track.shape[1]))

    def stop(self) -> bool:
        """The run's stopping rule: ``channel.stop_at_exit`` and `transit_done`."""
        return self._stop_at_exit and self.transit_done()

    def max_fallback(self, i: int = 0) -> float:
        """Cell i's largest observed fall-back in the SNB so far (um; `phases.max_fallback`)."""
        return self.tracker(i).max_fallback

    def passages(self, i: int, upto: int | None = None) -> int:
        """The barriers whose end cell i's rear has been observed past
        (`phases.PhaseTracker.complete`) on the trajectory up to step `upto` (collected;
        default the last collected step); 0 without a channel."""
        if self.channel is None:
            return 0
        return sum(t.complete for t in self.trackers(i, upto=upto))
