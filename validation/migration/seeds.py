"""The migration figures (issue 14, Fig 7.9) over several seeds.

    python3 validation/migration/seeds.py scenarios/migration.yaml 1,2,3,4,5,6 [KEY=VALUE ...]

Per seed: each cell's lowest and final CSI (-) and final area ratio (-), the time the source
was engulfed (min), and whether all the criteria of tests/test_scenarios_wound.py hold
(every cell dips >= 0.005 below its initial CSI, ends above 0.98 with a smaller area, the
first cell - the softest in migration.yaml - dips below 0.90).
"""
import sys

import numpy as np

from cellshape.geometry import polygon as geometry
from cellshape.scenario import schema as scenario
from cellshape.simulation.loop import Simulation


def one(path: str, seed: int, overrides: list[str]) -> bool:
    sim = Simulation(scenario.load(path, overrides + [f"seed={seed}"]))
    csi_0 = [geometry.csi(c.nodes) for c in sim.cells]
    area_0 = [geometry.area(c.nodes) for c in sim.cells]
    low, t_off = list(csi_0), None
    while sim.step_index < sim.n_steps:
        sim.step()
        low = [min(m, geometry.csi(c.nodes)) for m, c in zip(low, sim.cells)]
        if t_off is None and not np.all(sim.rates > 0):
            t_off = round(sim.t, 2)
    final = [geometry.csi(c.nodes) for c in sim.cells]
    ratio = [geometry.area(c.nodes) / a for c, a in zip(sim.cells, area_0)]
    ok = (all(m <= c - 0.005 for m, c in zip(low, csi_0)) and all(f > 0.98 for f in final)
          and all(r < 1 for r in ratio) and low[0] < 0.90)
    print(f"seed {seed}: lowest CSI {np.round(low, 3)}, final {np.round(final, 3)}, area ratio "
          f"{np.round(ratio, 3)}, source off at t = {t_off} min: {'all hold' if ok else 'not all'}",
          flush=True)
    return ok


if __name__ == "__main__":
    seeds = [int(s) for s in sys.argv[2].split(",")]
    held = sum(one(sys.argv[1], s, sys.argv[3:]) for s in seeds)
    print(f"{held} of {len(seeds)} seeds meet every criterion")
