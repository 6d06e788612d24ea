# montecarlo file: P(phase 3) and the phase durations of the recovery's scenario against
# sigma_rw at V = 13 um/min, 100 transits per value: how much 200 observed transits can
# tell about sigma_rw (README.md, "Identifiability").
#   cellshape montecarlo validation/calibration/identifiability.yaml --out validation/calibration/results/identifiability --workers 2
name: identifiability
base: ../../scenarios/microtube_snb10.yaml
seed: 13
samples: 100
set: {motility.mechanism: velocity, motility.direction: [1, 0], motility.V: 13}
sweep:
  motility.sigma_rw: [0.5, 0.625, 0.75, 0.875, 1.0, 1.125, 1.25, 1.375, 1.5]
outputs: [phase3, phase_durations, max_fallback, transit_complete]
