"""Per-variant summaries of the recorded samples: P(phase 3), its error, statistics."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ..stats import mc_error, wilson_interval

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
    from ..phases import phase3_probability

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
    if mc.sweep:
        out["sweep"] = {"keys": list(mc.sweep), "values": {k: list(v) for k, v in mc.sweep.items()},
                        "groups": list(dict.fromkeys(v.group for v in mc.variants.values()))}
    return out


def _number(v) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))


