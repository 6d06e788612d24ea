# The worked question: which sigma_rw and phase-3 tolerance make the SNB10 Monte Carlo
# reproduce the P(phase 3) that thesis Table 7.6 implies when its MC errors are read as
# absolute errors sqrt(p(1-p)/n) (validation/mak2013/report.py, thesis_implied)?
# Each mechanism of Table 7.6 is a group: its variant of mak2013_snb10.yaml, with mu_f and
# mu_m (and V for v6_15, v6_20) drawn per transit as in Table 7.5.  The observed values are
# aggregates: P(phase 3) with its standard error sqrt(p(1-p)/n) at the thesis's n.
#   cellshape calibrate validation/calibration/table76_absolute.yaml --out results/table76_absolute --workers 2
name: table76_absolute
base: ../../scenarios/mak2013_snb10.yaml
variants: [chemotaxis, v10, v6_15, v6_20]
seed: 76
parameters:
  motility.sigma_rw: {uniform: [0.5, 1.5]}   # um/min^(1/2); Table 7.1: 1
  phases.tolerance: {uniform: [0.0, 1.0]}    # um: the fall-back that counts as phase 3
observed:
  summaries:
    chemotaxis: {p_phase3: {value: 0.1380, se: 0.00922}}
    v10: {p_phase3: {value: 0.1548, se: 0.00970}}
    v6_15: {p_phase3: {value: 0.2746, se: 0.01210}}
    v6_20: {p_phase3: {value: 0.1925, se: 0.01062}}
statistics: [phase3]
transits_per_particle: 4
population: 30
max_populations: 3
predictive: 20
