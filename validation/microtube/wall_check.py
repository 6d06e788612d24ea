"""Does any cell polygon lie inside the microtube's wall solids?  (issue 13)

Runs `scenarios/microtube_snb10.yaml` (or --scenario) for seeds 1-4 with `cells[0].E_c`
= 5 and 1 (the tree in the current directory: run it from the repository root with
PYTHONPATH=$PWD), with any --set overrides (e.g. a tapered `channel.segments` profile),
and measures, in every output frame of cells.npz, the area (um^2) of the polygon
intersected with the wall solids of the rebuilt profile (shapely, tests/wallcheck.py;
the solids of each section are the two quadrilaterals beyond its walls, sloped in a
taper) and the largest distance (um) of a node beyond a wall.  Prints one line per run:
exit code, status, transit, frames, the largest area, the number of frames above
1e-3 um^2 and the deepest node.  Exit 1 if any area exceeds 1e-3 um^2 or a node lies
more than 1e-6 um inside a wall.

    PYTHONPATH=$PWD python3 validation/microtube/wall_check.py [--out DIR] \
        [--set 'channel.segments=[{length: 40, width: 15}, {length: 10, width: 15, width_end: 3.3}, ...]']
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

from wallcheck import area_in_walls, node_depth, wall_solids  # noqa: E402

from cellshape.scenario.schema import load  # noqa: E402
from cellshape.simulation.loop import build_channel  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/cellshape_wall_check", help="run directories")
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--E_c", default="5,1")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios/microtube_snb10.yaml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    help="a scenario override, as for cellshape run (repeatable)")
    args = ap.parse_args()
    path = Path(args.scenario)
    ch = build_channel(load(path, args.overrides))
    sets = [a for o in args.overrides for a in ("--set", o)]
    solids = wall_solids(ch)
    worst = deepest = 0.0
    for ec in args.E_c.split(","):
        for seed in args.seeds.split(","):
            out = Path(args.out) / f"ec{ec}_s{seed}"
            r = subprocess.run([sys.executable, "-m", "cellshape", "run", str(path), *sets,
                                "--set", f"cells[0].E_c={ec}", "--seed", seed, "--out",
                                str(out), "--no-gif", "-q"], env=dict(os.environ),
                               capture_output=True, text=True)
            summary = json.loads((out / "summary.json").read_text())
            frames = np.load(out / "cells.npz")["cell0"]
            a = np.array([area_in_walls(ch, x, solids) for x in frames])
            depth = max(node_depth(ch, x) for x in frames)
            worst = max(worst, float(a.max()))
            deepest = max(deepest, depth)
            print(f"E_c={ec} seed={seed}: exit {r.returncode}, {summary['status']}, transit "
                  f"{summary.get('transit_complete')}, {len(a)} frames, "
                  f"max area in the walls {a.max():.3g} um^2, frames > 1e-3 um^2: "
                  f"{int((a > 1e-3).sum())}, deepest node {depth:.3g} um", flush=True)
    return 0 if worst <= 1e-3 and deepest <= 1e-6 else 1


if __name__ == "__main__":
    raise SystemExit(main())
