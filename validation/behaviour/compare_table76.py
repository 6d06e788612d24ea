"""Table 7.6 unchanged: a Monte Carlo store's samples against the committed 4 x 1400.

Run from the repository root, after (or instead of, with ``--store``) the study::

    cellshape montecarlo scenarios/mak2013_snb10.yaml --workers 2 \
        --variants chemotaxis,v10,v6_15,v6_20 --out /tmp/table76
    python validation/behaviour/compare_table76.py --store /tmp/table76

Every sample of the store is matched with the sample of the same variant and index in
``validation/mak2013/results/full/samples.jsonl`` (same seed: the store's definition
must be the baseline's) and compared on what Table 7.6 is made of: the status, the
phase-3 outcome and the four phase durations (min).  Prints, per variant, the samples
compared, those that differ, and P(phase 3) of both with the baseline's binomial
standard error; exits 1 unless at most ``--max-changed`` (default 1%) of the samples
differ and every P(phase 3) lies within ``--k`` (default 1) standard error of the
baseline's.  Identical arithmetic gives 0 changed samples.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BASELINE = ROOT / "validation" / "mak2013" / "results" / "full" / "samples.jsonl"


def samples(path: Path) -> dict[tuple[str, int], dict]:
    """(variant, index) -> record of a store's samples.jsonl (the last record of a key wins,
    as the store reads it)."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            out[(r["variant"], r["index"])] = r
    return out


def observable(r: dict) -> tuple:
    """What Table 7.6 reads of a sample: status, phase 3, durations (min, rounded to 1e-9)."""
    o = r.get("outputs") or {}
    d = o.get("phase_durations") or {}
    return (r["status"], o.get("phase3"),
            tuple(None if d.get(k) is None else round(d[k], 9) for k in ("1", "2", "3", "4")))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", required=True, type=Path, help="the new Monte Carlo directory")
    ap.add_argument("--baseline", type=Path, default=BASELINE)
    ap.add_argument("--max-changed", type=float, default=0.01)
    ap.add_argument("--k", type=float, default=1.0)
    a = ap.parse_args(argv)
    new, base = samples(a.store / "samples.jsonl"), samples(a.baseline)
    keys = sorted(set(new) & set(base))
    if not keys:
        print("no sample in common", file=sys.stderr)
        return 1
    seeds = [k for k in keys if new[k]["seed"] != base[k]["seed"]]
    if seeds:
        print(f"{len(seeds)} samples have other seeds than the baseline's: not the same study",
              file=sys.stderr)
        return 1
    ok, changed_all = True, 0
    print(f"{'variant':<12}{'samples':>8}{'changed':>9}  P(phase 3) new  baseline +- se")
    for variant in sorted({v for v, _ in keys}):
        ks = [k for k in keys if k[0] == variant]
        changed = sum(observable(new[k]) != observable(base[k]) for k in ks)
        changed_all += changed
        p_new = sum(bool((new[k].get("outputs") or {}).get("phase3")) for k in ks) / len(ks)
        p_base = sum(bool((base[k].get("outputs") or {}).get("phase3")) for k in ks) / len(ks)
        se = math.sqrt(max(p_base * (1 - p_base), 1e-12) / len(ks))
        within = abs(p_new - p_base) <= a.k * se
        ok &= within
        print(f"{variant:<12}{len(ks):>8}{changed:>9}  {p_new:14.4f}  {p_base:.4f} +- {se:.4f}"
              f"{'' if within else '  OUTSIDE'}")
    frac = changed_all / len(keys)
    print(f"all: {changed_all} of {len(keys)} samples changed ({100 * frac:.2f}%)")
    return 0 if ok and frac <= a.max_changed else 1


if __name__ == "__main__":
    sys.exit(main())
