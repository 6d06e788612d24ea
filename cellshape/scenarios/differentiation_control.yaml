# Control for differentiation.yaml (thesis section 7.3.3, Fig 7.10): the same four elliptic
# fibroblasts, source, seed and wound, with differentiation switched off, so "the
# differentiated cells contract the wound more" is a measured difference: compare the
# summary's wound_area_ratio of the two runs (the numbers are in differentiation.yaml).
name: differentiation_control
description: Control of differentiation.yaml - the same four fibroblasts, no differentiation.
seed: 3
time: {dt: 0.1, t_end: 20.0, output_every: 1}
domain: {width: 120, height: 120}
mesh: {h: 2.0}
signal:
  D: 233.2
  gamma: 1.0e-4
  sources:
    - {x: 60, y: 60, k: 2.5}
motility: {mechanism: chemotaxis}
cell_defaults: {phenotype: fibroblast}
cells:
  - {centre: [38, 60], shape: {kind: ellipse, a: 6.25, b: 4}, angle: 1.5707963}
  - {centre: [60, 84], shape: {kind: ellipse, a: 6.25, b: 4}}
  - {centre: [100, 60], shape: {kind: ellipse, a: 6.25, b: 4}, angle: 1.5707963}
  - {centre: [60, 15], shape: {kind: ellipse, a: 6.25, b: 4}}
differentiation:
  enabled: false
  threshold: 1.2e-3
  lambda_w: 10
  target: {kind: hypocycloid}
wound: {x: 60, y: 60, width: 40, height: 40}
