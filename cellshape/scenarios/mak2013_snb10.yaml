# montecarlo file (not a scenario: run it with `cellshape montecarlo`).
# The microtube SNB10 transit (thesis section 7.3.5, Tables 7.5-7.6,
# Figs 7.14-7.16; Mak et al. 2013, Lab Chip 13:340): wall friction and the mobility
# reduction are drawn per sample, for four active mechanisms, and with a softer cell.
#   cellshape montecarlo scenarios/mak2013_snb10.yaml --out results/mak2013_snb10
# Every sample is a run of microtube_snb10.yaml with the drawn and set values below; the
# phase-3 fall-back tolerance is that file's `phases.tolerance` (P(phase 3) is very
# sensitive to it: see summary.json's phase3_vs_tolerance and phase3_tolerance.png).
name: mak2013_snb10
description: >
  P(phase 3) and phase durations of a cancer cell crossing a 3.3 um x 10 um subnuclear
  barrier, mu_f ~ U(0.03, 0.06), mu_m ~ U(0.6, 1), for chemotaxis and fixed horizontal
  velocities (10, U(6, 15), U(6, 20) um/min), and U(6, 20) with E_c = 1.
base: microtube_snb10.yaml
seed: 2013
samples: 1400                # per variant, as in the thesis (MC error ~1e-2)
parameters:
  channel.mu_f: {uniform: [0.03, 0.06]}     # wall friction (Eq 7.14); Table 7.5
  motility.mu_m: {uniform: [0.6, 1.0]}      # mobility reduction coefficient; Table 7.5
variants:
  chemotaxis:
    description: chemotaxis towards the source at the far end of the channel
    set: {motility.mechanism: chemotaxis}
  v10:
    description: fixed horizontal velocity V = 10 um/min
    set: {motility.mechanism: velocity, motility.V: 10, motility.direction: [1, 0]}
  v6_15:
    description: fixed horizontal velocity V ~ U(6, 15) um/min
    set: {motility.mechanism: velocity, motility.direction: [1, 0]}
    parameters:
      motility.V: {uniform: [6, 15]}
  v6_20:
    description: fixed horizontal velocity V ~ U(6, 20) um/min
    set: {motility.mechanism: velocity, motility.direction: [1, 0]}
    parameters:
      motility.V: {uniform: [6, 20]}
  ec1_v6_20:
    description: as v6_20 with a softer cell, E_c = 1 (Fig 7.16)
    set: {motility.mechanism: velocity, motility.direction: [1, 0], cell_defaults.E_c: 1}
    parameters:
      motility.V: {uniform: [6, 20]}
outputs: [phase3, phase_durations, max_fallback, transit_complete, hertz_load_max_kpa_um, wall_stress_max_kpa]
tolerances: [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0]
