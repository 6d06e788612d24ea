"""A ParaView export: the fields and the cells of a run as a VTK time series.

Runs the shipped ``migration`` scenario with ``vtk=True`` (as ``cellshape run --vtk``),
which writes ``fields.pvd`` and ``fields/*.vtu`` into the run directory while the run
goes: the triangle mesh (um) with the signal ``c``, the substrate's velocity ``v``
(um/min), displacement ``u`` (um) and effective strain ``eps``, and one polygon per cell
with its ``cell`` index, ``phenotype`` code and ``csi``. The series is read back with
meshio (a dependency of cellshape) and summarised, one row per written time step: the
largest substrate displacement |u| (um), the largest signal value and the cells' lowest
CSI. Open ``paraview_run/fields.pvd`` in ParaView and press play to see it.

Writes ``paraview_run/`` (with fields.pvd and fields/) and prints the table. With
CELLSHAPE_EXAMPLE_SHORT=1 it runs 0.5 min of model time, keeping every output time,
instead of 10 min keeping every 5th.

    python3 examples/paraview_export.py
"""
import os
import re
from pathlib import Path

import meshio
import numpy as np
import pandas as pd

import cellshape

WRITES = ("paraview_run/fields.pvd", "paraview_run/fields/step_00000.vtu",
          "paraview_run/fields/cells_00000.vtu")

SHORT = os.environ.get("CELLSHAPE_EXAMPLE_SHORT") == "1"


def main() -> None:
    s = cellshape.load("migration", [f"time.t_end={0.5 if SHORT else 10}"])
    run = cellshape.run(s, out="paraview_run", gif=False, plots=not SHORT, vtk=True,
                        vtk_every=1 if SHORT else 5)
    pvd = (run.path / "fields.pvd").read_text(encoding="utf-8")
    # each time step lists part 0 (the mesh fields) and part 1 (the cells)
    steps = re.findall(r'timestep="([^"]+)" part="0" file="([^"]+)"', pvd)
    cells = dict(re.findall(r'timestep="([^"]+)" part="1" file="([^"]+)"', pvd))
    rows = []
    for t, name in steps:
        mesh = meshio.read(run.path / name)
        polygons = meshio.read(run.path / cells[t])
        rows.append({"t (min)": float(t),
                     "max |u| (um)": np.linalg.norm(mesh.point_data["u"], axis=1).max(),
                     "max c": mesh.point_data["c"].max(),
                     "min csi": min(float(block.min()) for block in polygons.cell_data["csi"])})
    table = pd.DataFrame(rows)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"{len(steps)} time steps; open {Path(run.path, 'fields.pvd')} in ParaView")


if __name__ == "__main__":
    main()
