"""Usage: PYTHONPATH=. python3 benchmarks/cell_step_stage.py

In one process, at each step of SNB10 transits: the cells' stage (node steps and moves)
by the fused pass and by the 7c2c722 loop (tests/test_cell_step.py's oracle), on the same
state, alternated; per-step times (us)."""
import copy
import sys
import time
from pathlib import Path

import numpy as np
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from test_cell_step import _reference_move
from cellshape.scenario import shipped
from cellshape.scenario.schema import load
from cellshape.observation.transit import TransitObserver
from cellshape.simulation.loop import Simulation
pc = time.perf_counter
s = load(shipped.directory() / "microtube_snb10.yaml")
fused, ref = [], []
for seed in (1, 2, 3):
    sim = Simulation(s, seed=seed)
    observer = TransitObserver()
    observer.collect(sim)
    for k in range(sim.n_steps):
        grad_c, v = sim._sense()
        cell, st = sim.cells[0], sim.states[0]
        x0, c0, b0, rs = cell.nodes, st.corner, sim.backoffs, copy.deepcopy(sim.rng.bit_generator.state)
        for rep in range(3):
            for which, f in ((ref, lambda: _reference_move(sim, grad_c, v)), (fused, lambda: sim._move_alone(grad_c, v))):
                sim.rng.bit_generator.state = rs
                t0 = pc(); f(); which.append(pc() - t0)
                cell.nodes, st.corner, sim.backoffs = x0, c0, b0
        sim.rng.bit_generator.state = rs
        sim.step()
        observer.collect(sim)
        if observer.transit_done(): break
fused, ref = 1e6 * np.array(fused), 1e6 * np.array(ref)
print("calls %d | 7c2c722 loop median %.1f p10 %.1f | fused median %.1f p10 %.1f | ratio of medians %.2f, of p10 %.2f" % (
    len(fused), np.median(ref), np.percentile(ref, 10), np.median(fused), np.percentile(fused, 10),
    np.median(fused) / np.median(ref), np.percentile(fused, 10) / np.percentile(ref, 10)))
