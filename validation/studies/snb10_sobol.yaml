# Sobol indices of P(phase 3) and of the phase durations at the shipped SNB10 device, over
# the cell's elasticity, the wall friction, the mobility reduction, the speed, the random
# walk and the barrier's width.  Run from the repository root:
#   cellshape sensitivity validation/studies/snb10_sobol.yaml --out validation/studies/results/snb10_sobol --workers 2
name: snb10_sobol
description: Sobol indices at the SNB10 (fixed horizontal velocity), 6 parameters
base: ../../scenarios/microtube_snb10.yaml
seed: 3
method: sobol
samples: 128                 # SALib's base sample: 128 x (6 + 2) + 128 replicates = 1152 transits
parameters:
  cells[0].E_c: {uniform: [1, 8]}
  channel.mu_f: {uniform: [0.03, 0.06]}
  motility.mu_m: {uniform: [0.6, 1.0]}
  motility.V: {uniform: [6, 20]}
  motility.sigma_rw: {uniform: [0.5, 1.5]}
  channel.snb_width: {uniform: [3.0, 4.0]}
set: {motility.mechanism: velocity, motility.direction: [1, 0]}
outputs: [phase3, phase_durations, max_fallback, transit_complete]
