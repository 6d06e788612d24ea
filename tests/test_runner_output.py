"""What a run does after a step (`recorder.after_step`, `recorder.Recorder`): the rows are the
cell's own measures and the phase column is detect_phases on the trajectory so far."""
import math
from pathlib import Path

import numpy as np
import pytest

from cellshape.observation.transit import wound_area_ratio
from cellshape.runs import runner
from cellshape.scenario import schema as scenario
from cellshape.runs.recorder import SPEED_WINDOW, Recorder, after_step, wall_stress_kpa
from cellshape.simulation.loop import Simulation, SimulationError

ROOT = Path(__file__).parent.parent
SNB10 = ROOT / "scenarios/microtube_snb10.yaml"


def reference_rows(sim, observer):
    """The rows as the previous Recorder built them: each value from the cell itself
    (cell.centre, .area, .perimeter, .csi, node extremes), the speed |centre - centre 1 min
    before| / (t - t_before) with math.hypot (NaN before 1 min), and the phase by detect_phases over the whole trajectory so far
    at each barrier: the barrier column is the last barrier whose s0 the front reached (0 before)."""
    t = sim.t
    phase = barrier = None
    if sim.channel is not None:
        per = observer.barrier_phases(0)
        barrier = max([b for b, p in enumerate(per) if p.events["s0"] is not None], default=0)
        phase = int(per[barrier].labels[-1])
    wound_ratio = wound_area_ratio(sim)
    track = observer.track[: sim.step_index + 1]
    back = sim.step_index - int(round(SPEED_WINDOW / sim.dt))     # NaN under a minute of track
    rows = []
    for i, (cell, extra) in enumerate(zip(sim.cells, sim.states)):
        centre = cell.centre
        speed = float("nan")
        if 0 <= back < sim.step_index:
            d = centre - track[back, i, 1:3]
            speed = math.hypot(d[0], d[1]) / (t - track[back, i, 0])
        area = cell.area
        row = [t, i, extra.phenotype, centre[0], centre[1], area, cell.perimeter, cell.csi,
               area / extra.area_initial, speed, extra.traction, np.float64(sim.loads.contact_force[i])]
        if sim.channel is not None:
            wall = sim.loads.wall[i]
            row += [0.0, 0.0, 0.0, 0.0] if wall is None else [
                wall.pressure, wall.contact_length, wall.total_force,
                wall_stress_kpa(wall.total_force, wall.contact_length)]
            row += [cell.nodes[:, 0].max(), cell.nodes[:, 0].min(), phase, barrier]
        if wound_ratio is not None:
            row += [wound_ratio]
        rows.append(row)
    return rows


def same(a, b) -> bool:
    if isinstance(a, (float, np.floating)) or isinstance(b, (float, np.floating)):
        return (float(a) == float(b) and math.copysign(1, a) == math.copysign(1, b)) or (
            math.isnan(a) and math.isnan(b))
    return a == b and type(a) is type(b)


class CheckedRecorder(Recorder):
    """A Recorder that compares every row it records with `reference_rows`, bit for bit."""

    checked = 0

    def __call__(self):
        expected = reference_rows(self.sim, self.observer)
        first = len(self.rows)
        super().__call__()
        got = self.rows[first:]
        assert len(got) == len(expected)
        for g, e in zip(got, expected):
            assert len(g) == len(e) == len(self.columns)
            bad = [(c, x, y) for c, x, y in zip(self.columns, g, e) if not same(x, y)]
            assert not bad, (self.sim.step_index, bad)
        self.checked += 1


def drive(s, seed):
    """The loop of `runner.run`, with a CheckedRecorder."""
    sim = Simulation(s, seed=seed)
    rec = CheckedRecorder(sim, None, keep_fields=False)
    rec()
    while sim.step_index < sim.n_steps:
        sim.step()
        if after_step(sim, rec):
            break
    return rec


def test_snb10_rows_are_the_cell_measures_and_the_phase_of_the_trajectory_so_far():
    # seed 1 falls back by 0.56 um in the SNB (phase 3 at the default tolerance 0.5; with
    # the membrane rules of issue 13: seed 5, which fell back 0.52 um before, now 0.37)
    rec = drive(scenario.load(SNB10), 1)
    sim = rec.sim
    assert rec.observer.transit_done() and rec.checked == sim.step_index + 1   # every step an output
    phases = [r[rec.columns.index("phase")] for r in rec.rows]
    assert set(phases) == {0, 1, 2, 3, 4, 5}
    assert rec.observer.phases(0).phase3 and phases[-1] == 5


def test_outputs_every_few_steps_feed_every_trajectory_row_to_the_phases():
    s = scenario.load(SNB10, ["time.output_every=7"])
    rec = drive(s, 1)
    sim = rec.sim
    last = sim.step_index
    steps = np.rint(np.asarray(rec.times) / sim.dt).astype(int)
    expected = list(range(0, last + 1, 7)) + ([last] if last % 7 else [])
    np.testing.assert_array_equal(steps, expected)      # output times, and the exit step
    assert rec.checked == len(expected)
    assert {r[rec.columns.index("phase")] for r in rec.rows} >= {0, 1, 2, 4, 5}


def test_periodic_rows_give_the_barrier_and_its_phase():
    """Four SNB10 in series: the barrier and phase columns are detect_phases per barrier on
    the trajectory so far (reference_rows), not the PhaseTrackers."""
    s = scenario.load(ROOT / "scenarios/microtube_periodic.yaml", ["time.output_every=5"])
    rec = drive(s, 1)
    assert rec.observer.transit_done() and rec.checked > 100
    pairs = {(r[rec.columns.index("barrier")], r[rec.columns.index("phase")]) for r in rec.rows}
    assert {(0, 1), (0, 2), (1, 2), (2, 2), (3, 2), (3, 4), (3, 5)} <= pairs


@pytest.mark.parametrize("name, overrides", [
    ("two_cell_contact", ["time.t_end=3", "time.dt=0.1", "time.output_every=1"]),                     # two cells in contact, wound
    ("differentiation", ["time.t_end=2"]),                      # behaviours change the cells
])
def test_rows_of_other_scenarios_are_the_cell_measures(name, overrides):
    s = scenario.load(ROOT / f"scenarios/{name}.yaml", overrides)
    rec = drive(s, 0)
    assert rec.checked == rec.sim.step_index + 1 and rec.sim.step_index == rec.sim.n_steps


def test_run_calls_after_step_after_every_step(monkeypatch):
    calls = []
    original = runner.after_step

    def counted(sim, rec):
        calls.append(sim.step_index)
        return original(sim, rec)

    monkeypatch.setattr(runner, "after_step", counted)
    s = scenario.load(SNB10, ["mesh.h=4", "mesh.h_coarse=50", "time.t_end=1.4"])
    summary, rec = runner.run(s, None, seed=0, gif=False, plots=False, progress=False)
    assert calls == list(range(1, summary["steps"] + 1)) and summary["steps"] == 20
    assert len(rec.times) == 21


def test_after_step_checks_the_polygons_at_output_times_only():
    s = scenario.load(SNB10, ["mesh.h=4", "mesh.h_coarse=50", "time.output_every=2"])
    sim = Simulation(s, seed=0)
    rec = Recorder(sim, None, keep_fields=False)
    rec()
    sim.step()                                   # step 1: not an output time
    good = sim.cells[0].nodes
    folded = good.copy()
    folded[5] = good[25]                         # a node pulled across the cell
    sim.cells[0].nodes = folded
    assert after_step(sim, rec) is False and len(rec.times) == 1
    sim.cells[0].nodes = good
    sim.step()                                   # step 2: an output time
    nodes = sim.cells[0].nodes.copy()
    nodes[5] = nodes[25]
    sim.cells[0].nodes = nodes
    with pytest.raises(SimulationError, match="self-intersects"):
        after_step(sim, rec)
    assert len(rec.times) == 1                   # nothing recorded for the broken state
