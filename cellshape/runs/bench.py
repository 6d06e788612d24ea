"""`cellshape bench`: what one time step of a real scenario costs, and where it goes.

For each benchmarked scenario (default: every shipped single-run scenario,
:func:`single_run_scenarios`, the SNB10 microtube first; not the Monte Carlo files)
the step is run a fixed number of times with a fixed seed, each followed by what
`cellshape run` does after a step (`recorder.after_step`, the same function: at an output
time the polygon self-intersection check and the record, CSV rows written to a temporary
directory; the bench stops where a run would, at the channel exit), and reported:

- per-step wall time (step and what follows it): median and quartiles over the steps
  that solve every PDE, as the floor does (in a channel the first ~30 steps, before the
  cell touches a wall, exert no load: the substrate is at rest and solves nothing), and
  the median over all steps;
- its split: sensing (point location and sampling of grad c and v at the nodes), cells
  and contact (node step, walls, other cells), forces (traction, Hertz, load vector),
  substrate solve, signal solve, behaviours and checks, output (`recorder.after_step`);
- mesh sizes; the *floor*: one triangular solve with the stored factorisation of each
  PDE on the same mesh (the irreducible linear algebra of a step), timed back to back in
  blocks of `FLOOR_BLOCK` between the steps (median over all; interleaved so that a
  noisy machine slows floor and steps alike); the ratio of the medians step/floor; and the same solves as they cost inside the steps (median per
  step of the triangular solves' time: the factors (:mod:`cellshape.fields.cholesky`)
  may then be partly out of cache, so they can take longer than in the floor's
  back-to-back loop);
- the set-up time of a `Simulation`: with assembly and factorisations (a process's first
  sample; timed on a second construction, the first also imports scikit-fem) and from
  the cache of field solvers every later sample of a Monte Carlo worker uses;
- peak resident memory of this process; for a channel scenario the projected Monte Carlo
  throughput with the local worker count (a transit of the measured mean length per
  sample, `workers` samples in parallel), without and with the (cached) set-up per sample.
  It is a lower bound on a real Monte Carlo's time: the variants of Table 7.6 (V = 6,
  mu_m < 1) transit more slowly than the default cell, and two workers on two cores share
  the memory bandwidth and the cores with the Dask client and scheduler.  docs/performance.md
  compares the projection with real runs.

`--mesh-h` (:func:`mesh_scaling`) times the first scenario at several ``mesh.h``: the cost
of a step against the number of vertices.
"""
from __future__ import annotations

import os
import resource
import tempfile
import time

import numpy as np

from .recorder import Recorder, after_step, columns_for
from ..output.files import RunWriter
from ..scenario import shipped
from ..support.errors import ScenarioError
from ..scenario.schema import Scenario, load
from ..observation.transit import TransitObserver
from ..simulation.loop import Simulation

PARTS = ["sense", "cells_contact", "forces", "substrate", "signal", "behaviours", "output"]


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


#: The floor is sampled in blocks of this many back-to-back solve pairs after every this
#: many steps, so that floor and steps see the same spells of a noisy machine.
FLOOR_BLOCK = 10


def _solvers(sim: Simulation) -> list:
    """The field solvers of `sim` that time their triangular solves (a ``clock``,
    :class:`cellshape.fields.solvers.SolveClock`): substrate first, then signal."""
    fields = (sim.substrate, sim.signal)
    return [f.solver for f in fields if f is not None and hasattr(f.solver, "clock")]


def floor_samples(sim: Simulation, repeats: int = 50) -> list[float]:
    """Times (s) of one triangular solve per PDE with the stored factorisations, back to back."""
    times = []
    solvers = _solvers(sim)
    for _ in range(repeats):
        t0 = time.perf_counter()
        for solver in solvers:
            solver.solve_floor()
        times.append(time.perf_counter() - t0)
    return times


def solve_clocks(sim: Simulation) -> list[tuple[int, float]]:
    """(calls, total s) of each field solver's triangular solves so far (:func:`_solvers`)."""
    return [(s.clock.calls, s.clock.total) for s in _solvers(sim)]


def bench_scenario(s: Scenario, steps: int, seed: int = 1) -> dict:
    """Time `steps` steps of scenario `s` (at most its own length)."""
    from ..simulation import setup as simulation

    Simulation(s, seed=seed)  # the first one also pays for imports (skfem), once a process
    simulation._SOLVERS.clear()
    t_setup = time.perf_counter()
    Simulation(s, seed=seed)  # a process's first sample: assembly and factorisations
    setup_ms = 1e3 * (time.perf_counter() - t_setup)
    t_setup = time.perf_counter()
    observer = TransitObserver()
    sim = Simulation(s, seed=seed, passages=observer.passages)  # the solvers' set-up cached
    setup_cached_ms = 1e3 * (time.perf_counter() - t_setup)
    steps = min(steps, sim.n_steps)
    with tempfile.TemporaryDirectory() as tmp:
        writer = RunWriter(tmp, columns_for(s), s.dump())
        rec = Recorder(sim, writer, keep_fields=False, observer=observer)
        rec()
        per_step, parts, solves, floor, full = [], {k: [] for k in PARTS}, [], [], []
        for k in range(steps):
            if k % FLOOR_BLOCK == 0:
                floor += floor_samples(sim, FLOOR_BLOCK)
            before = dict(sim.timings)
            clocks = solve_clocks(sim)
            t0 = time.perf_counter()
            sim.step()
            t1 = time.perf_counter()
            done = after_step(sim, rec)     # exactly what `runner.run` does after a step
            t2 = time.perf_counter()
            after = solve_clocks(sim)
            solves.append(sum(t for _, t in after) - sum(t for _, t in clocks))
            # every PDE solved in this step
            full.append(all(a[0] > b[0] for a, b in zip(after, clocks)))
            per_step.append(t2 - t0)
            for k in PARTS[:-1]:
                parts[k].append(sim.timings.get(k, 0.0) - before.get(k, 0.0))
            parts["output"].append(t2 - t1)
            if done:
                break
        writer.close({"status": "bench"})
    steps = len(per_step)
    ms = 1e3 * np.asarray(per_step)
    full = np.asarray(full, dtype=bool)
    # the statistics of the step are over the steps that solve every PDE, as the floor
    # does (a channel cell that touches no wall yet exerts no load: its substrate is at
    # rest and takes no solve); all steps if there are none
    timed_ms = ms[full] if full.any() else ms
    q1, med, q3 = np.percentile(timed_ms, [25, 50, 75])
    fl = 1e3 * float(np.median(floor))
    result = {
        "scenario": s.name,
        "steps": steps,
        "cells": len(sim.cells),
        "vertices": sim.mesh.n_vertices,
        "elements": sim.mesh.n_elements,
        "signal_dofs": sim.mesh.n_vertices if sim.signal is not None else 0,
        "substrate_dofs": 2 * sim.mesh.n_vertices if sim.substrate is not None else 0,
        "per_step_ms": float(med),
        "per_step_q1_ms": float(q1),
        "per_step_q3_ms": float(q3),
        "steps_solving_every_pde": int(full.sum()),
        "per_step_all_ms": float(np.median(ms)),
        "mean_step_ms": float(ms.mean()),
        "split_ms": {k: 1e3 * float(np.mean(v)) for k, v in parts.items()},
        "floor_ms": fl,
        "ratio": float(med / fl) if fl > 0 else float("nan"),
        "solves_in_step_ms": 1e3 * float(np.median(np.asarray(solves)[full] if full.any()
                                                     else solves)),
        "setup_ms": setup_ms,
        "setup_cached_ms": setup_cached_ms,
    }
    if sim.substrate is not None:
        st = sim.substrate.stats
        result["substrate_iterations_mean"] = st.total_iterations / max(st.steps, 1)
        result["substrate_refactorisations"] = st.refactorisations
    return result


def single_run_scenarios() -> list[str]:
    """The names of the shipped scenarios that are single runs (the files the scenario
    loader accepts; it refuses the Monte Carlo files, whose ``base`` names a scenario):
    ``microtube_snb10`` first (the report's head, the Monte Carlo's step), then the rest
    sorted."""
    names = []
    for name in shipped.names():
        try:
            load(shipped.directory() / f"{name}.yaml")
        except ScenarioError:
            continue
        names.append(name)
    return sorted(names, key=lambda n: (n != "microtube_snb10", n))


def projected_samples_per_hour(mean_step_ms: float, steps_per_sample: float, workers: int) -> float:
    return workers * 3600.0 / (mean_step_ms * 1e-3 * steps_per_sample)


def transit_steps(s: Scenario, seeds: int = 2) -> float:
    """Mean number of steps of a full transit (the run stops at the exit)."""
    from .runner import run

    lengths = []
    for seed in range(seeds):
        summary, _ = run(s, None, seed=seed, gif=False, plots=False, progress=False)
        lengths.append(summary["steps"])
    return float(np.mean(lengths))


def run_bench(names=None, steps: int = 300,
              workers: int | None = None, transit_seeds: int = 2,
              mesh_h: tuple[float, ...] | None = None) -> dict:
    """The report of `cellshape bench`: each scenario of `names` (default
    :func:`single_run_scenarios`; :func:`bench_scenario`, with the Monte Carlo projection
    for a channel), and with `mesh_h` the first one's :func:`mesh_scaling` at those
    ``mesh.h`` values."""
    names = single_run_scenarios() if names is None else list(names)
    workers = workers or os.cpu_count() or 1
    report = {"workers": workers, "scenarios": []}
    for name in names:
        s = load(shipped.directory() / f"{name}.yaml")
        r = bench_scenario(s, steps)
        if s.channel is not None:
            n_steps = transit_steps(s, transit_seeds)
            r["transit_steps"] = n_steps
            r["samples_per_hour"] = projected_samples_per_hour(r["mean_step_ms"], n_steps, workers)
            r["table_7_6_hours"] = 4 * 1400 / r["samples_per_hour"]
            # the same with each sample's set-up (a new Simulation per sample; a worker
            # assembles and factorises for its first sample only)
            per_sample_step_ms = r["mean_step_ms"] + r["setup_cached_ms"] / n_steps
            r["samples_per_hour_with_setup"] = projected_samples_per_hour(per_sample_step_ms,
                                                                          n_steps, workers)
            r["table_7_6_hours_with_setup"] = 4 * 1400 / r["samples_per_hour_with_setup"]
        report["scenarios"].append(r)
    if mesh_h:
        report["mesh_scaling"] = mesh_scaling(names[0], tuple(mesh_h), steps)
    report["peak_rss_mb"] = _peak_rss_mb()
    head = report["scenarios"][0]
    for key in ("per_step_ms", "floor_ms", "ratio", "samples_per_hour"):
        report[key] = head.get(key)
    return report


def mesh_scaling(name: str = "microtube_snb10", hs=(2.0, 0.5), steps: int = 300) -> dict:
    """The cost of a step against the mesh: scenario `name` benchmarked at each ``mesh.h``
    (um) of `hs` (:func:`bench_scenario`, the same seed and steps), the first the reference.

    Per h: vertices, the per-step median over the steps that solve every PDE and the
    mean over all steps (the figure of ``summary.json``'s timings), the floor; and the ratios to the first h's of both costs beside
    the vertex ratio (a cost linear in the mesh has a cost ratio equal to it).  The runs
    are in the order of `hs`; on a noisy machine compare ratios of one call.
    """
    path = shipped.directory() / f"{name}.yaml"
    rows = []
    for h in hs:
        r = bench_scenario(load(path, [f"mesh.h={h}"]), steps)
        rows.append({"h": float(h), "vertices": r["vertices"], "per_step_ms": r["per_step_ms"],
                     "mean_step_ms": r["mean_step_ms"], "floor_ms": r["floor_ms"],
                     "solves_in_step_ms": r["solves_in_step_ms"], "split_ms": r["split_ms"]})
    ref = rows[0]
    for row in rows:
        row["vertex_ratio"] = row["vertices"] / ref["vertices"]
        row["cost_ratio"] = row["per_step_ms"] / ref["per_step_ms"]
        row["mean_cost_ratio"] = row["mean_step_ms"] / ref["mean_step_ms"]
    return {"scenario": name, "rows": rows}


def format_mesh_scaling(scaling: dict) -> str:
    lines = [f"{scaling['scenario']} against the mesh (ratios to the first row):",
             "  mesh.h um  vertices  per-step ms  mean ms  floor ms  solves ms  vertex ratio"
             "  cost ratio  mean-cost ratio"]
    for r in scaling["rows"]:
        lines.append(f"  {r['h']:8.2f}  {r['vertices']:8d}  {r['per_step_ms']:11.2f}  "
                     f"{r['mean_step_ms']:7.2f}  {r['floor_ms']:8.2f}  {r['solves_in_step_ms']:9.2f}"
                     f"  {r['vertex_ratio']:12.2f}  {r['cost_ratio']:10.2f}  "
                     f"{r['mean_cost_ratio']:15.2f}")
    return "\n".join(lines)


def format_report(report: dict) -> str:
    lines = []
    for r in report["scenarios"]:
        lines.append(f"{r['scenario']}: {r['steps']} steps, {r['cells']} cell(s), mesh "
                     f"{r['vertices']} vertices / {r['elements']} triangles "
                     f"({r['signal_dofs']} signal + {r['substrate_dofs']} substrate DOFs)")
        lines.append(f"  per step ({r['steps_solving_every_pde']} steps that solve every "
                     f"PDE; all steps: median {r['per_step_all_ms']:.2f} ms): median "
                     f"{r['per_step_ms']:.2f} ms "
                     f"(quartiles {r['per_step_q1_ms']:.2f} - {r['per_step_q3_ms']:.2f}); "
                     f"floor {r['floor_ms']:.2f} ms; ratio {r['ratio']:.2f}; the same solves "
                     f"inside the steps {r['solves_in_step_ms']:.2f} ms; set-up "
                     f"{r['setup_ms']:.0f} ms ({r['setup_cached_ms']:.1f} ms from a worker's "
                     "cache)")
        split = ", ".join(f"{k} {v:.2f}" for k, v in r["split_ms"].items())
        lines.append(f"  split (mean ms): {split}")
        if "substrate_iterations_mean" in r:
            lines.append(f"  substrate: {r['substrate_iterations_mean']:.2f} preconditioned "
                         f"iterations per step, {r['substrate_refactorisations']} refactorisations")
        if "samples_per_hour" in r:
            lines.append(f"  Monte Carlo projection (this scenario's transit, {r['transit_steps']:.0f} "
                         f"steps, on {report['workers']} workers that do not slow each other): "
                         f"{r['samples_per_hour']:.0f} samples/hour; Table 7.6 (4 x 1400): "
                         f"{r['table_7_6_hours']:.2f} h ({r['table_7_6_hours_with_setup']:.2f} h "
                         "with each sample's set-up); a lower bound, see the module docstring")
    if len(report["scenarios"]) > 1:
        lines.append(format_summary(report))
    if "mesh_scaling" in report:
        lines.append(format_mesh_scaling(report["mesh_scaling"]))
    lines.append(f"peak memory {report['peak_rss_mb']:.0f} MB")
    return "\n".join(lines)


def format_summary(report: dict) -> str:
    """One row per scenario: cells, vertices, median step (steps that solve every PDE)
    and mean step (ms), and the split (mean ms) in the columns of `PARTS`."""
    width = max(len(r["scenario"]) for r in report["scenarios"])
    head = " ".join(f"{k:>13}" for k in PARTS)
    lines = [f"{'scenario':<{width}}  cells  vertices  median ms  mean ms  {head}"]
    for r in report["scenarios"]:
        split = " ".join(f"{r['split_ms'][k]:13.2f}" for k in PARTS)
        lines.append(f"{r['scenario']:<{width}}  {r['cells']:5d}  {r['vertices']:8d}  "
                     f"{r['per_step_ms']:9.2f}  {r['mean_step_ms']:7.2f}  {split}")
    return "\n".join(lines)
