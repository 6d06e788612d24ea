"""The lagged substrate scheme against the implicit one, on every shipped single-run scenario.

Run from the repository root::

    python3 validation/substrate_scheme/compare_schemes.py [--seeds 1,2,3] \
        [--scenarios migration,two_cell_contact] [--t-end MIN] [--json results.json]

The two schemes differ only in the L of the products eps x L of the strain update
(docs/model.md section 4): ``implicit`` uses the new L, ``lagged`` last step's.  Each
scenario is run to its ``t_end`` with both schemes from the same seed, so the random walk's
draws are the same and the difference is the scheme's alone.  Per pair the script reports,
over all steps:

* ``nodes``: the largest distance between a cell node of one run and the same node of the
  other (um);
* ``u``: the largest difference of the substrate displacement at a mesh vertex (um), and
  the largest displacement itself (``u_max``, um);
* ``csi``: the largest difference of a cell's shape index 4 pi A / P^2 (-), the quantity
  of the shape figures;
* ``wound``: the largest difference of the wound area ratio (-), where there is a wound;
* ``switch``: the largest difference of the time a cell starts to differentiate (t_w, min), where
  cells differentiate (a cell that switches in one run and not in the other counts as the
  rest of the run).

Two yardsticks are printed beside it, so that the difference has a scale:

* ``dt error``: the same quantities between the implicit scheme at the scenario's dt and
  at dt / 2, without the random walk (``motility.sigma_rw=0``, so the runs are
  comparable step for step): the time discretisation error both schemes already carry.
  The lagged scheme is compared with the dt / 2 run in the same way (``lagged vs dt/2``).
* ``seeds``: the same quantities between the implicit runs of two consecutive seeds: what
  the random walk alone moves.

The decision record ``docs/decisions/substrate-scheme.md`` holds a run of this script.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from cellshape.geometry import polygon as geometry
from cellshape.scenario import schema as scenario
from cellshape.simulation.loop import Simulation

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ["migration", "two_cell_contact", "differentiation", "differentiation_control",
             "microtube_snb10", "microtube_periodic"]


def trajectory(name: str, overrides: list[str]) -> dict[str, list[np.ndarray]]:
    """Every step's cell nodes, substrate displacement and wound area ratio of one run."""
    sim = Simulation(scenario.load(str(ROOT / "scenarios" / f"{name}.yaml"), overrides))
    out = {"nodes": [], "u": [], "wound": [], "csi": [], "t_end": sim.n_steps * sim.dt,
           "switch": [None] * len(sim.cells)}
    while sim.step_index < sim.n_steps:
        sim.step()
        out["nodes"].append(np.concatenate([c.nodes for c in sim.cells]))
        out["csi"].append(np.array([geometry.csi(c.nodes) for c in sim.cells]))
        for i, st in enumerate(sim.states):
            if out["switch"][i] is None and st.t_w is not None:
                out["switch"][i] = st.t_w
        out["u"].append(sim.substrate.u.copy())
        if sim.wound is not None:
            out["wound"].append(geometry.area(sim.wound) / sim.wound_area_initial)
    return out


def difference(a: dict, b: dict, stride_a: int = 1, stride_b: int = 1) -> dict[str, float]:
    """Largest differences of two trajectories at their common times (every stride-th step)."""
    na, nb = a["nodes"][stride_a - 1::stride_a], b["nodes"][stride_b - 1::stride_b]
    ua, ub = a["u"][stride_a - 1::stride_a], b["u"][stride_b - 1::stride_b]
    n = min(len(na), len(nb))
    d = {"nodes": max(float(np.max(np.linalg.norm(x - y, axis=1))) if len(x) == len(y)
                      else float("nan") for x, y in zip(na[:n], nb[:n])),
         "u": max(float(np.max(np.linalg.norm(x - y, axis=1))) for x, y in zip(ua[:n], ub[:n])),
         "u_max": max(float(np.max(np.linalg.norm(x, axis=1))) for x in ua[:n]),
         "csi": max(float(np.max(np.abs(x - y))) for x, y in
                    zip(a["csi"][stride_a - 1::stride_a][:n], b["csi"][stride_b - 1::stride_b][:n]))}
    if any(t is not None for t in a["switch"] + b["switch"]):
        d["switch"] = max(abs((a["t_end"] if x is None else x) - (b["t_end"] if y is None else y))
                          for x, y in zip(a["switch"], b["switch"]))
    if a["wound"]:
        wa, wb = a["wound"][stride_a - 1::stride_a], b["wound"][stride_b - 1::stride_b]
        d["wound"] = max(abs(x - y) for x, y in zip(wa[:n], wb[:n]))
    return d


def compare(name: str, seeds: list[int], t_end: float | None = None) -> dict:
    """One scenario's row: the paired differences per seed, between seeds, and without the
    walk against the implicit scheme at dt / 2 (t_end: run only this long, min)."""
    dt = scenario.load(str(ROOT / "scenarios" / f"{name}.yaml")).time.dt
    row = {"scenario": name, "lagged_vs_implicit": [], "seeds": []}
    runs = {}
    short = [] if t_end is None else [f"time.t_end={t_end!r}"]
    for seed in seeds:
        imp = trajectory(name, short + [f"seed={seed}", "substrate.scheme=implicit"])
        lag = trajectory(name, short + [f"seed={seed}", "substrate.scheme=lagged"])
        row["lagged_vs_implicit"].append(difference(lag, imp))
        runs[seed] = imp
    row["seeds"] = [difference(runs[s], runs[t]) for s, t in zip(seeds, seeds[1:])]
    quiet = short + ["motility.sigma_rw=0", f"seed={seeds[0]}"]
    imp = trajectory(name, quiet + ["substrate.scheme=implicit"])
    lag = trajectory(name, quiet + ["substrate.scheme=lagged"])
    half = trajectory(name, quiet + ["substrate.scheme=implicit", f"time.dt={dt / 2!r}"])
    row["dt_error"] = difference(imp, half, 1, 2)
    row["lagged_vs_half"] = difference(lag, half, 1, 2)
    row["lagged_vs_implicit_quiet"] = difference(lag, imp)
    return row


def worst(rows: list[dict], key: str) -> float:
    values = [r[key] for r in rows if key in r and np.isfinite(r[key])]
    return max(values) if values else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--t-end", type=float, default=None, help="run only this long (min; "
                    "default: each scenario's t_end)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    rows, nan = [], float("nan")
    print(f"{'scenario':24s} {'quantity':8s} {'lagged-implicit':>16s} {'(no walk)':>10s} "
          f"{'dt error':>10s} {'lagged-dt/2':>12s} {'seeds':>10s}")
    for name in a.scenarios.split(","):
        row = compare(name, seeds, a.t_end)
        rows.append(row)
        for q, unit in (("nodes", "um"), ("u", "um"), ("csi", "-"), ("wound", "-"),
                        ("switch", "min")):
            if all(q not in r for r in row["lagged_vs_implicit"] + [row["dt_error"]]):
                continue
            print(f"{name:24s} {q:8s} {worst(row['lagged_vs_implicit'], q):16.3g} "
                  f"{row['lagged_vs_implicit_quiet'].get(q, nan):10.3g} "
                  f"{row['dt_error'].get(q, nan):10.3g} {row['lagged_vs_half'].get(q, nan):12.3g} "
                  f"{worst(row['seeds'], q):10.3g}  ({unit})")
        print(f"{name:24s} {'u_max':8s} {row['dt_error']['u_max']:16.3g}  (um, largest "
              "substrate displacement)", flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
