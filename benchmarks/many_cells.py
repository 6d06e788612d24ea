"""The cost of a step against the number of cells: 1, 4, 16 and 64 cells on one domain.

Run from the repository root::

    python benchmarks/many_cells.py [--cells 1,4,16,64] [--steps 50] [--repeats 1] \
        [--scheme lagged|implicit] [--json]

With ``PYTHONPATH`` set, the cellshape that it names is timed (to compare a checkout with this one).

The case: a 240 x 240 um domain, uniform mesh h = 2 um, one source at the centre
(k = 2.5, not engulfed), chemotaxis, cell-cell contact on; n = k x k cells (k = 1, 2, 4, 8)
of radius R = 5 um and E_c = 5, the central k x k block of an 8 x 8 grid of spacing
30 um (centres 15, 45, ..., 225 um; the one cell at (105, 105) um).  Each variant runs ``--steps`` steps with
`cellshape bench`'s loop (`bench.bench_scenario`).  Printed per variant: mean and median
step, the split (mean ms), the cells' own work (the step less the two field solves,
substrate and signal) per cell, and its ratio to the 4-cell variant's.  Repeats are
interleaved (1, 4, 16, 64, 1, ...) so that the machine's load hits every variant alike;
the medians over the repeats are shown.  Every case runs 2 steps first, untimed, so that
no kernel is compiled or loaded from numba's cache inside the timed steps.  This is a benchmark case, not a shipped scenario.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if "PYTHONPATH" not in os.environ:        # else the cellshape it names (an A/B checkout)
    sys.path.insert(0, str(ROOT))

from cellshape.scenario import schema as scenario  # noqa: E402
from cellshape.runs.bench import bench_scenario  # noqa: E402

SPACING, GRID, WIDTH = 30.0, 8, 240.0


def centres(n: int) -> list[tuple[float, float]]:
    """The central k x k block (n = k^2) of the 8 x 8 grid."""
    k = int(round(n ** 0.5))
    if k * k != n or k > GRID:
        raise SystemExit(f"--cells: {n} is not 1, 4, 16 or 64")
    first = (GRID - k) // 2
    axis = [SPACING / 2 + SPACING * j for j in range(first, first + k)]
    return [(x, y) for y in axis for x in axis]


def case_yaml(n: int, steps: int, scheme: str | None = None) -> str:
    cells = "\n".join(f"  - {{centre: [{x}, {y}], shape: {{kind: circle, R: 5}}, E_c: 5}}"
                      for x, y in centres(n))
    return f"""name: many_cells_{n}
seed: 1
time: {{dt: 0.1, t_end: {steps * 0.1:.1f}, output_every: 1}}
domain: {{width: {WIDTH}, height: {WIDTH}}}
mesh: {{h: 2.0}}
{"" if scheme is None else f"substrate: {{scheme: {scheme}}}"}
signal:
  D: 200
  gamma: 1.0e-4
  sources:
    - {{x: {WIDTH / 2}, y: {WIDTH / 2}, k: 2.5, engulf: false}}
motility: {{mechanism: chemotaxis}}
cells:
{cells}
"""


def case(n: int, steps: int, scheme: str | None = None) -> scenario.Scenario:
    return scenario.loads(case_yaml(n, steps, scheme), f"many_cells_{n}")


def own_work_ms(r: dict) -> float:
    """Mean step less the two field solves (ms)."""
    sp = r["split_ms"]
    return r["mean_step_ms"] - sp["substrate"] - sp["signal"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default="1,4,16,64")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--scheme", choices=["lagged", "implicit"], default=None,
                    help="substrate.scheme (default: the scenario default, lagged)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    ns = [int(x) for x in a.cells.split(",")]
    import cellshape
    cellshape.warm_up()
    for n in ns:                 # load every kernel of the cases (and contact's) once
        bench_scenario(case(n, 2, a.scheme), 2)
    runs = {n: [] for n in ns}
    for _ in range(a.repeats):
        for n in ns:
            runs[n].append(bench_scenario(case(n, a.steps, a.scheme), a.steps))
    rows = []
    for n in ns:
        rs = runs[n]
        med = lambda f: float(np.median([f(r) for r in rs]))  # noqa: E731
        rows.append({"cells": n, "vertices": rs[0]["vertices"],
                     "mean_step_ms": med(lambda r: r["mean_step_ms"]),
                     "per_step_ms": med(lambda r: r["per_step_ms"]),
                     "own_ms": med(own_work_ms),
                     "own_per_cell_ms": med(lambda r: own_work_ms(r) / n),
                     "split_ms": {k: med(lambda r, k=k: r["split_ms"][k])
                                  for k in rs[0]["split_ms"]}})
    ref = next((r for r in rows if r["cells"] == 4), None)
    for r in rows:
        r["own_per_cell_ratio_to_4"] = (r["own_per_cell_ms"] / ref["own_per_cell_ms"]
                                        if ref else float("nan"))
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'cells':>5} {'mean ms':>8} {'median':>7} {'own ms':>7} {'own/cell':>8} "
          f"{'x 4-cell':>8}  split (mean ms)")
    for r in rows:
        split = ", ".join(f"{k} {v:.2f}" for k, v in r["split_ms"].items())
        print(f"{r['cells']:5d} {r['mean_step_ms']:8.2f} {r['per_step_ms']:7.2f} "
              f"{r['own_ms']:7.2f} {r['own_per_cell_ms']:8.3f} "
              f"{r['own_per_cell_ratio_to_4']:8.2f}  {split}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
