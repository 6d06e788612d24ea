"""Per-variant summaries of the recorded samples: P(phase 3), its error, statistics; and
the model against observed transits (`observed_table`)."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ...observation.stats import mc_error, wilson_interval
from . import observed as observed_csv

if TYPE_CHECKING:
    from .spec import MonteCarlo


def _stats(values: Sequence[float]) -> dict:
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "sd": None, "median": None, "q1": None, "q3": None,
                "min": None, "max": None}
    q1, med, q3 = np.percentile(x, [25, 50, 75])
    return {"n": int(x.size), "mean": float(x.mean()),
            "sd": float(x.std(ddof=1)) if x.size > 1 else None,
            "median": float(med), "q1": float(q1), "q3": float(q3),
            "min": float(x.min()), "max": float(x.max())}


def _by_variant(mc: MonteCarlo, records: Iterable[dict], samples: int) -> dict[str, list[dict]]:
    """Records of the current definition with index < samples, once per (variant, index)."""
    out: dict[str, dict[int, dict]] = {v: {} for v in mc.variants}
    for r in records:
        v = mc.variants.get(r["variant"])
        if v is None or r["definition"] != v.fingerprint or r["index"] >= samples:
            continue
        out[r["variant"]].setdefault(r["index"], r)
    return {v: [rs[i] for i in sorted(rs)] for v, rs in out.items()}


def _ok(record: dict) -> bool:
    return record["status"] == "completed" and record["outputs"] is not None


def _durations(ok: list[dict]) -> tuple[list[dict], str]:
    """Samples whose phase durations are final (transit complete) when that is recorded."""
    if ok and all("transit_complete" in r["outputs"] for r in ok):
        return [r for r in ok if r["outputs"]["transit_complete"]], "completed transits"
    return ok, "all completed runs"


def duration_values(chosen: list[dict]) -> dict[str, list[float]]:
    """{phase: the durations (min) of the samples `chosen` (`_durations`) where it occurred}."""
    return {ph: [d for d in ((r["outputs"]["phase_durations"] or {}).get(ph) for r in chosen)
                 if d is not None] for ph in ("1", "2", "3", "4")}


def _per_barrier(ok: list[dict]) -> list[dict]:
    """P(phase 3) and phase durations per barrier index b (the runs' summary `barriers`).

    P(phase 3) at barrier b is over the samples that reached it (front at its s0), with its
    Monte Carlo error and 95% Wilson interval; the durations are over the samples whose
    stretch of barrier b is complete (front at its x_to), so no duration is censored."""
    per: dict[int, list[dict]] = {}
    for r in ok:
        for entry in r["outputs"].get("barriers") or []:
            per.setdefault(int(entry["barrier"]), []).append(entry)
    out = []
    for b in sorted(per):
        entries = per[b]
        reached = [e for e in entries if (e.get("phase_events") or {}).get("s0") is not None]
        done = [e for e in entries if (e.get("phase_events") or {}).get("exit") is not None]
        k = sum(bool(e["phase3"]) for e in reached)
        n = len(reached)
        p = k / n if n else None
        lo, hi = wilson_interval(k, n) if n else (None, None)
        out.append({"barrier": b, "s0": entries[0].get("s0"), "s1": entries[0].get("s1"),
                    "n_reached": n, "n_through": len(done), "n_phase3": k, "p_phase3": p,
                    "mc_error": float(mc_error(p, n)) if n else None, "wilson_95": [lo, hi],
                    "phase_durations": {ph: _stats([(e["phase_durations"] or {}).get(ph)
                                                    for e in done]) for ph in ("1", "2", "3", "4")}})
    return out


def summarise(mc: MonteCarlo, records: Iterable[dict], samples: int | None = None) -> dict:
    """Per-variant statistics of the recorded samples (see the module docstring)."""
    from ...observation.phases import phase3_probability

    n_target = mc.samples if samples is None else samples
    grouped = _by_variant(mc, records, n_target)
    out = {"name": mc.name, "description": mc.description, "source": mc.source,
           "base": mc.base, "root_seed": mc.seed, "samples": n_target,
           "tolerances": list(mc.tolerances), "variants": {}}
    for name, recs in grouped.items():
        if not recs:
            continue
        variant = mc.variants[name]
        ok = [r for r in recs if _ok(r)]
        bad = [r for r in recs if not _ok(r)]
        entry: dict[str, Any] = {
            "description": variant.description,
            "n": len(ok), "records": len(recs), "samples_planned": n_target,
            "complete": len(recs) == n_target,
            "failures": len(bad),
            "failure_examples": [{"index": r["index"], "status": r["status"], "error": r["error"]}
                                 for r in bad[:5]],
            "tolerance": variant.tolerance,
            "parameters": {k: d.spec() for k, d in variant.distributions.items()},
        }
        if ok and "phase3" in mc.outputs:
            p = float(np.mean([bool(r["outputs"]["phase3"]) for r in ok]))
            entry["p_phase3"] = p
            entry["mc_error"] = float(mc_error(p, len(ok)))
            entry["wilson_95"] = list(wilson_interval(round(p * len(ok)), len(ok)))
        if ok and "transit_complete" in mc.outputs:
            entry["n_transit_complete"] = int(sum(bool(r["outputs"]["transit_complete"]) for r in ok))
        if ok and "max_fallback" in mc.outputs:
            m = [r["outputs"]["max_fallback"] for r in ok if r["outputs"]["max_fallback"] is not None]
            if m:
                p_tol, err_tol = phase3_probability(m, np.asarray(mc.tolerances))
                entry["phase3_vs_tolerance"] = {"tolerance": list(mc.tolerances),
                                                "p": p_tol.tolist(), "mc_error": err_tol.tolist(),
                                                "n": len(m)}
        if ok and "phase_durations" in mc.outputs:
            chosen, over = _durations(ok)
            entry["phase_durations"] = {
                ph: _stats([(r["outputs"]["phase_durations"] or {}).get(ph) for r in chosen])
                for ph in ("1", "2", "3", "4")}
            entry["phase_durations_over"] = f"{over} ({len(chosen)} samples)"
        if ok and "barriers" in mc.outputs:
            entry["barriers"] = _per_barrier(ok)
        scalars, per_cell = {}, {}
        for o in mc.outputs:
            if o in ("phase3", "phase_durations", "phase_intervals", "phase_events",
                     "transit_complete", "cells", "sources_on", "barriers"):
                continue
            values = [r["outputs"].get(o) for r in ok]
            if values and all(_number(v) for v in values):
                scalars[o] = _stats(values)
            elif values and all(isinstance(v, list) and all(map(_number, v)) for v in values):
                cells = max(len(v) for v in values)        # a per-cell output: per cell
                per_cell[o] = [_stats([v[c] if c < len(v) else None for v in values])
                               for c in range(cells)]
        entry["outputs"] = scalars
        if per_cell:
            entry["cell_outputs"] = per_cell
        if variant.point:
            entry["point"] = dict(variant.point)
            entry["group"] = variant.group
        wall = [r["wall_time_s"] for r in recs if r["wall_time_s"] is not None]
        entry["wall_time_s"] = {"total": float(sum(wall)),
                                "mean": float(np.mean(wall)) if wall else None}
        out["variants"][name] = entry
    if mc.observed is not None:
        durations = {}
        for name, recs in grouped.items():
            ok = [r for r in recs if _ok(r)]
            if ok and "phase_durations" in mc.outputs:
                durations[name] = duration_values(_durations(ok)[0])
        out["observed"] = observed_table(mc.observed, out["variants"], durations,
                                         set(mc.variants))
    if mc.sweep:
        out["sweep"] = {"keys": list(mc.sweep), "values": {k: list(v) for k, v in mc.sweep.items()},
                        "groups": list(dict.fromkeys(v.group for v in mc.variants.values()))}
    return out


def _number(v) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))




# ---------------------------------------------------------------------------------------
# The model against observed transits

def _quartiles(values: Sequence[float]) -> dict:
    """n, median and quartiles (min) of durations; None where there are none."""
    if not values:
        return {"n": 0, "median_min": None, "q1_min": None, "q3_min": None}
    q1, med, q3 = np.percentile(np.asarray(values, float), [25, 50, 75])
    return {"n": len(values), "median_min": float(med), "q1_min": float(q1),
            "q3_min": float(q3)}


def _proportion(k: int, n: int) -> dict:
    lo, hi = wilson_interval(k, n) if n else (None, None)
    return {"n": n, "n_phase3": k, "p_phase3": k / n if n else None, "wilson_95": [lo, hi]}


def _comparison(obs: dict, obs_durations: dict, entry: dict, sim_durations: dict | None) -> dict:
    """One group against one variant's summary `entry`: P(phase 3) (Fisher's exact test of
    the 2 x 2 table) and each phase's durations (two-sample Kolmogorov-Smirnov test)."""
    from scipy.stats import fisher_exact, ks_2samp

    out: dict[str, Any] = {"tolerance_um": entry.get("tolerance")}
    if entry.get("p_phase3") is not None:
        n = entry["n"]
        k = round(entry["p_phase3"] * n)
        out.update(_proportion(k, n))
        table = [[obs["n_phase3"], obs["n"] - obs["n_phase3"]], [k, n - k]]
        odds, p_value = fisher_exact(table)
        out["fisher_exact"] = {"odds_ratio": float(odds), "p_value": float(p_value)}
    else:
        out.update({"n": entry.get("n"), "n_phase3": None, "p_phase3": None,
                    "wilson_95": [None, None], "fisher_exact": None})
    if sim_durations is not None:
        out["phase_durations_over"] = entry.get("phase_durations_over")
        phases = {}
        for ph, observed in obs_durations.items():
            simulated = sim_durations[ph]
            row = _quartiles(simulated)
            if len(observed) >= 2 and len(simulated) >= 2:
                ks = ks_2samp(observed, simulated)
                row["ks_2samp"] = {"statistic": float(ks.statistic), "p_value": float(ks.pvalue)}
            else:
                row["ks_2samp"] = None
            phases[ph] = row
        out["phase_durations"] = phases
    return out


def observed_table(observed, variants: dict, durations: dict, defined: set) -> dict:
    """The model against the observed transits (`observed.Observed`), per group.

    variants : the summary's per-variant entries; durations : {variant: {phase: [min]}} of
    the samples its phase-duration statistics are over (`duration_values`); defined : the
    file's variant names (a group named after one that has no samples says so).  A group
    is compared with the variants `observed.matches` gives it (among those summarised).
    """
    out = {"file": str(Path(observed.path).resolve()), "name": Path(observed.path).name,
           "metadata": dict(observed.metadata), "has_groups": observed.has_groups, "groups": {}}
    matched = observed_csv.matches(observed, variants)
    for group, transits in observed.groups().items():
        n = len(transits)
        obs = _proportion(sum(t.phase3 for t in transits), n)
        obs_durations = observed_csv.durations(transits)
        row: dict[str, Any] = {**obs, "phase_durations": {ph: _quartiles(v) for ph, v in
                                                           obs_durations.items()}}
        names = matched.get(group, [])
        row["note"] = (None if names else "a variant of that name without samples in this "
                       "run" if group in defined else "no variant of that name")
        row["compared_with"] = {v: _comparison(obs, obs_durations, variants[v], durations.get(v))
                                for v in names}
        out["groups"][group] = row
    return out


def observed_lines(table: dict) -> list[str]:
    """One terminal line per (group, variant) of an `observed_table` (or per group alone)."""

    def p_text(d):
        if d.get("p_phase3") is None:
            return "-"
        lo, hi = d["wilson_95"]
        return f"{d['p_phase3']:.2f} [{lo:.2f}, {hi:.2f}]"

    lines = []
    tolerance = table["metadata"].get("tolerance_um")
    for group, row in table["groups"].items():
        name = "observed" if group == observed_csv.NO_GROUP else f"observed {group}"
        head = f"{name} (n = {row['n']}): P(phase 3) = {p_text(row)}"
        if not row["compared_with"]:
            lines.append(f"{head}; {row['note']}")
        for variant, c in row["compared_with"].items():
            line = f"{head} vs model {variant} {p_text(c)} (n = {c['n']})"
            if c.get("fisher_exact"):
                line += f"; Fisher p = {c['fisher_exact']['p_value']:.2g}"
            ks = [(ph, d["ks_2samp"]) for ph, d in (c.get("phase_durations") or {}).items()]
            if ks:
                line += "; KS p phases 1-4 = " + ", ".join(
                    "-" if k is None else f"{k['p_value']:.2g}" for _, k in ks)
            if tolerance is not None and c["tolerance_um"] is not None \
                    and _differs(tolerance, c["tolerance_um"]):
                line += f" (tolerance: file {tolerance} um, model {c['tolerance_um']:g} um)"
            lines.append(line)
    return lines


def _differs(text: str, value: float) -> bool:
    try:
        return abs(float(text) - value) > 1e-12
    except ValueError:
        return True
