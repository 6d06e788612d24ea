"""One progress bar for runs (steps) and Monte Carlo studies (samples), on stderr."""
from __future__ import annotations

import sys
import time as wallclock

__all__ = ["Progress"]


class Progress:
    """A one-line progress bar on a terminal; silent when the stream is not a TTY.

    total : units of work (steps, samples); enabled : None follows ``stream.isatty()``;
    unit : what is counted; done : units already done before this bar (a resumed Monte
    Carlo).  The time left is estimated from the rate since the first update, so that
    start-up (compilation, starting workers) does not distort it.
    """

    def __init__(self, total: int, enabled: bool | None = None, stream=None,
                 unit: str = "steps", done: int = 0):
        self.total, self.unit, self.done = total, unit, done
        self.stream = sys.stderr if stream is None else stream
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.start = wallclock.perf_counter()
        self.first: tuple[float, int] | None = None     # (time, done) of the first update
        self.last = 0.0

    def update(self, done: int, note: str = "") -> None:
        """Show `done` of `total` units; `note` follows the count (e.g. ", 2 failed")."""
        self.done = done
        if not self.enabled:
            return
        now = wallclock.perf_counter()
        if self.first is None:
            self.first = (now, done)
        if now - self.last < 0.2 and done < self.total:
            return
        self.last = now
        elapsed = now - self.start
        t0, d0 = self.first
        left = (self.total - done) * (now - t0) / (done - d0) if done > d0 else float("nan")
        frac = done / self.total if self.total else 1.0
        self.stream.write(f"\r[{'#' * int(30 * frac):<30}] {done}/{self.total} {self.unit}"
                          f"{note}  {elapsed:6.1f}s  eta {left:6.1f}s ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
