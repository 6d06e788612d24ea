"""Monte Carlo over scenarios on Dask: distributions, seeds, streamed results, summaries.

Thesis section 7.3.5 (Tables 7.5-7.6, Figs 7.14-7.16) and docs/model.md section 6: many runs of
one scenario with some parameters drawn at random, for several active mechanisms
("variants"), summarised as the probability of phase 3 with its Monte Carlo error and
the distributions of the phase durations.

The Monte Carlo file (YAML)::

    name: mak2013_snb10                 # written to the outputs
    description: free text
    base: microtube_snb10.yaml          # scenario file, relative to this file
    set: {time.t_end: 40}               # optional: key path -> value, on top of the base
    seed: 2013                          # root seed (integer >= 0)
    samples: 1400                       # samples per variant
    parameters:                         # distributions common to every variant
      channel.mu_f: {uniform: [0.03, 0.06]}
      motility.mu_m: {uniform: [0.6, 1.0]}
    variants:                           # the mechanisms; each: set and/or parameters
      v10: {set: {motility.mechanism: velocity, motility.V: 10}}
      v6_15:
        set: {motility.mechanism: velocity}
        parameters: {motility.V: {uniform: [6, 15]}}
    outputs: [phase3, phase_durations, max_fallback, transit_complete, hertz_load_max_kpa_um]
    tolerances: [0.1, 0.25, 0.5, 1.0, 2.0]   # P(phase 3) against the tolerance (um)
    keep: [timeseries]                  # optional: store each sample's timeseries.csv
    sweep:                              # optional: one result per point of the grid
      cells[0].E_c: [1, 3, 8]           # key path -> values; several keys: their grid
    observed: transits.csv              # optional: observed transits, relative to this file

``observed`` names a CSV file of observed transits (`observed`: one row per cell, the
phase durations in min, an optional ``group``), read and checked when the file is loaded
(``--observed`` of `cellshape montecarlo` overrides it).  It is not part of the variants'
fingerprints, so a store made without it resumes with it.  A group is compared with the
variant of its name, a file without groups with every variant: ``summary.json``'s
``observed`` table (`summary.observed_table`: P(phase 3) with 95% Wilson intervals and
Fisher's exact test, per phase the median, quartiles and a two-sample Kolmogorov-Smirnov
test), and grey hatched bars and boxes in the figures.

``keep: [timeseries]`` stores each finished sample's time series (the bytes of the
``timeseries.csv`` that ``--rerun VARIANT:INDEX`` would write, gzip-compressed) as
``timeseries/<variant>/<index>.csv.gz``, written before its record.

A sweep turns each variant into one variant per point of the grid of the swept values
(named by its values: ``cells[0].E_c=3``, or ``v10: cells[0].E_c=3`` when the file has
variants), each with ``samples`` samples and a summary of its own; a swept key is set
after the variant's ``set`` and may not also be drawn.  Seeds follow the point's name, so
adding a value to the sweep runs only the new points' samples.  Per-cell outputs
(``csi_min``, ``csi``, ``area_ratio``, ``area``, ``barriers_passed``,
``differentiation_weight``: the run summary's ``cells`` entries) are recorded as one value
per cell and summarised per cell; ``sweep_<quantity>.png`` plots each quantity against one
swept key (a line per variant, intervals) or two (a heat map per variant).

Distributions (one key each): ``uniform: [low, high]``; ``normal: {mean, sd}``;
``lognormal: {mean, sd}`` (of the log); ``fixed: [v0, v1, ...]`` (sample i takes
``v[i % len]``); ``choice: {values: [...], p: [...]}`` (``p`` optional, uniform).  Keys are
scenario key paths (``cells[0].E_c``), checked against the schema: every key must exist
in the variant's scenario, continuous distributions must draw a number-valued key, and
one scenario per variant (and per distribution end point / listed value) is built and
checked when the file is loaded, so a bad file fails at once with a one-line
`ScenarioError` naming the file and the key path
(``variants.v6_15.parameters.motility.V.uniform``).

Order of application: the base file, the common ``set``, the variant's ``set``, then the
draws.  A variant's ``set`` or ``parameters`` entry for a key drawn by the common
``parameters`` replaces that draw.  A mapping value is merged into the section it is set
on (a mapping with a different ``kind`` replaces a shape).

Seeds (decision): sample i of variant v uses ``SeedSequence(seed, spawn_key=(h(v), i))``
with ``h(v)`` the first 4 bytes of SHA-256 of the variant's name, so a sample's draws and
run do not depend on the number of workers, the completion order, the other variants in
the file or the number of samples asked for (``--samples`` can grow a finished run).
That sequence spawns two children: the first seeds the `numpy.random.Generator` of the
parameter draws, the second gives the run's seed (a 63-bit integer passed to
`runner.run`).

Results (in the output directory):

* ``samples.jsonl``: one JSON line per finished sample, appended as it finishes with one
  ``os.write`` on an ``O_APPEND`` descriptor and ``fsync``: ``variant, index, seed,
  definition`` (fingerprint of the variant's definition), ``parameters`` (drawn values by
  key path), ``status`` (``completed`` | ``failed`` (the run's status) | ``error`` (an
  exception)), ``error``, ``outputs``, ``wall_time_s`` and ``checksum`` (``sha256:`` of
  the other fields as canonical JSON).  Re-running resumes: samples already in the file
  are skipped, a torn (unterminated or unparsable) last line is cut away and redone;
  samples from a changed definition are refused.  Every read verifies every record (its
  checksum, its seed re-derived from the root seed, one record per sample): a bad one
  stops with one line naming its lines, and ``repair`` drops them so that their samples
  are run again (`store`).
* ``summary.json`` per variant: n, P(phase 3) and its Monte Carlo error
  ``sqrt(p (1 - p) / n)`` at the scenario's tolerance, P(phase 3) against the tolerances
  recomputed from each sample's ``max_fallback`` (`phases.phase3_probability`),
  statistics of the phase durations and other outputs, failures.
* ``phase3_probability.png`` (Fig 7.14), ``phase_durations.png`` (Fig 7.15),
  ``phase3_tolerance.png`` (the sensitivity of P(phase 3) to the tolerance); one row or
  panel per variant (and per observed group); with ``--format`` also (or instead) as svg
  and pdf.

The work is a module-level function of plain data, `run_sample`, so it runs on any Dask
worker that can import cellshape.  Units: um, min.
"""
from ...support.errors import MonteCarloError
from .distributions import Distribution
from .execution import LOCAL_WORKER_CONFIG, SUMMARY_FILE, _open_client, run, run_sample
from .loading import load
from .plots import plot_durations, plot_phase3, plot_tolerance, write_plots
from .spec import MAX_SAMPLES, MonteCarlo, Sample, Variant
from .store import LOCK_FILE, RECORD_KEYS, SAMPLES_FILE, read_samples
from .summary import summarise

__all__ = [
    "Distribution",
    "MonteCarlo",
    "MonteCarloError",
    "Sample",
    "Variant",
    "load",
    "plot_phase3",
    "plot_durations",
    "plot_tolerance",
    "read_samples",
    "run",
    "run_sample",
    "summarise",
]
