"""A custom channel profile and its transit: a funnel into a subnuclear barrier.

Replaces the SNB10 shorthand of the shipped ``microtube_snb10`` scenario by a list of
segments, entrance to exit (um): a large channel, a linear taper from 15 um to 3.3 um, a
3.3 um barrier, a taper back to 15 um and a large channel. The walls follow the tapers,
the source placed ``at: channel_exit`` follows the exit, and the whole profile counts as
one barrier with its own transit phases 1-4 (docs/model.md section 6). Prints the
phases the cell went through and their durations (min).

Writes ``funnel/`` (the run directory: timeseries.csv, summary.json, transit.png, ...).
With CELLSHAPE_EXAMPLE_SHORT=1 it runs 1 min of model time (the cell has not reached the
barrier yet) instead of the whole transit.

    python3 examples/custom_channel.py
"""
import os

import cellshape

WRITES = ("funnel/timeseries.csv", "funnel/summary.json", "funnel/scenario.yaml")

SHORT = os.environ.get("CELLSHAPE_EXAMPLE_SHORT") == "1"

FUNNEL = [
    {"length": 30, "width": 15},
    {"length": 15, "width": 15, "width_end": 3.3},     # taper in
    {"length": 10, "width": 3.3},                      # the barrier
    {"length": 15, "width": 3.3, "width_end": 15},     # taper out
    {"length": 30, "width": 15},
]


def main() -> None:
    s = cellshape.load("microtube_snb10", ["time.t_end=1"] if SHORT else [])
    s = s.with_(**{"channel.segments": FUNNEL})
    print(f"channel from x = {s.channel.x_start:g} to {s.channel.x_end:g} um, "
          f"narrowest {min(min(sec[1:]) for sec in s.channel.sections()):g} um")
    r = cellshape.run(s, out="funnel", gif=False, plots=not SHORT)
    summary = r.summary
    print("status:", r.status, "| t reached:", summary["t_end"], "min")
    for barrier in summary.get("barriers") or []:
        print(f"barrier {barrier['barrier']}: x {barrier['s0']:g}-{barrier['s1']:g} um, "
              f"phase 3: {barrier['phase3']}, durations (min): "
              f"{ {p: d if d is None else round(d, 2) for p, d in barrier['phase_durations'].items()} }")
    ts = r.timeseries
    print("lowest CSI of the cell:", round(ts.csi.min(), 4), "at t =", ts.t[ts.csi.idxmin()], "min")


if __name__ == "__main__":
    main()
