# One cancer cell through a microtube with a subnuclear barrier (thesis section 7.3.5,
# Table 7.4, Figs 7.12-7.13; docs/model.md sections 1-3 and 6).  Every value not stated
# here is the Table 7.1 default (E_c 5, nu_c 0.32, mu_f 0.03, beta_0 10, sigma_rw 1, ...).
#
# Device: the schema's SNB10 defaults - LC 15 um wide and 40 um long, SNB 3.3 x 10 um,
# LC 40 um (the LC lengths are not in the thesis) - from x_start = 155 to x_end = 245,
# centred in the 400 x 400 um domain on the axis y = 200.  Its walls are obstacles for
# the cell (the clamped channel of docs/model.md 2) and take its repelling forces (Eq 7.8).
#
# Cell: R = 9, phenotype "cancer", traction 0 (it exerts only repelling forces, on the
# walls).  It starts in the reservoir with its front 10 um before the entrance: the
# signal starts from c = 0, and the cell needs ~2.5 min to reach full speed, so starting
# right at the mouth would put the start-up in the LC and the speed minimum there
# (thesis: "there is a short distance before the cell enters the microtube ... the cell
# travels at maximal speed").
#
# Signal: one source at the channel exit (`at: channel_exit`: x = x_end = 245, y = y_axis,
# and it follows the geometry under --set channel.snb_length=30 or channel.segments=...),
# not engulfed (the run stops when the front reaches the exit, `channel.stop_at_exit`).  With gamma = 1e-6 and |grad c| ~ 4e-6 at
# the cell, the chemotactic drive is ~0.8 beta: ~7.5 um/min in the first LC, ~8.2 in the
# second.  Fixed velocity instead: --set motility.mechanism=velocity (V = 10 um/min).
#
# Mesh: h = 2 um in the band along the channel, 40 um far from it.  Cell-level results
# do not depend on h: on seeds 0-3 the transit times agree to 0.01 min and the CSI,
# pressure and speed numbers to <1% for h = 1, 1.5, 2 and 3 um; h = 2 is the cheapest of
# those that resolve the SNB (cellshape bench: median ~0.9-1.1 ms a step on the 2-core
# machine, ~0.25 s a transit).  Use --set mesh.h=1.5 for finer substrate fields (VTK output).
#
# Substrate: the lagged scheme (the default, written out: eps x L products with last step's
# L, a constant operator, one triangular solve a step; docs/model.md section 4).  Over a
# whole seeded transit (seeds 1-3) the node positions of the two schemes differ by at most
# 0.1 um, against 5.9 um between dt and dt/2 without the random walk
# (docs/decisions/substrate-scheme.md).  --set substrate.scheme=implicit for the new L
# everywhere.
#
# Horizon: the default transit takes ~14 min (front entering to front at the exit,
# 13.6 +- 0.4 over seeds); the slowest corner of the Monte Carlo of Table 7.5 (V = 6,
# mu_m = 0.6, mu_f = 0.06, also with E_c = 1) exits at 38-41 min, so t_end = 60.  The
# run stops at the exit, so the horizon costs nothing in a normal run.
name: microtube_snb10
description: A cancer cell (R = 9) migrates by chemotaxis through LC 40 / SNB10 / LC 40.
seed: 1
time: {dt: 0.07, t_end: 60.0, output_every: 1}
domain: {width: 400, height: 400}
mesh: {h: 2.0, h_coarse: 40}
substrate: {scheme: lagged}
signal:
  D: 874.5
  sources:
    - {at: channel_exit, engulf: false}
motility: {mechanism: chemotaxis}
cell_defaults: {traction: 0.0, phenotype: cancer}
cells:
  - {centre: [136, 200], shape: {kind: circle, R: 9}}
channel: {x_start: 155, y_axis: 200, mu_f: 0.03}
