"""How the cost of a run grows with the number of cells and the number of steps (issue 7).

Run from the repository root::

    python benchmarks/scaling.py [--steps 150] [--long 800] [--repeats 3] [--json]

1. Cells: the shipped migration scenario (120 x 120 um, uniform h = 2 um mesh, chemotaxis,
   cell-cell contact, wound markers) with 1, 2, 4 and 8 cells: the first n of its four
   cells, and for 8 four more R = 5 um cells on the diagonals, 35 um from the source.
   Each variant runs ``--steps`` steps with `cellshape bench`'s loop (every output time
   recorded as `cellshape run` would); printed: per-step median and quartiles, the split,
   and the increment per added cell (a least-squares line through the medians).  The
   repeats are interleaved (1, 2, 4, 8, 1, 2, ...) so that a change in the machine's load
   hits every variant alike; the table shows the median over the repeats.
2. Steps: the shipped SNB10 microtube scenario for ``--long`` steps (the transit ends after
   ~250; the cell then stays at the source by the exit), the per-step times in blocks of
   100 steps and the wall time of the first n steps for n = 100, 200, 400, 800: a cost
   linear in the steps has the same per-step time in every block (no growth with the
   length of the run).

Times are wall-clock on this machine with OPENBLAS_NUM_THREADS=1; compare them as ratios
within one run.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellshape.scenario import schema as scenario  # noqa: E402
from cellshape.runs.bench import PARTS, bench_scenario  # noqa: E402
from cellshape.output.files import RunWriter  # noqa: E402
from cellshape.runs.recorder import Recorder, columns_for  # noqa: E402
from cellshape.simulation.loop import Simulation  # noqa: E402

EXTRA_CELLS = [  # four more migration cells, on the diagonals 35 um from the source (60, 60)
    {"centre": [35.25, 35.25], "shape": {"kind": "circle", "R": 5}, "E_c": 1},
    {"centre": [84.75, 35.25], "shape": {"kind": "circle", "R": 5}, "E_c": 2},
    {"centre": [84.75, 84.75], "shape": {"kind": "circle", "R": 5}, "E_c": 5},
    {"centre": [35.25, 84.75], "shape": {"kind": "circle", "R": 5}, "E_c": 8},
]


def migration_with(n_cells: int) -> scenario.Scenario:
    """The migration scenario with its first `n_cells` cells (up to 8, see EXTRA_CELLS)."""
    path = ROOT / "scenarios" / "migration.yaml"
    data = yaml.safe_load(path.read_text())
    cells = list(data["cells"]) + EXTRA_CELLS
    if not 1 <= n_cells <= len(cells):
        raise ValueError(f"n_cells must lie in 1..{len(cells)}, got {n_cells}")
    data["cells"] = cells[:n_cells]
    data["name"] = f"migration_{n_cells}_cells"
    return scenario.from_data(data, source=f"{path} ({n_cells} cells)")


def cells_scaling(counts=(1, 2, 4, 8), steps: int = 150, repeats: int = 3) -> list[dict]:
    runs = {n: [] for n in counts}
    for _ in range(repeats):
        for n in counts:
            runs[n].append(bench_scenario(migration_with(n), steps))
    rows = []
    for n in counts:
        rs = runs[n]
        rows.append({
            "cells": n,
            "per_step_ms": float(np.median([r["per_step_ms"] for r in rs])),
            "per_step_q1_ms": float(np.median([r["per_step_q1_ms"] for r in rs])),
            "per_step_q3_ms": float(np.median([r["per_step_q3_ms"] for r in rs])),
            "floor_ms": float(np.median([r["floor_ms"] for r in rs])),
            "split_ms": {k: float(np.median([r["split_ms"][k] for r in rs])) for k in PARTS},
            "repeats": [r["per_step_ms"] for r in rs],
        })
    n = np.array([r["cells"] for r in rows], float)
    t = np.array([r["per_step_ms"] for r in rows])
    slope, intercept = np.polyfit(n, t, 1)
    fit = {"ms_per_cell": float(slope), "intercept_ms": float(intercept),
           "max_residual_ms": float(np.abs(t - (slope * n + intercept)).max())}
    return rows, fit


def steps_scaling(long: int = 800, block: int = 100) -> dict:
    s = scenario.load(ROOT / "scenarios" / "microtube_snb10.yaml")
    sim = Simulation(s, seed=1)
    long = min(long, sim.n_steps)
    per_step = []
    with tempfile.TemporaryDirectory() as tmp:
        writer = RunWriter(tmp, columns_for(s), s.dump())
        rec = Recorder(sim, writer, keep_fields=False)
        rec()
        for _ in range(long):
            t0 = time.perf_counter()
            sim.step()
            rec.observer.collect(sim)
            if sim.step_index % s.time.output_every == 0:
                rec()
            per_step.append(time.perf_counter() - t0)
        writer.close({"status": "bench"})
    ms = 1e3 * np.asarray(per_step)
    blocks = [{"steps": f"{k + 1}-{k + block}", "median_ms": float(np.median(ms[k:k + block])),
               "mean_ms": float(np.mean(ms[k:k + block]))}
              for k in range(0, long - block + 1, block)]
    totals = [{"steps": n, "total_s": float(ms[:n].sum() / 1e3), "per_step_ms": float(ms[:n].mean())}
              for n in (100, 200, 400, 800) if n <= long]
    exit_step = None
    if sim.channel is not None:
        fronts = rec.observer.track[: sim.step_index + 1, 0, 3]
        done = np.flatnonzero(fronts >= sim.channel.x_end)
        exit_step = int(done[0]) if done.size else None
    return {"blocks": blocks, "totals": totals, "exit_step": exit_step}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=150, help="steps per cell-count variant")
    p.add_argument("--long", type=int, default=800, help="steps of the SNB10 steps-scaling run")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats of the cells runs")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    rows, fit = cells_scaling(steps=args.steps, repeats=args.repeats)
    steps = steps_scaling(args.long)
    if args.json:
        print(json.dumps({"cells": rows, "cells_fit": fit, "steps": steps}))
        return 0
    print(f"migration scenario, {args.steps} steps per variant, median of {args.repeats} "
          "interleaved repeats (ms)")
    print("| cells | per step (median) | quartiles | " + " | ".join(PARTS) + " |")
    print("|---|---|---|" + "---|" * len(PARTS))
    for r in rows:
        split = " | ".join(f"{r['split_ms'][k]:.2f}" for k in PARTS)
        print(f"| {r['cells']} | {r['per_step_ms']:.2f} | {r['per_step_q1_ms']:.2f}-"
              f"{r['per_step_q3_ms']:.2f} | {split} |")
    print(f"linear fit: {fit['intercept_ms']:.2f} ms + {fit['ms_per_cell']:.3f} ms per cell "
          f"(largest residual {fit['max_residual_ms']:.2f} ms)")
    print()
    print(f"SNB10, {args.long} steps (front at the exit at step {steps['exit_step']})")
    print("| steps | per step median (ms) | mean (ms) |")
    print("|---|---|---|")
    for b in steps["blocks"]:
        print(f"| {b['steps']} | {b['median_ms']:.2f} | {b['mean_ms']:.2f} |")
    print("| first n steps | total (s) | mean per step (ms) |")
    print("|---|---|---|")
    for t in steps["totals"]:
        print(f"| {t['steps']} | {t['total_s']:.2f} | {t['per_step_ms']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
