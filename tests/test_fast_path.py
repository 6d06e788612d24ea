"""The production field solvers reproduce the oracle's (tests/oracle_fields.py).

The oracle assembles every matrix with scikit-fem forms and solves with spsolve at every
step; the production solvers assemble once, reuse factorisations and apply the
eps-dependent operator matrix-free.  Same seeded SNB10 transit, both paths: the node
trajectories must agree to solver tolerance (1e-6 um) over the whole run.  The mesh is
coarser than the shipped one (h = 4 um) only so that the reference path takes seconds.
"""
from pathlib import Path

import numpy as np
import pytest

from cellshape.scenario import schema as scenario
from cellshape.observation.transit import TransitObserver
from cellshape.simulation.loop import Simulation
from oracle_fields import REFERENCE

ROOT = Path(__file__).parent.parent


def test_production_and_oracle_solvers_give_the_same_transit():
    s = scenario.load(ROOT / "scenarios/microtube_snb10.yaml", ["mesh.h=4", "mesh.h_coarse=50"])
    fast, reference = Simulation(s, seed=3), Simulation(s, seed=3, solvers=REFERENCE)
    observed = TransitObserver(), TransitObserver()
    for o, sim in zip(observed, (fast, reference)):
        o.collect(sim)
    worst = 0.0
    for _ in range(fast.n_steps):
        fast.step()
        reference.step()
        for o, sim in zip(observed, (fast, reference)):
            o.collect(sim)
        worst = max(worst, float(np.abs(fast.cells[0].nodes - reference.cells[0].nodes).max()))
        if observed[0].transit_done():
            break
    assert observed[0].transit_done() and observed[1].transit_done()
    assert fast.step_index > 150
    assert worst < 1e-6
    assert np.abs(fast.substrate.v).max() > 0          # the substrate really was loaded



@pytest.mark.parametrize("scheme", ["lagged", "implicit"])
def test_production_and_oracle_solvers_give_the_same_migration(scheme):
    """The migration scenario (four cells, chemotaxis) on a coarser mesh under each
    substrate scheme (lagged: the default), production and oracle solvers: the nodes agree
    to solver tolerance over 60 steps; a lagged step is one triangular solve, an implicit
    one 2-4 preconditioned iterations on average (3.95 measured)."""
    overrides = ["mesh.h=4"] + ([] if scheme == "lagged" else ["substrate.scheme=implicit"])
    s = scenario.load(ROOT / "scenarios/migration.yaml", overrides)
    fast, reference = Simulation(s, seed=2), Simulation(s, seed=2, solvers=REFERENCE)
    assert fast.substrate.scheme == scheme
    worst = 0.0
    for _ in range(60):
        fast.step()
        reference.step()
        worst = max(worst, max(float(np.abs(a.nodes - b.nodes).max())
                               for a, b in zip(fast.cells, reference.cells)))
    assert worst < 1e-6
    assert np.abs(fast.substrate.v).max() > 1e-3            # the substrate really was loaded
    st = fast.substrate.stats
    if scheme == "lagged":
        assert st.total_iterations == st.steps
    else:
        assert 2 * st.steps <= st.total_iterations <= 4 * st.steps
