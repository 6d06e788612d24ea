"""Where a Monte Carlo sample's step goes: the triangular solves, the other compiled kernels
and the rest (Python and numpy between them), for the SNB10 transit of Table 7.6.

Run from the repository root::

    python benchmarks/step_floor.py [--mechanism chemotaxis|velocity] [--samples 8]

One sample of `scenarios/mak2013_snb10.yaml` (mu_f = 0.045, mu_m = 0.8; chemotaxis, or the
v10 variant's fixed V = 10 um/min) is run ``--samples`` times through the Monte Carlo's
`run_sample` (seeds 10, 11, ...): first unprofiled, for the step's CPU time, then under
cProfile, for each compiled kernel's own time (every numba dispatcher of the package).
Printed per step: the unprofiled step, the solves, the other kernels (the largest listed)
and what is left, the part a step with no Python between its kernels would not pay.
"""
from __future__ import annotations

import argparse
import cProfile
import importlib
import pkgutil
import pstats
import time

import numba

import cellshape
from cellshape.scenario import schema as scenario
from cellshape.studies.montecarlo.execution import run_sample

MECHANISMS = {"chemotaxis": ["motility.mechanism=chemotaxis"],
              "velocity": ["motility.mechanism=velocity", "motility.V=10", "motility.direction=[1,0]"]}


def kernels() -> dict[tuple[str, int], str]:
    """(file, first line) -> name of every numba dispatcher in the package's modules."""
    found = {}
    for m in pkgutil.walk_packages(cellshape.__path__, "cellshape."):
        if m.name.endswith("__main__") or ".cli" in m.name:
            continue
        for name, obj in vars(importlib.import_module(m.name)).items():
            if isinstance(obj, numba.core.registry.CPUDispatcher):
                code = obj.py_func.__code__
                found[(code.co_filename, code.co_firstlineno)] = f"{m.name}.{name}"
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mechanism", choices=sorted(MECHANISMS), default="chemotaxis")
    ap.add_argument("--samples", type=int, default=8)
    a = ap.parse_args(argv)
    s = scenario.load("scenarios/microtube_snb10.yaml", MECHANISMS[a.mechanism]
                      + ["channel.mu_f=0.045", "motility.mu_m=0.8"])
    data = s.to_dict()
    run_sample(data, 1, [])                      # compiles or loads the kernels
    names = kernels()
    start = time.thread_time()
    for k in range(a.samples):
        run_sample(data, 10 + k, [])
    cpu = time.thread_time() - start
    profile = cProfile.Profile()
    profile.enable()
    for k in range(a.samples):
        run_sample(data, 10 + k, [])
    profile.disable()
    stats = pstats.Stats(profile).stats
    steps = next(v[1] for (f, _, n), v in stats.items()
                 if n == "step" and f.endswith("simulation/loop.py"))
    own = {names[(f, line)]: v[2] for (f, line, _), v in stats.items() if (f, line) in names}
    solves = sum(t for name, t in own.items() if name.endswith("_block_solve"))
    others = sum(t for name, t in own.items() if not name.endswith("_block_solve"))
    ms = 1e3 / steps
    step = cpu * ms
    print(f"{a.mechanism}: {steps / a.samples:.0f} steps a sample; per step (ms, CPU): "
          f"step {step:.3f}, triangular solves {solves * ms:.3f}, other compiled kernels "
          f"{others * ms:.3f}, the rest {step - (solves + others) * ms:.3f}")
    for name, t in sorted(own.items(), key=lambda kv: -kv[1])[:12]:
        print(f"    {name:64s} {t * ms:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
