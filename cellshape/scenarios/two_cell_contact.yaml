# Repulsion between two colliding cells (thesis section 7.3.4, Fig 7.11; Tables 7.1-7.2).
# Two circular cells start 2 um apart on either side of a source: chemotaxis drives them
# into each other until one engulfs the source and its field flattens (gamma as in
# migration.yaml); then they relax.  `--set signal.sources[0].engulf=false` keeps the drive
# on and the cells pressed together.  Nodes never enter the other
# cell (Eq 7.13); the segments in contact push on the substrate with the Hertz force
# (pi/4) d E* (Eq 7.5-7.7), d the overlap of the two equilibrium circles.
name: two_cell_contact
description: Two cells driven together by a source between them deform against each other.
seed: 7
time: {dt: 0.1, t_end: 15.0, output_every: 1}
domain: {width: 120, height: 120}
mesh: {h: 2.0}
signal:
  D: 200
  gamma: 1.0e-4
  sources:
    - {x: 60, y: 60, k: 2.5}
motility: {mechanism: chemotaxis}
cells:
  - {centre: [54, 60], shape: {kind: circle, R: 5}}
  - {centre: [66, 60], shape: {kind: circle, R: 5}}
wound: {x: 60, y: 60, width: 40, height: 40}
