"""One progress display for runs (steps) and Monte Carlo studies (samples), on stderr.

On a terminal: a bar redrawn in place.  Elsewhere (a pipe, a batch job's log): one line
at the first unit done, then every tenth of the total or every 30 s, whichever comes
first, and a last line at the end; each says the units done, the rate and the time left.
"""
from __future__ import annotations

import math
import sys
import time as wallclock

__all__ = ["Progress"]

#: Seconds between two lines when the stream is not a terminal.
LINE_EVERY_S = 30.0
#: Fraction of the total between two lines when the stream is not a terminal.
LINE_EVERY_FRACTION = 0.1


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class Progress:
    """Progress of `total` units of work on `stream` (default stderr).

    total : units of work (steps, samples); enabled : None shows progress (a bar on a
    terminal, lines elsewhere), False shows nothing; unit : what is counted; done : units
    already done before this display (a resumed Monte Carlo); describe : a function
    returning extra text for each display (e.g. the model time), called only when shown.
    The time left is estimated from the rate since the first update (start-up such as
    compilation does not distort it), and from the time since the start at the first one.
    """

    def __init__(self, total: int, enabled: bool | None = None, stream=None,
                 unit: str = "steps", done: int = 0, describe=None):
        self.total, self.unit, self.done = total, unit, done
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled is not False
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.describe = describe
        self.start = wallclock.perf_counter()
        self.started_with = done
        self.first: tuple[float, int] | None = None     # (time, done) of the first update
        self.last = 0.0                                 # time of the last display
        self.next_line = done                           # units at which a line is due
        self.closed = False

    def _left(self, now: float, done: int) -> float:
        if self.first is not None and done > self.first[1] and now > self.first[0]:
            t0, d0 = self.first
        else:
            t0, d0 = self.start, self.started_with
        return (self.total - done) * (now - t0) / (done - d0) if done > d0 else math.nan

    def _rate(self, now: float, done: int) -> float:
        elapsed = now - self.start
        return (done - self.started_with) / elapsed if elapsed > 0 else math.nan

    def _text(self, now: float, done: int, note: str) -> str:
        extra = f", {self.describe()}" if self.describe is not None else ""
        pct = 100.0 * done / self.total if self.total else 100.0
        return (f"{done}/{self.total} {self.unit} ({pct:.0f}%){extra}{note}, "
                f"{self._rate(now, done):.3g} {self.unit}/s, "
                f"{_duration(now - self.start)} elapsed, "
                f"{_duration(self._left(now, done))} left")

    def update(self, done: int, note: str = "") -> None:
        """Show `done` of `total` units; `note` follows the count (e.g. ", 2 failed")."""
        self.done = done
        if not self.enabled:
            return
        now = wallclock.perf_counter()
        if self.tty:
            if now - self.last < 0.2 and done < self.total:
                return
            self._remember(now, done)
            frac = done / self.total if self.total else 1.0
            self.stream.write(f"\r[{'#' * int(30 * frac):<30}] {self._text(now, done, note)} ")
            self.stream.flush()
            return
        if done < self.next_line and now - self.last < LINE_EVERY_S:
            return
        self._remember(now, done)
        step = max(1, math.ceil(LINE_EVERY_FRACTION * self.total))
        self.next_line = (done // step + 1) * step
        self.stream.write(f"cellshape: {self._text(now, done, note)}\n")
        self.stream.flush()

    def _remember(self, now: float, done: int) -> None:
        if self.first is None:
            self.first = (now, done)
        self.last = now

    def close(self, note: str = "") -> None:
        """End the display; `note` (e.g. why the run stopped before its total) is shown."""
        if not self.enabled or self.closed:
            return
        self.closed = True
        now = wallclock.perf_counter()
        end = f" ({note})" if note else ""
        if self.tty:
            self.stream.write("\n")
            if note:
                self.stream.write(f"cellshape: {note}\n")
        else:
            self.stream.write(f"cellshape: done: {self.done}/{self.total} {self.unit} in "
                              f"{_duration(now - self.start)}{end}\n")
        self.stream.flush()
