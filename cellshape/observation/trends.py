"""The trends of a transit along a channel (thesis Fig 7.13).

:func:`sections` says per sample whether the cell is wholly in the first LC, overlapping
the SNB or wholly in the second LC (the geometry of `phases.detect_phases`), and
:func:`window_speed` gives the centre speed over a time window (the per-step speed is
random-walk noise).  Units: um, min.
"""
from __future__ import annotations

import numpy as np

from .phases import _as_series

__all__ = ["sections", "window_speed"]


def sections(front, rear, *, x_start: float, s0: float, s1: float, x_end: float) -> dict:
    """Where the cell is along the channel, per sample (for Fig 7.13's trends).

    front, rear : (n,) largest and smallest node x (um); the channel geometry as in
    :func:`detect_phases`.  Returns boolean (n,) masks:

    * ``"lc1"``: wholly inside the first LC, x_start <= rear and front <= s0;
    * ``"snb"``: overlapping the barrier, front >= s0 and rear <= s1 (phases 2-3);
    * ``"lc2"``: wholly inside the second LC, s1 <= rear and front <= x_end;
    * ``"lc"``: ``lc1 | lc2``.
    """
    front, rear = _as_series(front, rear)
    out = {"lc1": (rear >= x_start) & (front <= s0),
           "snb": (front >= s0) & (rear <= s1),
           "lc2": (rear >= s1) & (front <= x_end)}
    out["lc"] = out["lc1"] | out["lc2"]
    return out


def window_speed(t, xy, window: float) -> np.ndarray:
    """Centre speed over a centred time window, |x(t + w/2) - x(t - w/2)| / w (um/min).

    The per-step speed of a cell with a random walk is dominated by the Wiener increment
    (sigma_rw / sqrt(dt) ~ 3.8 um/min per component for sigma_rw = 1, dt = 0.07); a
    window of w minutes reduces that to sigma_rw / sqrt(w).  t : (n,) uniformly spaced
    sample times (min); xy : (n, 2) or (n,) centre positions (um); window (min), at
    least one sample interval.  Samples closer than w/2 to either end are NaN.
    """
    t = np.asarray(t, dtype=float)
    xy = np.asarray(xy, dtype=float)
    if xy.ndim == 1:
        xy = xy[:, None]
    if t.ndim != 1 or xy.shape[0] != t.size:
        raise ValueError(f"window_speed needs t (n,) and xy (n, k), got {t.shape}, {xy.shape}")
    out = np.full(t.size, np.nan)
    if t.size < 2:
        return out
    dt = (t[-1] - t[0]) / (t.size - 1)
    half = int(round(0.5 * window / dt))
    if half < 1:
        raise ValueError(f"window_speed: window {window} shorter than two samples (dt = {dt:g})")
    if t.size > 2 * half:
        disp = np.linalg.norm(xy[2 * half:] - xy[:-2 * half], axis=1)
        out[half:-half] = disp / (t[2 * half:] - t[:-2 * half])
    return out
