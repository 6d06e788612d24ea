"""The compiled kernels: one warm-up (under a lock) loads every kernel a run uses, with
the argument types of real runs, so no process compiles outside the lock."""
import importlib
import pkgutil

from numba.core.registry import CPUDispatcher

import cellshape
from cellshape.runs import warmup
from cellshape.scenario.schema import load
from cellshape.simulation.loop import Simulation


def _kernels():
    found = {}
    for info in pkgutil.walk_packages(cellshape.__path__, "cellshape."):
        if info.name == "cellshape.__main__":
            continue
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == mod.__name__:
                found[f"{info.name[len('cellshape.'):]}.{name}"] = obj
    return found


def test_warm_up_loads_the_kernels_of_every_step():
    warmup.warm_up()
    kernels = _kernels()
    assert len(kernels) >= 8
    before = {name: list(k.signatures) for name, k in kernels.items()}
    for scenario in ("microtube_snb10.yaml", "migration.yaml", "two_cell_contact.yaml"):
        sim = Simulation(load(f"scenarios/{scenario}"), seed=3)
        for _ in range(60):
            sim.step()
        sim.check_polygons()
    after = {name: list(k.signatures) for name, k in kernels.items()}
    new = {name: after[name][len(before[name]):] for name in kernels if after[name] != before[name]}
    assert not new, f"kernels compiled after the warm-up (types it does not cover): {new}"
    # (kernels called only from other kernels are compiled into their callers)
    for name in ("substrate.transport._grid_convect", "substrate.kernels._grid_gradient",
                 "substrate.kernels._grid_known_load", "substrate.kernels._grid_eps_load",
                 "substrate.kernels._lagged_strain", "substrate.kernels._implicit_strain",
                 "substrate.solver._orthogonalise", "substrate.solver._add_combination",
                 "signal._grid_step_load", "coupling._locate",
                 "coupling._interpolate", "coupling._point_load", "coupling._recovered_at"):
        name = "fields." + name
        assert after[name], f"{name} was not used by the steps"
