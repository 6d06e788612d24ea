"""Calibration: infer the model's parameters from observed transits by ABC-SMC (pyABC).

The inverse question of the Monte Carlo: which parameter values explain the transits a
researcher observed?  Approximate Bayesian computation with sequential Monte Carlo
(ABC-SMC; Toni et al. 2009, as implemented by pyABC, Schaelte et al. 2022) answers it
with a weighted sample of the posterior, without a likelihood: a parameter set is kept
when the summary statistics of transits simulated with it are close enough to the
observed ones, and each population tightens "close enough".

The calibration file (YAML)::

    name: recovery
    base: ../../scenarios/microtube_snb10.yaml   # a scenario, or a Monte Carlo file
    variants: [v10, v6_20]        # Monte Carlo base only: the variants fitted (default all)
    seed: 11                      # root seed of the simulated transits
    set: {motility.mechanism: velocity, motility.direction: [1, 0]}
    parameters:                   # the priors (the Monte Carlo file's grammar: uniform,
      motility.V: {uniform: [6, 20]}           #  normal, lognormal)
      motility.sigma_rw: {uniform: [0.5, 1.5]}
    observed: synthetic_transits.csv          # observed transits (CSV), or aggregates:
    # observed: {summaries: {v10: {p_phase3: {value: 0.155, se: 0.0097}}}}
    statistics: [phase3, phase_durations]     # the default; or module:function
    transits_per_particle: 20     # simulated transits per group and parameter set
    population: 100               # particles per population
    max_populations: 8            # the budget: populations, and/or
    max_walltime_min: 50          #   a wall-time cap (no new population after it)
    min_acceptance_rate: 0.0      #   and/or an acceptance rate below which it stops
    predictive: 40                # posterior draws simulated for predictive.png
    truth: {motility.V: 13, motility.sigma_rw: 1}   # synthetic data: the true values

Groups.  With a scenario base the observed data are one group (any name).  With a Monte
Carlo base each fitted variant is a group, matched to the observed group of its name
(the CSV's ``group`` column, or the keys of ``summaries``), and its transits draw the
variant's own distributions (e.g. mu_f, mu_m) per transit; a prior on a key the variant
draws replaces that draw.  A prior key is checked against every group's scenario, with
each end value, when the file is loaded.

Observed data.  A CSV of observed transits (`cellshape.studies.montecarlo.observed`: phase3,
the four phase durations in min, optional group): the statistics of the observed
transits are computed by the same function as the simulated ones
(`cellshape.studies.calibration.statistics`), and the distance is pyABC's
``AdaptivePNormDistance`` (p = 2): each statistic divided by its standard deviation
over the previous population's simulations (Prangle 2017), so statistics of different
units weigh alike.  (Not the median absolute deviation: a P(phase 3) of a few transits
is 0 in most particles once the posterior concentrates, its MAD is then 0, and pyABC
gives a statistic of zero scale zero weight: the distance would drop P(phase 3).)  Or aggregates with standard errors (``summaries``, for
data that exist only as a table's values): the distance is then the sum of
((simulated - observed) / se)^2 over the given statistics.

The forward model of a parameter set (`engine.TransitModel`): ``transits_per_particle``
transits per group, each a full run of its scenario with the parameter values set (one
Dask task), with seeds derived from the root seed, the group, the parameter values and
the transit's index (`spec.transit`).  Its statistics are computed from those transits.

What to know when reading a posterior:

* The number of simulated transits per parameter set ``m`` sets the noise of the
  simulated statistics.  With fewer simulated transits than observed, the simulated
  statistics scatter more than the observed ones would under the same parameters, and
  the posterior is wider than the data alone would make it (conservative); with as many
  (``m`` = the observed n) it is the ABC posterior of the data.
* ABC's tolerance epsilon: the posterior is that of "statistics within epsilon of the
  observed", wider than the exact posterior; each population lowers epsilon to the
  median of the previous population's distances, so later populations are closer to
  it, at a falling acceptance rate (reported per population).
* The summary statistics decide what can be learned: a parameter that changes neither
  P(phase 3) nor the phase durations keeps its prior.  Show that a parameter is
  identifiable (a recovery on synthetic data) before trusting its posterior.
* Reproducibility: pyABC draws the proposals on the workers, so two runs of a file give
  two samples of the same posterior, not the same particles; each particle's transits
  are reproducible from its parameter values and the root seed.

Results in ``DIR``: ``calibration.json`` (the definition and its fingerprint),
``history.db`` (pyABC's SQLite history: every population, for inspection with
``pyabc.History``), ``posterior.csv`` (the final population: one row per particle, its
parameter values and normalised ``weight``), ``summary.json`` (per parameter the
posterior mean, median, sd, 50% and 90% credible intervals (weighted quantiles), the
interval's width over the prior's, and with ``truth`` whether the intervals hold it;
per population epsilon, parameter sets, acceptance rate, effective sample size and
transits; the simulations spent, the wall time, the status and the posterior
predictive's statistics), ``predictive.csv`` (the predictive's simulated transits) and
``posterior.png``, ``predictive.png``.  One progress line per population.  A re-run of
the same file into the same ``DIR`` resumes after the last completed population (also
after a kill); a changed file into it is refused (exit 2); raising ``max_populations``
continues a finished calibration.
"""
from .engine import TransitModel, describe, read_summary, require_pyabc, run, synthesise
from .spec import Calibration, load

__all__ = ["Calibration", "TransitModel", "describe", "load", "read_summary", "require_pyabc",
           "run", "synthesise"]
