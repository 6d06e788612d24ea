# Cells migrating towards a point source (thesis section 7.3.2, Figs 7.8-7.9, Table 7.2).
# Four circular cells of stiffness E_c = 1, 2, 5, 8 at distances 25, 30, 35, 40 um from one
# source at the centre of a 120 x 120 um domain: the softest, nearest cell reaches and engulfs
# the source first, the others slow down as its field flattens; the 40 x 40 um wound subdomain at the centre is tracked as it deforms.
# Every value not stated here is the Table 7.1 default (see `cellshape check`).
name: migration
description: Four cells (E_c = 1, 2, 5, 8) migrate to a source, engulf it and relax.
seed: 1
time: {dt: 0.1, t_end: 20.0, output_every: 1}
domain: {width: 120, height: 120}
mesh: {h: 2.0}
signal:
  D: 200
  gamma: 1.0e-4
  sources:
    - {x: 60, y: 60, k: 2.5}
motility: {mechanism: chemotaxis}
cells:
  - {centre: [35, 60], shape: {kind: circle, R: 5}, E_c: 1}
  - {centre: [60, 30], shape: {kind: circle, R: 5}, E_c: 2}
  - {centre: [95, 60], shape: {kind: circle, R: 5}, E_c: 5}
  - {centre: [60, 100], shape: {kind: circle, R: 5}, E_c: 8}
wound: {x: 60, y: 60, width: 40, height: 40}
