"""The forces stage alone (`Simulation._load`: traction, contact masks, Hertz law, point
order) against the number of cells.

Run from the repository root (or with PYTHONPATH naming another checkout to A/B it)::

    python benchmarks/forces_stage.py

Cases: the shipped migration (4 cells, 3 steps in) and two_cell_contact (60 steps in,
both cells touching), and `many_cells.py`'s 4, 16 and 64 cells (3 steps in).  Each is timed
as the minimum of 7 repeats of 30 calls on the same state; printed in us, and per cell.
"""
from __future__ import annotations

import os
import sys
import timeit
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
if "PYTHONPATH" not in os.environ:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import many_cells  # noqa: E402
import cellshape  # noqa: E402
from cellshape.scenario import schema as scenario, shipped  # noqa: E402
from cellshape.simulation.loop import Simulation  # noqa: E402

CASES = (("migration", 3), ("two_cell_contact", 60), ("n4", 3), ("n16", 3), ("n64", 3))


def main() -> int:
    cellshape.warm_up()
    for name, pre in CASES:
        s = (many_cells.case(int(name[1:]), 20) if name.startswith("n")
             else scenario.load(shipped.directory() / f"{name}.yaml"))
        sim = Simulation(s, seed=1)
        for _ in range(pre):
            sim.step()
        frames = sim._frames()
        loads = sim._load(frames)
        t = min(timeit.repeat(lambda: sim._load(frames), number=30, repeat=7)) / 30 * 1e6
        touching = int(sum(f > 0 for f in loads.contact_force))
        print(f"{name:18s} cells {len(sim.cells):3d} touching {touching:3d}  forces stage "
              f"{t:8.1f} us  per cell {t / len(sim.cells):7.1f} us", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
