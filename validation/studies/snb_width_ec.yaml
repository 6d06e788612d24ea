# P(phase 3) and the phase durations against the subnuclear barrier's width and the cell's
# elasticity E_c, for the V ~ U(6, 20) um/min mechanism of Table 7.5 (the thesis's Fig 7.16
# compares E_c = 1 and 5 at the 3.3 um SNB10 only).  Run from the repository root:
#   cellshape montecarlo validation/studies/snb_width_ec.yaml --out validation/studies/results/snb_width_ec --workers 2
name: snb_width_ec
description: SNB width 3-8 um x E_c 1-8 /min, V ~ U(6, 20) um/min, Table 7.5's mu_f and mu_m draws
base: ../../scenarios/microtube_snb10.yaml
seed: 29
samples: 40                  # per point
set: {motility.mechanism: velocity, motility.direction: [1, 0]}
parameters:
  channel.mu_f: {uniform: [0.03, 0.06]}
  motility.mu_m: {uniform: [0.6, 1.0]}
  motility.V: {uniform: [6, 20]}
sweep:
  channel.snb_width: [3.0, 3.3, 4.0, 5.0, 6.0, 8.0]
  cells[0].E_c: [1, 3, 5, 8]
outputs: [phase3, phase_durations, max_fallback, transit_complete]
