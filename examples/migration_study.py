"""A migration study in Python: how the cell's stiffness E_c changes its shape.

Runs the shipped ``migration`` scenario (four cells migrating to a point source, thesis
section 7.3.2) once per value of the first cell's elasticity E_c (1/min), reads each
run's time series as a pandas DataFrame and tabulates every cell's lowest cell shape index
(CSI = 4 pi A / l^2; 1 for a circle). A softer cell deforms more: its lowest CSI is lower.

Writes ``migration_study/E_c=<value>/`` (one run directory each) and
``migration_study.csv`` (columns E_c, cell, csi_min). With CELLSHAPE_EXAMPLE_SHORT=1 it
runs 1 min of model time for two values (a smoke test) instead of 10 min for four.

    python3 examples/migration_study.py
"""
import os

import pandas as pd

import cellshape

WRITES = ("migration_study.csv", "migration_study/E_c=1/timeseries.csv")

SHORT = os.environ.get("CELLSHAPE_EXAMPLE_SHORT") == "1"
VALUES = (1, 8) if SHORT else (0.5, 1, 2, 8)
T_END = 1 if SHORT else 10                       # min of model time


def main() -> None:
    base = cellshape.load("migration", [f"time.t_end={T_END}"])
    rows = []
    for E_c in VALUES:
        s = base.with_(**{"cells[0].E_c": E_c})           # validated as --set is
        r = cellshape.run(s, out=f"migration_study/E_c={E_c:g}", gif=False,
                          plots=not SHORT)
        if r.status != "completed":
            raise SystemExit(f"E_c = {E_c}: the run {r.status}: {r.summary.get('reason')}")
        csi_min = r.timeseries.groupby("cell").csi.min()
        rows += [{"E_c": E_c, "cell": cell, "csi_min": value} for cell, value in csi_min.items()]
    table = pd.DataFrame(rows)
    table.to_csv("migration_study.csv", index=False)
    # one row per E_c of cell 0, one column per cell
    print(table.pivot(index="E_c", columns="cell", values="csi_min").round(4))


if __name__ == "__main__":
    main()
