"""How much can 200 observed transits tell about sigma_rw?  From the sweep of
identifiability.yaml (P(phase 3) and the phase durations at 9 values of sigma_rw, V = 13
um/min, 100 transits each): the table of the statistics against sigma_rw, and the
posterior of sigma_rw (uniform prior on [0.5, 1.5]) from the observed P(phase 3) alone,
with the exact binomial likelihood of k phase-3 transits of n at P(phase 3)(sigma_rw)
interpolated linearly in sigma_rw between the sweep's values (their Monte Carlo error
ignored).

    python3 validation/calibration/identifiability.py validation/calibration/results/identifiability \
        --k 18 --n 200
"""
import argparse
import json
from pathlib import Path

import numpy as np
from scipy import stats

import cellshape

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("store", type=Path)
p.add_argument("--k", type=int, default=18, help="observed transits with phase 3 (default 18)")
p.add_argument("--n", type=int, default=200, help="observed transits (default 200)")
args = p.parse_args()
samples = cellshape.open_montecarlo(args.store).samples
samples = samples[samples["status"] == "completed"]
key = "motility.sigma_rw"
sigma = np.array(sorted({float(v.split("=")[1]) for v in samples["variant"]}))
rows = []
print("| sigma_rw (um/min^1/2) | n | P(phase 3) [95% Wilson] | phase 2: median (IQR) min | "
      "phase 1: median min |")
print("|---|---|---|---|---|")
p3 = []
for s in sigma:
    d = samples[samples["variant"] == f"{key}={json.dumps(s)}"]
    k, n = int(d["phase3"].sum()), len(d)
    lo, hi = stats.binomtest(k, n).proportion_ci(method="wilson")
    ph2 = d["phase2_min"].dropna()
    q1, q2, q3 = np.percentile(ph2, [25, 50, 75])
    p3.append(k / n)
    print(f"| {s:g} | {n} | {k / n:.2f} [{lo:.2f}, {hi:.2f}] | {q2:.2f} ({q1:.2f}-{q3:.2f}) | "
          f"{d['phase1_min'].median():.2f} |")
grid = np.linspace(sigma[0], sigma[-1], 2001)
pg = np.clip(np.interp(grid, sigma, p3), 1e-6, 1 - 1e-6)
like = stats.binom.pmf(args.k, args.n, pg)
post = like / like.sum()
cdf = np.cumsum(post)
lo, med, hi = (float(np.interp(q, cdf, grid)) for q in (0.05, 0.5, 0.95))
print(f"\nposterior of sigma_rw from P(phase 3) = {args.k}/{args.n} alone: median {med:.3f}, "
      f"90% [{lo:.3f}, {hi:.3f}], {(hi - lo) / (sigma[-1] - sigma[0]):.0%} of the prior's width")
