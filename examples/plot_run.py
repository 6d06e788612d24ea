"""Read a run directory and plot it with pandas and matplotlib.

Opens a run (the directory given as the first argument, else a short ``migration`` run
made here) with `cellshape.open_run`, and draws two panels: the cell shape index
(CSI = 4 pi A / l^2) of every cell against time from the time series (a pandas
DataFrame, one row per cell per output time), and every cell's outline at the first and
the last output time from its node coordinates (um).

Writes ``plot_run/`` (the run, when none is given) and ``plot_run.png``. With
CELLSHAPE_EXAMPLE_SHORT=1 the run made here lasts 1 min of model time instead of 20.

    python3 examples/plot_run.py [RUN_DIR]
"""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import cellshape  # noqa: E402

WRITES = ("plot_run.png", "plot_run/timeseries.csv")

SHORT = os.environ.get("CELLSHAPE_EXAMPLE_SHORT") == "1"


def main() -> None:
    if len(sys.argv) > 1:
        run = cellshape.open_run(sys.argv[1])
    else:
        s = cellshape.load("migration", [f"time.t_end={1 if SHORT else 20}"])
        run = cellshape.run(s, out="plot_run", gif=False, plots=not SHORT)
    ts = run.timeseries
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    for cell, rows in ts.groupby("cell"):
        left.plot(rows.t, rows.csi, label=f"cell {cell} ({rows.phenotype.iloc[0]})")
    left.set(xlabel="t (min)", ylabel="CSI = 4 pi A / l$^2$ (-)", title="cell shape index")
    left.legend(fontsize="small")
    for cell in sorted(ts.cell.unique()):
        nodes = run.nodes(cell)                       # (n_out, N, 2), um
        for k, style in ((0, ":"), (-1, "-")):
            ring = np.vstack([nodes[k], nodes[k][:1]])
            right.plot(ring[:, 0], ring[:, 1], style, color=f"C{cell}")
    right.set(xlabel="x (um)", ylabel="y (um)", aspect="equal",
              title=f"outlines at t = {ts.t.min():g} (dotted) and {ts.t.max():g} min")
    fig.tight_layout()
    fig.savefig("plot_run.png", dpi=120)
    print("status:", run.status, "| cells:", ts.cell.nunique(), "| rows:", len(ts),
          "| written: plot_run.png")


if __name__ == "__main__":
    main()
