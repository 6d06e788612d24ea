"""`cellshape bench` (issue 7): the per-step split adds up, the solves timed inside the
steps are part of the step, and the Monte Carlo projection follows from the step cost."""
from pathlib import Path

import numpy as np

from cellshape.runs import bench
from cellshape.scenario import schema as scenario

ROOT = Path(__file__).parent.parent


def test_bench_scenario_accounts_for_the_step(monkeypatch):
    from cellshape.fields.substrate import GridSubstrateSolver

    rest = {"n": 0}
    original = GridSubstrateSolver._rest_step

    def counted(self, e, Lc):
        rest["n"] += 1
        return original(self, e, Lc)

    monkeypatch.setattr(GridSubstrateSolver, "_rest_step", counted)
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml", ["mesh.h=4", "mesh.h_coarse=50"])
    r = bench.bench_scenario(s, 60)
    rest_in_bench = rest["n"]          # (the bench's set-up constructions take no step)
    assert r["steps"] == 60 and r["cells"] == 1
    assert 0 < r["per_step_q1_ms"] <= r["per_step_ms"] <= r["per_step_q3_ms"]
    # the parts are timed inside the step: their sum is the mean step (up to the clock calls)
    total = sum(r["split_ms"].values())
    assert abs(total - r["mean_step_ms"]) < 0.05 * r["mean_step_ms"] + 0.05
    # the triangular solves inside the steps are a part of them; the floor is two solves
    assert 0 < r["solves_in_step_ms"] < r["per_step_q3_ms"]
    assert r["floor_ms"] > 0 and np.isclose(r["ratio"], r["per_step_ms"] / r["floor_ms"])
    assert r["setup_ms"] > 0
    # the step statistics are over the steps that solve both PDEs (the floor's solves):
    # the first steps, before the cell reaches the wall, are rest steps of the substrate
    assert 0 < rest_in_bench < r["steps"]
    assert r["steps_solving_every_pde"] == r["steps"] - rest_in_bench


def test_solve_clocks_count_the_solves_of_each_field():
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml", ["mesh.h=4", "mesh.h_coarse=50"])
    sim = bench.Simulation(s, seed=0)
    assert [type(x).__name__ for x in bench._solvers(sim)] == ["GridSubstrateSolver",
                                                               "GridSignalSolver"]
    assert bench.solve_clocks(sim) == [(0, 0.0), (0, 0.0)]     # a fresh simulation's clocks
    for _ in range(3):
        sim.step()
    (sub_calls, sub_total), (sig_calls, sig_total) = bench.solve_clocks(sim)
    # the cell is still in the reservoir: no wall contact, no load, the substrate at rest
    # takes no solve; the signal solves every step
    assert sub_calls == 0 and sub_total == 0.0 and not sim.substrate.v.any()
    assert sig_calls == 3 and sig_total > 0


def test_projection_is_workers_over_sample_time():
    assert np.isclose(bench.projected_samples_per_hour(4.0, 250, 2), 2 * 3600 / (4e-3 * 250))


def test_bench_times_what_a_run_does_after_each_step(monkeypatch):
    """The output part of the split is `recorder.after_step` (polygon check and record at
    output times), the function `runner.run` calls, once after every step."""
    calls = []
    original = bench.after_step

    def counted(sim, rec):
        calls.append(sim.step_index)
        return original(sim, rec)

    monkeypatch.setattr(bench, "after_step", counted)
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml", ["mesh.h=4", "mesh.h_coarse=50"])
    r = bench.bench_scenario(s, 12)
    assert calls == list(range(1, 13)) and r["steps"] == 12
    assert r["split_ms"]["output"] > 0
    from cellshape.runs import recorder
    assert bench.after_step is counted and original is recorder.after_step


def test_mesh_scaling_reports_cost_against_vertices():
    """`cellshape bench --mesh-h`: one row per mesh.h, ratios to the first row's."""
    out = bench.mesh_scaling("microtube_snb10", (8.0, 4.0), steps=20)
    first, second = out["rows"]
    assert (first["h"], second["h"]) == (8.0, 4.0)
    assert second["vertices"] > first["vertices"]
    assert first["vertex_ratio"] == first["cost_ratio"] == first["mean_cost_ratio"] == 1.0
    assert np.isclose(second["vertex_ratio"], second["vertices"] / first["vertices"])
    assert np.isclose(second["cost_ratio"], second["per_step_ms"] / first["per_step_ms"])
    assert np.isclose(second["mean_cost_ratio"], second["mean_step_ms"] / first["mean_step_ms"])
    assert all(r["per_step_ms"] > 0 and r["floor_ms"] > 0 for r in out["rows"])
    text = bench.format_mesh_scaling(out)
    assert "vertex ratio" in text and f"{second['vertices']:8d}" in text


def test_mesh_h_option_rejects_bad_values(capsys):
    from cellshape.cli import main

    assert main(["bench", "--mesh-h", "2,zero"]) == 2
    err = capsys.readouterr().err
    assert "--mesh-h" in err and "positive mesh.h values" in err and "2,zero" in err


def test_default_is_every_shipped_single_run_scenario(monkeypatch):
    from cellshape.scenario import shipped

    names = bench.single_run_scenarios()
    assert names[0] == "microtube_snb10"
    assert {"migration", "two_cell_contact"} <= set(names)
    # the Monte Carlo files (a `base:` scenario) are not single runs; every other file is
    mc = {"mak2013_snb10", "mak2013_barriers"}
    assert not mc & set(names) and set(names) | mc == set(shipped.names())
    seen = []

    def fake(s, steps, seed=1):
        seen.append(s.name)
        return {"scenario": s.name, "steps": steps, "cells": len(s.cells), "vertices": 1,
                "mean_step_ms": 1.0, "per_step_ms": 1.0, "floor_ms": 1.0, "ratio": 1.0,
                "setup_cached_ms": 1.0, "split_ms": {k: 0.1 for k in bench.PARTS}}

    monkeypatch.setattr(bench, "bench_scenario", fake)
    monkeypatch.setattr(bench, "transit_steps", lambda s, seeds=2: 100.0)
    report = bench.run_bench(steps=3, workers=2)
    assert [r["scenario"] for r in report["scenarios"]] == [
        scenario.load(shipped.directory() / f"{n}.yaml").name for n in names]
    summary = bench.format_summary(report)
    assert all(r["scenario"] in summary for r in report["scenarios"])
    assert "cells_contact" in summary.splitlines()[0]
