name: coverage15
base: ../../../../../scenarios/microtube_snb10.yaml
seed: 12015
set:
  motility.mechanism: velocity
  motility.direction:
  - 1
  - 0
parameters:
  motility.V:
    uniform:
    - 6
    - 20
  motility.sigma_rw:
    uniform:
    - 0.5
    - 1.5
observed: observed.csv
statistics:
- phase3
- phase_durations
transits_per_particle: 4
population: 30
max_populations: 3
predictive: 0
truth:
  motility.V: 14.27032215761572
  motility.sigma_rw: 0.6998289263382118
