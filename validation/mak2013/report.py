"""Validation report: the SNB10 Monte Carlo against Mak et al. (2013) and the thesis's findings.

    python validation/mak2013/report.py RESULTS_DIR [--refined REFINED_DIR]
        [--convergence CONVERGENCE_DIR] [--out DIR]

RESULTS_DIR is the output directory of `cellshape montecarlo scenarios/mak2013_snb10.yaml`
(its samples.jsonl and summary.json).  With --refined, a second run of the same Monte Carlo
on a once-refined mesh (validation/mak2013/mesh_refined.yaml: the same seeds, hence the same
drawn parameters sample by sample) is compared with it: mesh independence.

Writes DIR/report.md (default: RESULTS_DIR) with, per mechanism, the simulated P(phase 3)
with its Monte Carlo error and 95% interval, phase-duration medians with 95% intervals, the
experimental values where experiment.yaml has them (and "missing" where it has not), and
whether the thesis's own findings hold:
  1. chemotaxis and V = 10 give the same P(phase 3) within Monte Carlo error;
  2. the phase durations differ little between the mechanisms;
  3. E_c = 1 lengthens phase 3 (ec1_v6_20 against v6_20).
Plus P(phase 3) against the fall-back tolerance and the plots of Figs 7.14-7.15.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import yaml
from scipy import stats

from cellshape.observation.stats import mc_error, wilson_interval

HERE = Path(__file__).resolve().parent
MECHANISMS = ["chemotaxis", "v10", "v6_15", "v6_20"]
PHASES = ["1", "2", "3", "4"]
Z95 = 1.959964


#: Thesis Table 7.6: samples n and "Monte Carlo error of the occurrence of phase 3" e.
THESIS_TABLE_7_6 = {"chemotaxis": (1400, 9.2171e-3), "v10": (1390, 9.7022e-3),
                    "v6_15": (1360, 1.2102e-2), "v6_20": (1378, 1.0621e-2)}


def thesis_implied(n: int, e: float) -> dict:
    """P(phase 3) implied by Table 7.6's n and MC error e, in the two readings of e.

    Absolute error (the standard error of a proportion), e = sqrt(p (1-p) / n):
    p (1 - p) = n e^2, so p = (1 -+ sqrt(1 - 4 n e^2)) / 2 (two roots, p and 1 - p).
    Relative error (thesis chapter 3: r.e. = sigma / (|mu| sqrt(n)), sigma^2 = p (1-p)),
    e = sqrt((1 - p) / (p n)): n e^2 = (1 - p) / p, so p = 1 / (1 + n e^2).
    """
    q = n * e * e
    root = math.sqrt(1.0 - 4.0 * q)
    return {"n": n, "mc_error": e, "n_e2": q,
            "absolute": ((1.0 - root) / 2.0, (1.0 + root) / 2.0),
            "relative": 1.0 / (1.0 + q)}


def relative_error(p: float, n: int) -> float:
    """The thesis's relative MC error of a proportion, sqrt((1 - p) / (p n)) (chapter 3)."""
    return math.sqrt((1.0 - p) / (p * n)) if n and p > 0 else float("nan")


def thesis_section(table: dict) -> tuple[list[str], dict]:
    """Report lines: the thesis-implied P(phase 3) beside ours, both error readings."""
    lines = ["## The thesis's P(phase 3), implied by Table 7.6", "",
             "Table 7.6 states, per mechanism, the number of samples n and the \"Monte Carlo "
             "error of the occurrence of phase 3\" e, not P(phase 3) itself (Fig 7.14 shows it "
             "only as a bar).  For a proportion p the error is sqrt(p(1-p)/n) if absolute, "
             "or sqrt((1-p)/(p n)) if relative, as chapter 3 defines the relative MC error "
             "(r.e. = sigma / (|mu| sqrt n)).  Solving for p:", "",
             "* absolute: p(1-p) = n e^2, p = (1 - sqrt(1 - 4 n e^2)) / 2 or its complement;",
             "* relative: n e^2 = (1-p)/p, p = 1 / (1 + n e^2).", "",
             "| mechanism | n | e | n e^2 | implied P, absolute reading | implied P, relative "
             "reading | ours: P ± absolute MC error | ours: relative MC error | ours: n |",
             "|---|---|---|---|---|---|---|---|---|"]
    implied = {}
    for name, (n, e) in THESIS_TABLE_7_6.items():
        d = thesis_implied(n, e)
        implied[name] = d
        ours = table.get(name)
        if ours is not None and ours[2]:
            p, ea, m = ours
            cells = f"{p:.3f} ± {ea:.3f} | {relative_error(p, m):.3f} | {m}"
            d["ours"] = {"p": p, "absolute_error": ea, "relative_error": relative_error(p, m), "n": m}
        else:
            cells = "- | - | -"
        lines.append(f"| {name} | {n} | {e:.4g} | {d['n_e2']:.4f} | {d['absolute'][0]:.3f} "
                     f"(or {d['absolute'][1]:.3f}) | {d['relative']:.3f} | {cells} |")
    lines += ["", "The thesis does not say which reading it uses; chapter 3 reports both errors "
              "and names the relative one separately, so either is possible.  The experiment's "
              "P(phase 3) stays unknown (see experiment.yaml).", ""]
    return lines, implied


def load_samples(directory: Path) -> dict[str, list[dict]]:
    by_variant: dict[str, list[dict]] = {}
    with open(directory / "samples.jsonl", encoding="utf-8") as fh:
        for line in fh:
            if line.strip():
                r = json.loads(line)
                by_variant.setdefault(r["variant"], []).append(r)
    for recs in by_variant.values():
        recs.sort(key=lambda r: r["index"])
    return by_variant


def ok(records):
    return [r for r in records if r["status"] == "completed"]


def p_phase3(records) -> tuple[float, float, int]:
    good = ok(records)
    n = len(good)
    p = float(np.mean([r["outputs"]["phase3"] for r in good])) if n else float("nan")
    return p, float(mc_error(p, n)) if n else float("nan"), n


def durations(records, phase: str) -> np.ndarray:
    """Phase durations (min) over completed transits in which the phase occurred."""
    vals = [r["outputs"]["phase_durations"][phase] for r in ok(records)
            if r["outputs"].get("transit_complete") and r["outputs"]["phase_durations"][phase] is not None]
    return np.asarray(vals, dtype=float)


def median_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Median and its distribution-free 95% interval (binomial order statistics)."""
    n = len(x)
    if n == 0:
        return (float("nan"),) * 3
    s = np.sort(x)
    lo = int(max(0, math.floor(n / 2 - Z95 * math.sqrt(n) / 2)))
    hi = int(min(n - 1, math.ceil(n / 2 + Z95 * math.sqrt(n) / 2)))
    return float(np.median(s)), float(s[lo]), float(s[hi])


def wilson(p: float, n: int) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion (sensible also at p = 0 or 1)."""
    return wilson_interval(round(p * n), n)


def fmt_p(p, e, n):
    lo, hi = wilson(p, n)
    return f"{p:.3f} ± {e:.3f} (95%: {lo:.3f}-{hi:.3f})"


def shipped_observation() -> str:
    """phases.observe_every (min) of the shipped mak2013_snb10.yaml's variants."""
    from cellshape.studies import montecarlo

    mc = montecarlo.load(HERE.parent.parent / "scenarios" / "mak2013_snb10.yaml")
    values = {v.scenario.phases.observe_every for v in mc.variants.values()}
    return ", ".join("every step" if v is None else f"{v:g}" for v in sorted(values, key=str))


def observation_lines(summary: dict) -> list[str]:
    every = shipped_observation()
    return [f"Observation: the transit is read every `phases.observe_every` = {every} min "
            "(centre, front and rear at fixed times t_0 + m tau, linearly interpolated between "
            "time steps; phases.py).  Read at every step instead, the largest fall-back grows "
            "as dt shrinks (the random walk's increment sigma_rw sqrt(dt) is ~0.26 um at dt = "
            "0.07, the size of the tolerance), so P(phase 3) measured the time step: V = 10, "
            "0.31 / 0.55 / 0.55 at dt = 0.07 / 0.035 / 0.0175 in issue 14.  At a fixed "
            "observation interval it does not (the convergence table below).  The default "
            "0.07 min (4.2 s frames) is the finest interval that is converged at the shipped "
            "dt (a multiple of every dt studied, so the observed random walk has the same law "
            "at every dt) and keeps the shipped cost; coarser frames hide the fall-backs behind "
            "the forward motion between frames (V = 10, an exploratory 150 samples not "
            "regenerated here: P(phase 3) ~0.12-0.20 at 0.14 min, ~0.05 at 0.28 min, ~0 from "
            "0.5 min on, at tolerance 0.5 um), so P(phase 3) is a "
            "property of the model *and* of the observation: quote both with it.  The "
            "experiment's frame interval is not known to us.", ""]


def build_report(results: Path, refined: Path | None, convergence: Path | None = None
                 ) -> tuple[str, dict]:
    samples = load_samples(results)
    experiment = yaml.safe_load((HERE / "experiment.yaml").read_text())
    summary = json.loads((results / "summary.json").read_text())
    lines = ["# SNB10 transit: Monte Carlo against Mak et al. (2013) and the thesis", ""]
    lines += [f"Results: `{results}` (root seed {summary.get('root_seed')}, "
              f"{summary.get('samples')} samples planned per variant).", ""]
    lines += [f"Experiment: {experiment['citation']}.", ""]
    tol = next(iter(summary["variants"].values()))["tolerance"]
    lines += [f"Phase-3 fall-back tolerance: {tol} um (docs/model.md 6). P(phase 3) depends strongly "
              "on it; see the tolerance table below.", ""]
    lines += observation_lines(summary)

    # ---- per mechanism
    lines += ["## P(phase 3) per mechanism", "",
              "| variant | n | P(phase 3) ± MC error (95% interval) | experiment |", "|---|---|---|---|"]
    exp_p = experiment["p_phase3"]
    exp_text = (f"{exp_p['value']} ± {exp_p['error']} ({exp_p['source']})" if exp_p["value"] is not None
                else "missing (1)")
    table = {}
    for name in summary["variants"]:
        p, e, n = p_phase3(samples.get(name, []))
        table[name] = (p, e, n)
        lines.append(f"| {name} | {n} | {fmt_p(p, e, n)} | {exp_text} |")
    if exp_p["value"] is None:
        lines += ["", f"(1) Experimental P(phase 3): {exp_p['missing']}; no comparison is made."]
    lines += ["", "P(phase 3) ± its (absolute) Monte Carlo error sqrt(p(1-p)/n); the 95% interval "
              "is Wilson's.  The relative MC error sqrt((1-p)/(p n)) the thesis uses in chapter 3 "
              "is in the next table.", ""]
    thesis_lines, implied = thesis_section(table)
    lines += thesis_lines
    lines += ["## Phase durations (min; completed transits in which the phase occurs)", "",
              "| variant | " + " | ".join(f"phase {ph}: median (95%), n" for ph in PHASES) + " |",
              "|---|" + "---|" * len(PHASES)]
    medians: dict[str, dict[str, float]] = {}
    for name in summary["variants"]:
        cells = []
        medians[name] = {}
        for ph in PHASES:
            d = durations(samples.get(name, []), ph)
            m, lo, hi = median_ci(d)
            medians[name][ph] = m
            cells.append(f"{m:.2f} ({lo:.2f}-{hi:.2f}), {len(d)}" if len(d) else "none")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| experiment | " + " | ".join(
        f"{v['mean']} ± {v['error']}" if v["mean"] is not None else "missing"
        for v in (experiment["phase_durations_min"][ph] for ph in PHASES)) + " |", "",
        "Experimental durations: " + experiment["phase_durations_min"]["1"]["missing"] + ".", ""]

    # ---- the thesis's findings
    findings = {"thesis_implied_p_phase3": implied}
    lines += ["## The thesis's findings", ""]
    if {"chemotaxis", "v10"} <= table.keys():
        (p1, e1, _), (p2, e2, _) = table["chemotaxis"], table["v10"]
        z = abs(p1 - p2) / math.hypot(e1, e2) if math.hypot(e1, e2) > 0 else float("inf")
        holds = z <= Z95
        findings["chemotaxis_equals_v10"] = {"difference": p1 - p2, "z": z, "holds": holds}
        lines += [f"1. Chemotaxis and V = 10 give the same P(phase 3) within Monte Carlo error: "
                  f"{p1:.3f} vs {p2:.3f}, difference {p1 - p2:+.3f}, |z| = {z:.2f} "
                  f"(same at 95% if |z| <= 1.96): **{'holds' if holds else 'does not hold'}**."]
    mech = [m for m in MECHANISMS if m in medians]
    if len(mech) >= 2:
        spread = {}
        kw = {}
        for ph in PHASES:
            meds = [medians[m][ph] for m in mech if not math.isnan(medians[m][ph])]
            groups = [durations(samples[m], ph) for m in mech]
            groups = [g for g in groups if len(g) >= 3]
            spread[ph] = (max(meds) - min(meds)) / np.median(meds) if len(meds) >= 2 else float("nan")
            kw[ph] = float(stats.kruskal(*groups).pvalue) if len(groups) >= 2 else float("nan")
        holds = all(s <= 0.5 for s in spread.values() if not math.isnan(s))
        findings["durations_differ_little"] = {"relative_spread_of_medians": spread,
                                               "kruskal_p": kw, "holds": holds}
        lines += ["2. Phase durations differ little between mechanisms (criterion stated here: "
                  "the spread of the mechanisms' medians within 50% of their median): "
                  + ", ".join(f"phase {ph} spread {spread[ph]:.0%} (Kruskal-Wallis p = {kw[ph]:.2g})"
                              for ph in PHASES)
                  + f": **{'holds' if holds else 'does not hold'}**. (The durations scale with the "
                  "mechanisms' speeds, so a test of equal distributions can reject while the "
                  "medians stay close.)"]
    if {"ec1_v6_20", "v6_20"} <= samples.keys():
        soft, stiff = durations(samples["ec1_v6_20"], "3"), durations(samples["v6_20"], "3")
        if len(soft) and len(stiff):
            u = stats.mannwhitneyu(soft, stiff, alternative="greater")
            holds = bool(np.median(soft) > np.median(stiff) and u.pvalue < 0.05)
            findings["ec1_lengthens_phase3"] = {"median_ec1": float(np.median(soft)),
                                                "median_ec5": float(np.median(stiff)),
                                                "mann_whitney_p": float(u.pvalue), "holds": holds}
            lines += [f"3. E_c = 1 lengthens phase 3: median {np.median(soft):.2f} min (n = {len(soft)}) "
                      f"vs {np.median(stiff):.2f} min for E_c = 5 (n = {len(stiff)}), one-sided "
                      f"Mann-Whitney p = {u.pvalue:.2g}: **{'holds' if holds else 'does not hold'}**."]
        else:
            lines += ["3. E_c = 1 lengthens phase 3: too few phase-3 transits to compare "
                      f"(E_c = 1: {len(soft)}, E_c = 5: {len(stiff)})."]
        p_soft = p_phase3(samples["ec1_v6_20"])
        lines += [f"   P(phase 3) with E_c = 1: {fmt_p(*p_soft)}."]
    lines += [""]

    # ---- tolerance
    lines += ["## P(phase 3) against the fall-back tolerance", "",
              "Recomputed from each sample's stored largest fall-back (`max_fallback`): "
              "phase 3 <=> max_fallback > tolerance.", ""]
    tolerances = summary["tolerances"]
    lines += ["| tolerance (um) | " + " | ".join(summary["variants"]) + " |",
              "|---|" + "---|" * len(summary["variants"])]
    for k, t in enumerate(tolerances):
        row = []
        for name, v in summary["variants"].items():
            curve = v.get("phase3_vs_tolerance")
            row.append(f"{curve['p'][k]:.3f} ± {curve['mc_error'][k]:.3f}" if curve else "-")
        lines.append(f"| {t} | " + " | ".join(row) + " |")
    lines += [""]

    # ---- mesh independence
    if refined is not None:
        ref = load_samples(refined)
        lines += ["## Mesh independence (the same samples on a once-refined mesh)", "",
                  "| variant | n | P(phase 3) base | P(phase 3) refined | |diff| / MC error | "
                  + " | ".join(f"median phase {ph} base / refined" for ph in PHASES) + " |",
                  "|---|---|---|---|---|" + "---|" * len(PHASES)]
        mesh = {}
        for name, recs in ref.items():
            base = {r["index"]: r for r in samples.get(name, [])}
            pairs = [(base[r["index"]], r) for r in recs if r["index"] in base]
            if not pairs:
                continue
            b = [p[0] for p in pairs]
            f = [p[1] for p in pairs]
            pb, eb, n = p_phase3(b)
            pf, ef, _ = p_phase3(f)
            err = math.hypot(eb, ef)
            ratio = abs(pb - pf) / err if err > 0 else 0.0
            cells, within = [], ratio <= Z95
            for ph in PHASES:
                db, df = durations(b, ph), durations(f, ph)
                mb, lob, hib = median_ci(db)
                mf, lof, hif = median_ci(df)
                cells.append(f"{mb:.2f} / {mf:.2f}")
                if len(db) >= 5 and len(df) >= 5:
                    within &= (lob <= mf <= hib) or (lof <= mb <= hif)
            flips = sum(x["outputs"]["phase3"] != y["outputs"]["phase3"] for x, y in pairs)
            mesh[name] = {"n": n, "p_base": pb, "p_refined": pf, "ratio": ratio,
                          "phase3_flips": flips, "within_mc_error": bool(within)}
            lines.append(f"| {name} | {n} | {pb:.3f} | {pf:.3f} | {ratio:.2f} | " + " | ".join(cells) + " |")
        findings["mesh_independence"] = mesh
        lines += ["", "Within Monte Carlo error (|diff| <= 1.96 MC errors and each median inside the "
                  "other's 95% interval): " + ", ".join(
                      f"{k}: {'yes' if v['within_mc_error'] else 'no'} ({v['phase3_flips']} of {v['n']} "
                      "samples change their phase-3 outcome)" for k, v in mesh.items()), ""]
    if convergence is not None and (convergence / "convergence.md").exists():
        lines += [(convergence / "convergence.md").read_text().rstrip(), "",
                  f"(From `{convergence}`: validation/mak2013/convergence.py.)", ""]
        conv = json.loads((convergence / "convergence.json").read_text())
        findings["dt_convergence"] = {"checks": conv["checks"],
                                      "default_converged": conv["default_converged"]}
    lines += ["## Plots", "", "![P(phase 3)](phase3_probability.png)", "", "![durations](phase_durations.png)", "",
              "![tolerance](phase3_tolerance.png)", ""]
    return "\n".join(lines), findings


def calibration_section(directories: list[Path]) -> tuple[list[str], dict]:
    """Report lines on the worked question of validation/calibration: the posterior of
    sigma_rw and the phase-3 tolerance fitted to Table 7.6's implied P(phase 3), per
    reading of its MC errors (the summary.json of each `cellshape calibrate` directory)."""
    lines = ["## Which sigma_rw and tolerance reproduce Table 7.6? (calibration)", "",
             "`cellshape calibrate validation/calibration/table76_<reading>.yaml` fits the random "
             "walk's sigma_rw (prior U(0.5, 1.5) um/min^(1/2)) and the fall-back tolerance "
             "(prior U(0, 1) um) to the four P(phase 3) Table 7.6 implies, each with its standard "
             "error sqrt(p(1-p)/n) at the thesis's n (ABC-SMC; the method: "
             "docs/howto/calibration.md).", "",
             "| reading | observed P(phase 3): chemotaxis / v10 / v6_15 / v6_20 | sigma_rw: median "
             "(90% interval) | tolerance (um): median (90% interval) | predictive P(phase 3) median "
             "(90% range): chemotaxis / v10 / v6_15 / v6_20 | populations, parameter sets, status |",
             "|---|---|---|---|---|---|"]
    found = {}
    for d in directories:
        summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
        reading = summary["name"].rpartition("_")[2]
        found[reading] = summary
        obs = summary["observed_statistics"]
        pars = summary["parameters"]
        pred = summary.get("predictive", {}).get("statistics", {})

        def post(key):
            p = pars[key]
            return f"{p['median']:.3g} ({p['ci90'][0]:.3g}-{p['ci90'][1]:.3g})"

        preds = " / ".join(f"{pred[k]['predictive_median']:.2f} ({pred[k]['predictive_90'][0]:.2f}-"
                           f"{pred[k]['predictive_90'][1]:.2f})" if k in pred else "-"
                           for k in (f"{m}:p_phase3" for m in MECHANISMS))
        lines.append(f"| {reading} | " + " / ".join(f"{obs[f'{m}:p_phase3']:.3f}" for m in MECHANISMS)
                     + f" | {post('motility.sigma_rw')} | {post('phases.tolerance')} | {preds} | "
                     f"{len(summary['populations'])}, {summary['simulations']['parameter_sets']}, "
                     f"{summary['status']} |")
    lines += ["", "**Answer.** Neither reading is reproduced within its standard errors: the best "
              "particles stay 29-36 combined standard errors away (with 4 transits per mechanism "
              "and particle; 4 transits give P(phase 3) in steps of 0.25). The relative reading "
              "asks for a small tolerance (~0.1 um) and sigma_rw >= 1, the absolute one for a "
              "large tolerance (~0.75 um) and sigma_rw ~0.73.  At sigma_rw = 1 the tolerance "
              "table above settles it: at no tolerance do the four mechanisms take either "
              "reading's values together, since the model orders them chemotaxis > v10 ~ v6_15 > "
              "v6_20 at every tolerance, while the relative reading puts v6_20 above v6_15 and "
              "the absolute one puts v6_15 highest.  sigma_rw and the tolerance move all four "
              "together.  Details: validation/calibration/README.md, section 3.", ""]
    return lines, found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--refined", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--convergence", type=Path, default=None,
                    help="output directory of validation/mak2013/convergence.py (its tables "
                         "are included)")
    ap.add_argument("--calibration", type=Path, nargs="*", default=[],
                    help="`cellshape calibrate` directories of validation/calibration/"
                         "table76_*.yaml (the worked question's answer is included)")
    args = ap.parse_args(argv)
    text, findings = build_report(args.results, args.refined, args.convergence)
    if args.calibration:
        extra, found = calibration_section(args.calibration)
        text = text.replace("## Plots", "\n".join(extra) + "\n## Plots", 1)
        findings["calibration"] = {k: {"parameters": v["parameters"], "status": v["status"]}
                                   for k, v in found.items()}
    out = args.out or args.results
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(text + "\n", encoding="utf-8")
    (out / "findings.json").write_text(json.dumps(findings, indent=2, default=float) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
