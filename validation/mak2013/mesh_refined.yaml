# montecarlo file (run with `cellshape montecarlo`): mesh-independence check of the SNB10
# Monte Carlo.  The same variants, root seed and distributions as
# scenarios/mak2013_snb10.yaml - so sample i of a variant has the same seed and the same
# drawn parameters - on a mesh refined once: h = 1 um along the channel (default 2) and
# 20 um far from it (default 40).  validation/mak2013/report.py --refined compares the two.
#   cellshape montecarlo validation/mak2013/mesh_refined.yaml --out results/mak2013_refined --samples 100
name: mak2013_snb10
description: The SNB10 Monte Carlo (chemotaxis and V = 10) on a once-refined mesh.
base: ../../scenarios/microtube_snb10.yaml
set: {mesh.h: 1.0, mesh.h_coarse: 20}
seed: 2013
samples: 1400
parameters:
  channel.mu_f: {uniform: [0.03, 0.06]}
  motility.mu_m: {uniform: [0.6, 1.0]}
variants:
  chemotaxis:
    description: chemotaxis towards the source at the far end of the channel
    set: {motility.mechanism: chemotaxis}
  v10:
    description: fixed horizontal velocity V = 10 um/min
    set: {motility.mechanism: velocity, motility.V: 10, motility.direction: [1, 0]}
outputs: [phase3, phase_durations, max_fallback, transit_complete, hertz_load_max_kpa_um, wall_stress_max_kpa]
tolerances: [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0]
