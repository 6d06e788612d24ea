"""Simulations of the same mesh and parameters share their field solvers' set-up (a
Monte Carlo worker assembles and factorises once): the runs are the same as with solvers
built anew, and the shared operators are never changed by a run."""
import numpy as np

from cellshape.simulation import loop as simm, setup
from cellshape.scenario.schema import load

SNB10 = "scenarios/microtube_snb10.yaml"


def _run(sim, steps):
    for _ in range(steps):
        sim.step()
    return np.concatenate([c.nodes for c in sim.cells]), sim.substrate.v.copy(), sim.signal.c.copy()


def test_cached_solvers_give_the_runs_of_new_ones():
    s = load(SNB10)
    setup._SOLVERS.clear()
    first = _run(simm.Simulation(s, seed=4), 120)            # builds and caches
    assert len(setup._SOLVERS) == 1
    signal0, substrate0 = next(iter(setup._SOLVERS.values()))
    K0 = substrate0.solver.ops.K0.copy()
    again = _run(simm.Simulation(s, seed=4), 120)            # from the cache, after a run
    for a, b in zip(first, again):
        assert np.array_equal(a, b)
    # the cached solvers are still at rest and their operators unchanged
    assert not substrate0.v.any() and not substrate0._e.any() and not signal0.c.any()
    assert (substrate0.solver.ops.K0 != K0).nnz == 0
    setup._SOLVERS.clear()
    new = _run(simm.Simulation(s, seed=4), 120)              # built anew
    for a, b in zip(first, new):
        assert np.array_equal(a, b)


def test_the_cache_is_keyed_by_what_defines_the_operators():
    setup._SOLVERS.clear()
    simm.Simulation(load(SNB10), seed=1)
    simm.Simulation(load(SNB10, ["seed=9", "cells.0.centre=[134, 201]"]), seed=9)
    assert len(setup._SOLVERS) == 1                            # same fields: shared
    soft = simm.Simulation(load(SNB10, ["substrate.E_s=50"]), seed=1)
    assert len(setup._SOLVERS) == 2 and soft.substrate.params.E == 50.0
    fine = simm.Simulation(load(SNB10, ["mesh.h=3"]), seed=1)
    assert len(setup._SOLVERS) == 3 and fine.mesh.n_vertices != soft.mesh.n_vertices
    for k in range(setup._SOLVERS_KEPT + 2):                   # bounded: the oldest go first
        simm.Simulation(load(SNB10, [f"time.dt={0.07 - 0.001 * (k + 1)}"]), seed=1)
    assert len(setup._SOLVERS) == setup._SOLVERS_KEPT
    setup._SOLVERS.clear()
