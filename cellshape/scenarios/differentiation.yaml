# Fibroblast -> myofibroblast differentiation (thesis section 7.3.3, Fig 7.10, Table 7.3).
# Four elliptic fibroblasts (a_e 6.25, b_e 4 um) migrate towards a TGF-beta source at the
# centre of a 120 x 120 um domain.  A fibroblast whose centre sees c above the threshold
# starts to differentiate: its template blends node by node into the hypocycloid
# (a_h 20/sqrt(6), b_h 5/sqrt(6) um, the same area) with w = 1 - exp(-10 (t - t_w))
# (Eq 7.15), and its traction blends to the myofibroblast value: the wound subdomain
# contracts more.  The two nearer cells differentiate; the far ones stay fibroblasts once the
# source is engulfed and the field flattens.  Measured against the shipped control
# (differentiation_control.yaml: the same file with differentiation off), seed 3: wound
# area ratio at t = 20 min 0.9922 here against 0.9976 without differentiation (area loss
# 0.78% against 0.24%).
name: differentiation
description: Four fibroblasts near a TGF-beta source; the nearer two become myofibroblasts.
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
  enabled: true
  threshold: 1.2e-3
  lambda_w: 10
  target: {kind: hypocycloid}
wound: {x: 60, y: 60, width: 40, height: 40}
