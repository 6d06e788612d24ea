# The calibration of the coverage study (coverage_study.py): as recovery.yaml, at the size the
# study can afford on a 2-core machine (4 observed and 4 simulated transits per data set,
# 30 particles, 3 populations); coverage_study.py gives each data set its own observed file,
# seed and true values.
name: coverage
base: ../../scenarios/microtube_snb10.yaml
seed: 12
set: {motility.mechanism: velocity, motility.direction: [1, 0]}
parameters:
  motility.V: {uniform: [6, 20]}           # um/min
  motility.sigma_rw: {uniform: [0.5, 1.5]} # um/min^(1/2)
observed: synthetic_transits.csv           # replaced per data set
statistics: [phase3, phase_durations]
transits_per_particle: 4
population: 30
max_populations: 3
predictive: 0
