"""Does any cell polygon lie inside the microtube's wall solids?  (issue 13)

Runs `scenarios/microtube_snb10.yaml` for seeds 1-4 with `cells[0].E_c` = 5 and 1 (the
tree in the current directory: run it from the repository root with PYTHONPATH=$PWD)
and measures, in every output frame of cells.npz, the area (um^2) of the polygon
intersected with the wall solids (shapely; the solids of each section are the two
rectangles beyond y_axis +- w/2).  Prints one line per run: exit code, status, frames,
the largest area and the number of frames above 1e-3 um^2.

    PYTHONPATH=$PWD python3 validation/microtube/wall_check.py [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

from wallcheck import area_in_walls, wall_solids  # noqa: E402

from cellshape.scenario import load  # noqa: E402
from cellshape.simulation import build_channel  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/cellshape_wall_check", help="run directories")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--E_c", default="5,1")
    args = ap.parse_args()
    path = ROOT / "scenarios/microtube_snb10.yaml"
    ch = build_channel(load(path))
    solids = wall_solids(ch)
    worst = 0.0
    for ec in args.E_c.split(","):
        for seed in args.seeds.split(","):
            out = Path(args.out) / f"ec{ec}_s{seed}"
            r = subprocess.run([sys.executable, "-m", "cellshape", "run", str(path), "--set",
                                f"cells[0].E_c={ec}", "--seed", seed, "--out", str(out),
                                "--no-gif", "-q"], env=dict(os.environ), capture_output=True,
                               text=True)
            status = json.loads((out / "summary.json").read_text())["status"]
            frames = np.load(out / "cells.npz")["cell0"]
            a = np.array([area_in_walls(ch, x, solids) for x in frames])
            worst = max(worst, float(a.max()))
            print(f"E_c={ec} seed={seed}: exit {r.returncode}, {status}, {len(a)} frames, "
                  f"max area in the walls {a.max():.3g} um^2, frames > 1e-3 um^2: "
                  f"{int((a > 1e-3).sum())}", flush=True)
    return 0 if worst <= 1e-3 else 1


if __name__ == "__main__":
    raise SystemExit(main())
