"""Paired studies of the SNB10 transit statistics: time-step convergence and the mechanisms.

    python validation/mak2013/convergence.py [--out validation/mak2013/results/convergence]
        [--samples 150] [--workers 2] [--studies dt,mechanism]

Every case is a `cellshape montecarlo` run of one variant called ``paired`` of the
microtube_snb10.yaml base with mak2013_snb10.yaml's draws (mu_f ~ U(0.03, 0.06), mu_m ~
U(0.6, 1), root seed 2013).  The seeds of a sample depend only on the root seed, the
variant's name and the sample index (cellshape.studies.montecarlo), so sample i of every case has
the same drawn parameters and the same run seed: the cases are paired, sample by sample.

* ``dt``: V = 10 um/min at time.dt = 0.07 (shipped), 0.035 and 0.0175 min, everything
  else fixed (the transit observed every ``phases.observe_every`` = 0.07 min, the
  scenario default).  Checks (issue 14):
  P(phase 3) of each case within 2.5 combined MC errors of dt/4's, and the median
  phase-3 duration within 15% of dt/4's.
* ``every_step`` (optional, as costly as ``dt``): the same three step sizes read at
  every step (``phases.observe_every: null``), the old dt-dependent reading.
* ``mechanism``: chemotaxis with the shipped gamma = 1e-6, chemotaxis with gamma = 1e-9,
  and V = 10 (the dt = 0.07 case of the dt study), all at the shipped dt.

Each case's Monte Carlo file and results are in OUT/<case>/ (re-running resumes: finished
samples are kept).  Writes OUT/convergence.md (the tables, read by report.py --convergence)
and OUT/convergence.json.  Units: um, min.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
BASE = ROOT / "scenarios" / "microtube_snb10.yaml"
MC_FILE = ROOT / "scenarios" / "mak2013_snb10.yaml"
PHASES = ("1", "2", "3", "4")
V10 = {"motility.mechanism": "velocity", "motility.V": 10, "motility.direction": [1, 0]}
TOLERANCES = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0]
DT = (0.07, 0.035, 0.0175)

#: case name -> (study, the variant's `set`)
CASES = {
    **{f"v10_dt{dt:g}": ("dt", {**V10, "time.dt": dt}) for dt in DT},
    "chemotaxis_gamma1e-6": ("mechanism", {"motility.mechanism": "chemotaxis"}),
    "chemotaxis_gamma1e-9": ("mechanism", {"motility.mechanism": "chemotaxis",
                                           "signal.gamma": 1.0e-9}),
    **{f"v10_dt{dt:g}_every_step": ("every_step", {**V10, "time.dt": dt,
                                                    "phases.observe_every": None})
       for dt in DT},
}
MECHANISM_CASES = ("chemotaxis_gamma1e-6", "chemotaxis_gamma1e-9", "v10_dt0.07")


def mc_file(case: str, directory: Path) -> Path:
    """Write the Monte Carlo file of `case` into `directory` (base path relative to it)."""
    shipped = yaml.safe_load(MC_FILE.read_text())
    _, sets = CASES[case]
    data = {"name": f"convergence_{case}",
            "description": f"issue-14 paired study, case {case}",
            "base": os.path.relpath(BASE, directory),
            "seed": shipped["seed"],
            "samples": 150,
            "parameters": shipped["parameters"],
            "variants": {"paired": {"description": case, "set": sets}},
            "outputs": ["phase3", "phase_durations", "max_fallback", "transit_complete",
                        "hertz_load_max_kpa_um", "wall_stress_max_kpa"],
            "tolerances": TOLERANCES}
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "mc.yaml"
    path.write_text("# written by validation/mak2013/convergence.py\n" + yaml.safe_dump(data, sort_keys=False))
    return path


def run_case(case: str, out: Path, samples: int, workers: int) -> float:
    """Run (or resume) one case with the cellshape CLI of this tree; wall seconds."""
    directory = out / case
    path = mc_file(case, directory)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cellshape", "montecarlo", str(path), "--out",
                    str(directory), "--samples", str(samples), "--workers", str(workers),
                    "--no-plots", "-q"], check=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    (directory / "wall_s.json").write_text(json.dumps({"wall_s": wall, "workers": workers}) + "\n")
    return wall


def load(out: Path, case: str) -> list[dict]:
    path = out / case / "samples.jsonl"
    if not path.exists():
        return []
    recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return sorted(recs, key=lambda r: r["index"])


def stats(records: list[dict]) -> dict:
    """P(phase 3) +- sqrt(p(1-p)/n), phase-duration medians, per-tolerance P, failures."""
    ok = [r for r in records if r["status"] == "completed"]
    n = len(ok)
    p = float(np.mean([r["outputs"]["phase3"] for r in ok])) if n else float("nan")
    med = {}
    for ph in PHASES:
        d = [r["outputs"]["phase_durations"][ph] for r in ok
             if r["outputs"]["transit_complete"] and r["outputs"]["phase_durations"][ph] is not None]
        med[ph] = {"median": float(np.median(d)) if d else None, "n": len(d)}
    mf = np.array([r["outputs"]["max_fallback"] for r in ok], dtype=float)
    curve = {t: float(np.mean(mf > t)) if n else None for t in TOLERANCES}
    return {"n": n, "failures": len(records) - n, "p_phase3": p,
            "mc_error": math.sqrt(p * (1 - p) / n) if n else float("nan"),
            "median_durations": med, "p_vs_tolerance": curve,
            "mean_wall_s": float(np.mean([r["wall_time_s"] for r in records])) if records else None}


def _within(a: dict, ref: dict) -> dict:
    err = math.hypot(a["mc_error"], ref["mc_error"])
    z = abs(a["p_phase3"] - ref["p_phase3"]) / err if err > 0 else 0.0
    m, mr = a["median_durations"]["3"]["median"], ref["median_durations"]["3"]["median"]
    rel = (m - mr) / mr if (m is not None and mr) else float("nan")   # signed
    return {"combined_mc_errors": z, "p_ok": z <= 2.5, "median3_rel_diff": rel,
            "median3_ok": bool(abs(rel) <= 0.15)}


def paired_flips(a: list[dict], b: list[dict]) -> tuple[int, int]:
    """(samples whose phase-3 outcome differs, samples compared) between two paired cases."""
    ib = {r["index"]: r for r in b if r["status"] == "completed"}
    pairs = [(r, ib[r["index"]]) for r in a if r["status"] == "completed" and r["index"] in ib]
    return sum(x["outputs"]["phase3"] != y["outputs"]["phase3"] for x, y in pairs), len(pairs)


def build(out: Path, walls: dict) -> tuple[str, dict]:
    res = {case: stats(load(out, case)) for case in CASES if load(out, case)}
    lines = ["## Time-step convergence (V = 10, paired samples)", "",
             "Each case: the same samples (drawn mu_f, mu_m and run seed, sample by sample), "
             "only `time.dt` (and the observation) changed; tolerance 0.5 um.  Check: P(phase 3) "
             "within 2.5 combined MC errors of dt/4's, median phase-3 duration within 15% of "
             "dt/4's.", "",
             "| observation | dt (min) | n | failed | P(phase 3) ± MC error | vs dt/4: combined MC "
             "errors | median phase 1 / 2 / 3 / 4 (min) | phase 3 vs dt/4 | wall s/sample |",
             "|---|---|---|---|---|---|---|---|---|"]
    checks = {}
    for label, suffix in (("every 0.07 min (default)", ""), ("every step (old)", "_every_step")):
        ref = res.get(f"v10_dt{DT[-1]:g}{suffix}")
        for dt in DT:
            case = f"v10_dt{dt:g}{suffix}"
            if case not in res:
                continue
            r = res[case]
            c = _within(r, ref) if ref else None
            if c is not None:
                checks[case] = c
            meds = " / ".join("-" if r["median_durations"][ph]["median"] is None
                              else f"{r['median_durations'][ph]['median']:.2f}" for ph in PHASES)
            lines.append(
                f"| {label} | {dt:g} | {r['n']} | {r['failures']} | {r['p_phase3']:.3f} ± "
                f"{r['mc_error']:.3f} | " + (f"{c['combined_mc_errors']:.2f} "
                f"({'ok' if c['p_ok'] else 'NO'})" if c else "-") + f" | {meds} | "
                + (f"{c['median3_rel_diff']:+.1%} ({'ok' if c['median3_ok'] else 'NO'})" if c else "-")
                + f" | {r['mean_wall_s']:.2f} |")
    default_ok = all(checks[f"v10_dt{dt:g}"]["p_ok"] and checks[f"v10_dt{dt:g}"]["median3_ok"]
                     for dt in DT if f"v10_dt{dt:g}" in checks)
    lines += ["", f"Converged at the default observation (every check ok): "
              f"**{'yes' if default_ok and checks else 'no'}**.", ""]

    # tolerance sensitivity at the default observation
    lines += ["### P(phase 3) against the tolerance, observed every 0.07 min", "",
              "| tolerance (um) | " + " | ".join(f"dt {dt:g}" for dt in DT) + " |",
              "|---|" + "---|" * len(DT)]
    for t in TOLERANCES:
        cells = []
        for dt in DT:
            r = res.get(f"v10_dt{dt:g}")
            cells.append("-" if r is None else f"{r['p_vs_tolerance'][t]:.3f}")
        lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
    lines += [""]

    # mechanisms
    if all(c in res for c in MECHANISM_CASES):
        a, b, v = (res[c] for c in MECHANISM_CASES)
        lines += ["## Chemotaxis against V = 10: where the difference comes from (paired, dt 0.07)", "",
                  "| case | n | failed | P(phase 3) ± MC error | median phase 1 / 2 / 3 / 4 (min) |",
                  "|---|---|---|---|---|"]
        for case in MECHANISM_CASES:
            r = res[case]
            meds = " / ".join("-" if r["median_durations"][ph]["median"] is None
                              else f"{r['median_durations'][ph]['median']:.2f}" for ph in PHASES)
            lines.append(f"| {case} | {r['n']} | {r['failures']} | {r['p_phase3']:.3f} ± "
                         f"{r['mc_error']:.3f} | {meds} |")
        f6, n6 = paired_flips(load(out, "chemotaxis_gamma1e-6"), load(out, "v10_dt0.07"))
        f9, n9 = paired_flips(load(out, "chemotaxis_gamma1e-9"), load(out, "v10_dt0.07"))
        z6, z9 = _within(a, v)["combined_mc_errors"], _within(b, v)["combined_mc_errors"]
        lines += ["", f"Paired: the phase-3 outcome differs from V = 10's in {f6} of {n6} samples "
                  f"with gamma = 1e-6 (|dP| = {z6:.2f} combined MC errors) and in {f9} of {n9} with "
                  f"gamma = 1e-9 ({z9:.2f}).", "",
                  "The chemotactic drive is a = beta grad c / (|grad c| + gamma) (Eq 7.12): at "
                  "the shipped gamma = 1e-6 and |grad c| ~ 4e-6 in the channel its magnitude is "
                  "|grad c| / (|grad c| + gamma) ~ 0.8 of beta, ~7.5 um/min in the first LC, not "
                  "the 10 um/min of V = 10, so the chemotactic cell is slower and the transit "
                  "differs; with gamma = 1e-9 the factor is 0.9998 (drive ~beta_0 = 10 um/min, "
                  "along the channel) and chemotaxis is V = 10 up to the direction of the drive "
                  "node by node (the nose).  The thesis's "
                  "\"the same in the first 3 digits\" (Table 7.6: chemotaxis and V = 10) thus "
                  "requires a saturated drive (|grad c| >> gamma, e.g. gamma = 1e-9 here) and, "
                  "to agree to 3 digits at all, a Monte Carlo error below 5e-4, i.e. n ~ 1e6 "
                  "samples for p ~ 0.2-0.5, not the thesis's ~1400 (MC error ~1e-2): with 1400 "
                  "samples two identical mechanisms agree to 3 digits only by chance, or if the "
                  "same samples give the same outcome one by one (paired and identical dynamics).",
                  ""]
    out_json = {"cases": res, "checks": checks, "wall_s": walls, "default_converged": default_ok}
    return "\n".join(lines), out_json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "results" / "convergence")
    ap.add_argument("--samples", type=int, default=150)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--studies", default="dt,mechanism",
                    help="comma-separated: dt, mechanism, every_step (the old per-step reading "
                         "at the same three dt: as costly as dt again)")
    ap.add_argument("--report-only", action="store_true", help="only rebuild the tables")
    args = ap.parse_args(argv)
    studies = set(args.studies.split(","))
    walls = {}
    for case in CASES:          # wall time (s) of each case's last run
        f = args.out / case / "wall_s.json"
        if f.exists():
            walls[case] = json.loads(f.read_text())["wall_s"]
    if not args.report_only:
        for case, (study, _) in CASES.items():
            if study in studies or (study == "dt" and "mechanism" in studies and case == "v10_dt0.07"):
                walls[case] = run_case(case, args.out, args.samples, args.workers)
                print(f"{case}: {walls[case]:.0f} s wall", flush=True)
    text, data = build(args.out, walls)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "convergence.md").write_text(text + "\n", encoding="utf-8")
    (args.out / "convergence.json").write_text(json.dumps(data, indent=2, default=float) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
