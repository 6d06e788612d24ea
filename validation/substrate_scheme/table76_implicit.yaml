# Table 7.6 with the implicit substrate scheme: scenarios/mak2013_snb10.yaml (same name, seed
# and variants, so every sample has the same draws and seed) with substrate.scheme: implicit
# set in every variant.  Compared sample by sample with the committed lagged-scheme store:
#   cellshape montecarlo validation/substrate_scheme/table76_implicit.yaml --workers 2 \
#       --variants chemotaxis,v10,v6_15,v6_20 --out /tmp/table76_implicit
#   python3 validation/behaviour/compare_table76.py --store /tmp/table76_implicit
# (docs/decisions/substrate-scheme.md holds the result.)
name: mak2013_snb10
description: >
  P(phase 3) and phase durations of a cancer cell crossing a 3.3 um x 10 um subnuclear
  barrier, mu_f ~ U(0.03, 0.06), mu_m ~ U(0.6, 1), for chemotaxis and fixed horizontal
  velocities (10, U(6, 15), U(6, 20) um/min), and U(6, 20) with E_c = 1.
base: ../../scenarios/microtube_snb10.yaml
seed: 2013
samples: 1400                # per variant, as in the thesis (MC error ~1e-2)
parameters:
  channel.mu_f: {uniform: [0.03, 0.06]}     # wall friction (Eq 7.14); Table 7.5
  motility.mu_m: {uniform: [0.6, 1.0]}      # mobility reduction coefficient; Table 7.5
variants:
  chemotaxis:
    description: chemotaxis towards the source at the far end of the channel
    set: {substrate.scheme: implicit, motility.mechanism: chemotaxis}
  v10:
    description: fixed horizontal velocity V = 10 um/min
    set: {substrate.scheme: implicit, motility.mechanism: velocity, motility.V: 10, motility.direction: [1, 0]}
  v6_15:
    description: fixed horizontal velocity V ~ U(6, 15) um/min
    set: {substrate.scheme: implicit, motility.mechanism: velocity, motility.direction: [1, 0]}
    parameters:
      motility.V: {uniform: [6, 15]}
  v6_20:
    description: fixed horizontal velocity V ~ U(6, 20) um/min
    set: {substrate.scheme: implicit, motility.mechanism: velocity, motility.direction: [1, 0]}
    parameters:
      motility.V: {uniform: [6, 20]}
  ec1_v6_20:
    description: as v6_20 with a softer cell, E_c = 1 (Fig 7.16)
    set: {substrate.scheme: implicit, motility.mechanism: velocity, motility.direction: [1, 0], cell_defaults.E_c: 1}
    parameters:
      motility.V: {uniform: [6, 20]}
outputs: [phase3, phase_durations, max_fallback, transit_complete, hertz_load_max_kpa_um, wall_stress_max_kpa]
tolerances: [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0]
