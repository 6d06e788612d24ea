"""Turning angles, overlap and area of every cell at every step of a scenario (issue 13).

    python3 validation/shapes/turning.py scenarios/two_cell_contact.yaml [KEY=VALUE ...]

Prints how many cell-steps have a node turning outside -45..+120 deg (the range a smooth
membrane keeps; positive = convex), the range met, the area each cell keeps, and asserts
that no two cells overlap in any step.
"""
import sys

import numpy as np

from cellshape.contact import cellcell as contact
from cellshape.geometry import polygon as geometry
from cellshape.scenario import schema as scenario
from cellshape.simulation.loop import Simulation


def main(path: str, overrides: list[str]) -> None:
    sim = Simulation(scenario.load(path, overrides))
    area_0 = [geometry.area(c.nodes) for c in sim.cells]
    outside, rows, lo, hi, first = 0, 0, 0.0, 0.0, []
    while sim.step_index < sim.n_steps:
        sim.step()
        xs = [c.nodes for c in sim.cells]
        for x in xs:
            t = np.degrees(geometry.turning_angles(x))
            rows += 1
            lo, hi = min(lo, t.min()), max(hi, t.max())
            if t.min() < -45 or t.max() > 120:
                outside += 1
                first.append((round(sim.t, 3), round(t.min()), round(t.max())))
        for i in range(len(xs)):
            for k in range(i + 1, len(xs)):
                assert not contact.overlap(xs[i], xs[k], tol=0.0), (sim.t, i, k)
    print(f"cell-steps outside -45..120 deg: {outside} of {rows}; range {lo:.0f}..{hi:.0f} deg; "
          f"first (t min, min deg, max deg): {first[:6]}")
    print("area kept:", [round(float(geometry.area(c.nodes) / a), 3) for c, a in zip(sim.cells, area_0)])


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
