# Cells migrating towards a point source (thesis section 7.3.2, Figs 7.8-7.9, Table 7.2).
# Four circular cells of stiffness E_c = 1, 2, 5, 8, all 50 um from one source at the centre
# of a 120 x 120 um domain (left, below, right, above), so stiffness is not confounded with
# distance: each forms a nose towards the source, the first to arrive engulfs it, and with
# the signal gone every cell recovers its round shape (CSI > 0.98 at t = 40) but stays
# smaller than it started - the substrate keeps part of its contraction (Fig 7.9).  Seed 1,
# E_c = 1 / 2 / 5 / 8: CSI at the nose (just before the engulfment at t = 13.7) 0.954 /
# 0.970 / 0.981 / 0.987 from 0.998; lowest CSI 0.59 / 0.83 / 0.84 / 0.82 (after the
# engulfment the cells press on each other at the source); final CSI 0.998 and area ratio
# 0.937-0.939 (tests/test_scenarios_wound.py).  The 40 x 40 um wound subdomain at the centre
# is tracked.
# Every value not stated here is the Table 7.1 default (see `cellshape check`).
name: migration
description: Four cells (E_c = 1, 2, 5, 8), 50 um from a source, migrate to it, engulf it and relax.
seed: 1
time: {dt: 0.1, t_end: 40.0, output_every: 1}
domain: {width: 120, height: 120}
mesh: {h: 2.0}
signal:
  D: 200
  gamma: 1.0e-4
  sources:
    - {x: 60, y: 60, k: 2.5}
motility: {mechanism: chemotaxis}
cells:
  - {centre: [10, 60], shape: {kind: circle, R: 5}, E_c: 1}
  - {centre: [60, 10], shape: {kind: circle, R: 5}, E_c: 2}
  - {centre: [110, 60], shape: {kind: circle, R: 5}, E_c: 5}
  - {centre: [60, 110], shape: {kind: circle, R: 5}, E_c: 8}
wound: {x: 60, y: 60, width: 40, height: 40}
