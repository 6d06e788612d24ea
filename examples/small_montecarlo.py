"""A small Monte Carlo of the SNB10 transit and its table.

Writes a Monte Carlo file (``small_mc.yaml``) on the shipped ``microtube_snb10`` scenario:
the wall friction mu_f drawn from U(0.03, 0.06) in every sample, for two variants, a
fixed horizontal velocity V = 10 um/min with the default cell and with a softer cell
(E_c = 1 /min). It runs the study on a local Dask cluster of two worker processes,
streaming each finished sample to ``small_mc/samples.jsonl``, reads the directory back
with `cellshape.open_montecarlo` and prints per variant the number of samples,
P(phase 3) with its Monte Carlo error sqrt(p (1 - p) / n) (from ``summary.json``) and
the mean phase durations (min, from the samples as a pandas DataFrame).

Writes ``small_mc.yaml``, ``small_mc/`` (samples.jsonl, summary.json, the plots) and
``small_mc.csv`` (the table). With CELLSHAPE_EXAMPLE_SHORT=1 it runs two samples per
variant of 0.5 min of model time each on one worker, without plots (a smoke test: no
cell reaches the barrier), instead of 8 samples per variant of the whole transit (the run
ends at the channel exit, at most 40 min of model time).

    python3 examples/small_montecarlo.py
"""
import os

import pandas as pd
import yaml

import cellshape
import cellshape.studies.montecarlo
from cellshape.scenario import shipped

WRITES = ("small_mc.yaml", "small_mc/samples.jsonl", "small_mc/summary.json", "small_mc.csv")

SHORT = os.environ.get("CELLSHAPE_EXAMPLE_SHORT") == "1"

STUDY = {
    "name": "small_mc",
    "base": str(shipped.directory() / "microtube_snb10.yaml"),   # relative to this file, or absolute
    "set": {"time.t_end": 0.5 if SHORT else 40,
            "motility.mechanism": "velocity", "motility.V": 10, "motility.direction": [1, 0]},
    "seed": 7,
    "samples": 2 if SHORT else 8,
    "parameters": {"channel.mu_f": {"uniform": [0.03, 0.06]}},
    "variants": {
        "v10": {"description": "V = 10 um/min, the default cell"},
        "v10_soft": {"description": "V = 10 um/min, E_c = 1", "set": {"cell_defaults.E_c": 1}},
    },
    "outputs": ["phase3", "phase_durations", "max_fallback", "transit_complete"],
}


def main() -> None:
    with open("small_mc.yaml", "w", encoding="utf-8") as f:
        yaml.safe_dump(STUDY, f, sort_keys=False)
    mc = cellshape.studies.montecarlo.load("small_mc.yaml")     # checked as `cellshape check` does
    cellshape.studies.montecarlo.run(mc, "small_mc", workers=1 if SHORT else 2, plots=not SHORT)

    result = cellshape.open_montecarlo("small_mc")
    samples = result.samples                          # one row per sample
    durations = [c for c in samples.columns if c.startswith("phase") and c.endswith("_min")]
    table = samples.groupby("variant")[["channel.mu_f", *durations]].mean()
    summary = pd.DataFrame(result.summary["variants"]).T    # one row per variant
    table = summary[["n", "p_phase3", "mc_error"]].join(table)
    table.to_csv("small_mc.csv")
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(table.round(3))


if __name__ == "__main__":
    main()
