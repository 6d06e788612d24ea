# Recovery: 200 synthetic SNB10 transits simulated at V = 13 um/min, sigma_rw = 1 um/min^(1/2)
# (make them again with `python3 synthetic.py recovery.yaml`), inferred back from uniform
# priors by ABC-SMC:
#   cellshape calibrate validation/calibration/recovery.yaml --out results/recovery --workers 2
name: recovery
description: >
  V and sigma_rw of a velocity-driven SNB10 transit from the P(phase 3) and the phase-duration
  quartiles of 200 synthetic transits.
base: ../../scenarios/microtube_snb10.yaml
seed: 11
set: {motility.mechanism: velocity, motility.direction: [1, 0]}
parameters:
  motility.V: {uniform: [6, 20]}           # um/min
  motility.sigma_rw: {uniform: [0.5, 1.5]} # um/min^(1/2)
observed: synthetic_transits.csv
statistics: [phase3, phase_durations]
transits_per_particle: 40
population: 50
max_populations: 6
max_walltime_min: 55
predictive: 40
truth: {motility.V: 13, motility.sigma_rw: 1.0}
