"""Fig 7.13 trends of the SNB10 microtube scenario over seeds (thesis section 7.3.5).

Runs ``scenarios/microtube_snb10.yaml`` (or another scenario) for seeds 0..n-1 through
``cellshape.runs.runner.run`` with every step recorded, and prints per seed and over seeds:

* CSI while the cell is wholly inside an LC (thesis: "stays stable around 0.95");
* where the CSI minimum, the speed minimum and the pressure maximum fall (thesis: all
  three while the cell is in the SNB);
* the mean speed while wholly in each LC (thesis: 6-20 um/min) and the spread of the
  1-min windowed speed there;
* the pressure peak (thesis: ~12 kPa), the transit time (front entering the first LC to
  front at the exit), the Mak phase events, and the wall time per step.

Speeds are centre speeds over a centred window (default 1 min): the per-step speed is
dominated by the random walk (sigma_rw / sqrt(dt) ~ 3.8 um/min per component).
The speed minimum is searched from the front entering the channel to the front
reaching the exit, so the start-up from rest in the reservoir does not count.

Usage::

    python validation/microtube/trends.py [--seeds 20] [--window 1.0] [--set key=value ...]
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from cellshape.runs import runner
from cellshape.scenario import schema as scenario
from cellshape.observation.trends import sections, window_speed

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "microtube_snb10.yaml"


def series(rec) -> dict:
    """Per-output-step arrays of cell 0 from a runner Recorder."""
    cols = rec.columns
    rows = [r for r in rec.rows if r[1] == 0]
    get = lambda k: np.array([r[cols.index(k)] for r in rows], dtype=float)  # noqa: E731
    return {k: get(k) for k in ("t", "x", "y", "csi", "hertz_load", "front", "rear",
                                "contact_length", "phase")}


def trends(s: scenario.Scenario, seed: int, window: float = 1.0) -> dict:
    """One run's Fig 7.13 numbers (see the module docstring)."""
    if s.time.output_every != 1:
        s = s.replace(time=dataclasses.replace(s.time, output_every=1))
    tic = time.perf_counter()
    summary, rec = runner.run(s, None, seed=seed, gif=False, plots=False, progress=False)
    wall = time.perf_counter() - tic
    a = series(rec)
    c = s.channel
    x_end = c.x_start + c.lc_length_before + c.snb_length + c.lc_length_after
    s0, s1 = c.x_start + c.lc_length_before, c.x_start + c.lc_length_before + c.snb_length
    m = sections(a["front"], a["rear"], x_start=c.x_start, s0=s0, s1=s1, x_end=x_end)
    v = window_speed(a["t"], np.c_[a["x"], a["y"]], window)
    ev = summary["phase_events"]
    during = (a["front"] >= c.x_start) & (a["front"] < x_end)          # in the channel
    ok = during & np.isfinite(v)

    def mean_speed(mask):
        i = np.flatnonzero(mask)
        return float((a["x"][i[-1]] - a["x"][i[0]]) / (a["t"][i[-1]] - a["t"][i[0]])) \
            if i.size > 2 else float("nan")

    def at(arg):
        return {k: bool(m[k][arg]) for k in ("lc1", "snb", "lc2")} | {"x": float(a["x"][arg])}

    i_csi = int(np.argmin(np.where(during, a["csi"], np.inf)))
    i_v = int(np.argmin(np.where(ok, v, np.inf)))
    i_p = int(np.argmax(np.where(during, a["hertz_load"], -np.inf)))
    lc_v = v[m["lc"] & np.isfinite(v)]
    return {
        "seed": seed,
        "status": summary["status"],
        "exited": ev["exit"] is not None,
        "transit": None if ev["exit"] is None or ev["enter"] is None else ev["exit"] - ev["enter"],
        "events": ev,
        "phase3": summary["phase3"],
        "max_fallback": summary["max_fallback"],
        "csi_lc": float(np.mean(a["csi"][m["lc"]])) if m["lc"].any() else float("nan"),
        "csi_lc_range": (float(a["csi"][m["lc"]].min()), float(a["csi"][m["lc"]].max()))
        if m["lc"].any() else (np.nan, np.nan),
        "csi_min": float(a["csi"][i_csi]), "csi_min_at": at(i_csi),
        "v_min": float(v[i_v]), "v_min_at": at(i_v),
        "p_max": float(a["hertz_load"][i_p]), "p_max_at": at(i_p),
        "v_lc1": mean_speed(m["lc1"]), "v_lc2": mean_speed(m["lc2"]),
        "v_lc_p5_p95": (float(np.percentile(lc_v, 5)), float(np.percentile(lc_v, 95)))
        if lc_v.size else (np.nan, np.nan),
        "steps": summary["steps"], "wall_s": wall,
        "ms_per_step": 1e3 * wall / max(1, summary["steps"]),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--window", type=float, default=1.0, help="speed window (min)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    s = scenario.load(args.scenario, args.overrides)
    print(f"scenario {args.scenario} {' '.join(args.overrides)}; speed window {args.window} min")
    print("seed exit transit  csiLC  csiMin@  vMin@      pMax@       vLC1  vLC2  vLC p5-p95   p3  ms/step")
    res = []
    for seed in range(args.seeds):
        r = trends(s, seed, args.window)
        res.append(r)
        where = lambda d: "SNB" if d["snb"] else ("LC1" if d["lc1"] else ("LC2" if d["lc2"] else "mix"))  # noqa: E731
        tt = float("nan") if r["transit"] is None else r["transit"]
        print(f"{seed:4d} {str(r['exited'])[0]:>4} {tt:7.2f} {r['csi_lc']:6.3f} "
              f"{r['csi_min']:5.3f}@{where(r['csi_min_at'])} {r['v_min']:5.2f}@{where(r['v_min_at'])} "
              f"{r['p_max']:6.2f}@{where(r['p_max_at'])} {r['v_lc1']:6.2f} {r['v_lc2']:5.2f} "
              f"{r['v_lc_p5_p95'][0]:5.2f}-{r['v_lc_p5_p95'][1]:5.2f} {str(r['phase3'])[0]:>4} "
              f"{r['ms_per_step']:6.1f}", flush=True)
    arr = lambda k: np.array([np.nan if r[k] is None else r[k] for r in res], float)  # noqa: E731
    n = len(res)
    print(f"\nover {n} seeds:")
    print(f"  transited (front reached the exit): {sum(r['exited'] for r in res)}/{n}; "
          f"transit time {np.nanmean(arr('transit')):.2f} +- {np.nanstd(arr('transit')):.2f} min")
    print(f"  CSI wholly in an LC: mean {np.nanmean(arr('csi_lc')):.3f} "
          f"(per-seed {np.nanmin(arr('csi_lc')):.3f}-{np.nanmax(arr('csi_lc')):.3f})")
    for key, label in (("csi_min_at", "CSI minimum"), ("v_min_at", "speed minimum"),
                       ("p_max_at", "pressure maximum")):
        print(f"  {label} while overlapping the SNB: {sum(r[key]['snb'] for r in res)}/{n}")
    print(f"  CSI min {np.mean(arr('csi_min')):.3f}; speed min {np.mean(arr('v_min')):.2f} um/min; "
          f"pressure peak {np.mean(arr('p_max')):.2f} kPa (per-seed {np.min(arr('p_max')):.2f}-"
          f"{np.max(arr('p_max')):.2f})")
    print(f"  mean speed wholly in LC1 {np.nanmean(arr('v_lc1')):.2f}, LC2 {np.nanmean(arr('v_lc2')):.2f} um/min "
          f"(per-seed {np.nanmin(np.r_[arr('v_lc1'), arr('v_lc2')]):.2f}-"
          f"{np.nanmax(np.r_[arr('v_lc1'), arr('v_lc2')]):.2f})")
    print(f"  phase 3 (tolerance {s.phases.tolerance} um): {sum(r['phase3'] for r in res)}/{n}")
    print(f"  wall time per step {np.median(arr('ms_per_step')):.1f} ms (median), "
          f"per run {np.median(arr('wall_s')):.2f} s")


if __name__ == "__main__":
    main()
