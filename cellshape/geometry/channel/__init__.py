"""The microtube of Mak et al. (2013): a channel along x with a stepped width profile.

Thesis section 7.3.5 and docs/model.md sections 2-3.  The device is a large channel (LC,
15 um wide), a subnuclear barrier (SNB10: 3.3 um wide, 10 um long) and a second LC.
Its walls are the horizontal lines ``y = y_axis +- w(x)/2``; before ``x_start`` lies
the open reservoir the cell comes from and after ``x_end`` the open outlet, neither
with walls.

Wall rule (docs/model.md section 2, a decision of the project):

* a node is *in contact* when it lies in the channel (``x_start <= x <= x_end``) with
  ``|y - y_axis| >= w(x)/2`` (up to a small tolerance);
* the obstacle normal is ``n_ob = +-e_y`` (pointing from the channel axis into the
  nearer wall) and the tangent ``tau = e_x``;
* the vertical step faces where the width changes do **not** block nodes: a node whose
  step ends inside a narrower section is squeezed (clamped in y) to that section's
  width.  The same rule squeezes the nodes of a cell entering the channel mouth from
  the reservoir to the LC width.  Nearest-point projection onto the step faces is
  deliberately not used: with it a 9 um cell driven by beta_0 = 10 against springs
  E_c = 5 can never enter a 3.3 um gap.
* the walls hold the polygon's *edges*, not only its nodes
  (:func:`hold_edges`): an edge whose end nodes are in the channel may still cross a
  section boundary farther from the axis than the narrower width allows, cutting the
  wall's corner (before this rule up to 6.3 um^2 of the cell lay inside the solid in
  ~35-45% of the frames of ``microtube_snb10.yaml``, seeds 1-4).  Such an edge is put on
  the corner by moving its end node on the *wider* side of the boundary towards the axis
  (the node inside the narrower section is held there by that section's walls and stays;
  the least-norm lever rule that moved both pushed it across the 3.3 um SNB onto the
  cell's far side, the polygon folded, and the cell sat out steps: SNB10 transit 17.7
  min instead of 14.2, 6 of 100 E_c = 1 samples jammed); the edge then rests on the
  corner ("corner-to-edge contact") and
  counts as a wall contact segment for the force of Eq 7.8 (:func:`wall_forces`,
  ``corner``) and, at its end nodes, for the friction of Eq 7.14 (:func:`constrain_step`,
  ``corner``).

Profiles: w(x) is piecewise *linear* - segments of constant width or linear
tapers (:class:`Channel` ``sections``), the SNB device being the shorthand of three of
them - so a wall may slope.  On a sloped wall the node rule is still the squeeze
(n_ob = +-e_y, tau = e_x, a node ending inside is clamped vertically onto the wall; the
true sloped normal was measured to fold the polygon on a 15 -> 3.3 um taper: docs/model.md
section 2).  The edge rule is exact for sloped walls: within a section the wall is a
straight line, so a straight edge between free nodes can cut the solid only at a section
boundary, bounded there by the smaller one-sided half width (:func:`kernels._cut`).

Forces on the wall (Eq 7.8) follow the Hertz scaling of Eq 7.6-7.7; see
:func:`wall_forces`.

Friction (Eq 7.14), a decision of the project: ``|f_j|`` in
``dx_j -= min(1, mu_f |f_j|) (dx_j . tau) tau`` is **Q_m at node j, the repelling force
per unit membrane length** (kg/min^2, the units of the traction P of Eq 7.4;
:attr:`WallLoad.node_force`).  Eq 7.8 is the quadrature of a line force -Q_m n on the
contact part of the membrane, so the force "at" a membrane point x_j is the density Q_m n.  Three readings were measured on
``scenarios/microtube_snb10.yaml`` (chemotaxis; values over the contact nodes, N = 40):

====================================  =============  ==============  =================
|f_j|                                 LC (mean/max)  SNB (mean/max)  N = 80 vs N = 40
====================================  =============  ==============  =================
A  lumped point force Q_m dGamma_j    0.66 / 1.04    2.1 / 3.1       halves (1/N)
B  per-length force Q_m (chosen)      0.48 / 0.74    1.4 / 1.9       unchanged
C  node Hertz force (pi/4) d_j E*     4.9 / 7.5      24 / 34         unchanged
====================================  =============  ==============  =================

* A, the literal point force, scales with the segment length: with mu_f = 1 the mean
  speed wholly in the first LC is 4.15 um/min at N = 40 but 5.97 at N = 80 (3 seeds,
  substrate off) - the friction depends on the discretisation.  B gives 5.58 and 5.43.
* C makes mu_f |f_j| >= 1 in the SNB for mu_f >= ~0.04: the nodes on the barrier walls
  stop and the cell never leaves the SNB (0/3 seeds exit within 80 min at mu_f = 0.04
  and 0.06; at 0.03 the SNB passage takes 11.9 min instead of 6), which contradicts the
  thesis's Monte Carlo over mu_f ~ U(0.03, 0.06) in which cells transit.
* B is N-independent and makes the friction Amontons-Coulomb-like: the centre is slowed
  by ~(1/N) sum_contact mu_f Q_m = mu_f (Hertz total) / perimeter, independent of N and
  of the contact length.  At N = 40 it is 0.7 times A, so it keeps the thesis's magnitude.

With B the friction is weak in the thesis's range: on 10 paired seeds (default scenario,
substrate on) the transit (front entering the first LC to front at the exit) takes
13.57 / 13.62 / 13.73 / 13.88 / 14.83 min for mu_f = 0 / 0.03 / 0.06 / 0.1 / 0.3; every
pair is longer at 0.06 than at 0.03 (by +0.11 min on average), and the mean speed wholly
in the first LC goes from 7.67 (mu_f = 0) to 7.63 (0.03) and 7.30 um/min (0.3), inside the
thesis's 6-20 um/min.  The slowing in the SNB comes from the squeeze and the mobility
reduction (CSI/CSI_0 + A/A_0)/2 of Eq 7.12, not from friction (the SNB passage takes
about as long with mu_f = 0).

The package by concern: :mod:`~cellshape.geometry.channel.profile` (the width profile
:class:`Channel` and the point queries on it), :mod:`~cellshape.geometry.channel.constraints` (the
walls on a step's nodes and edges), :mod:`~cellshape.geometry.channel.kernels` (their compiled
loops).  The Hertz wall forces are in the contact layer (:mod:`cellshape.contact.walls`,
:mod:`cellshape.contact.wall_kernels`); the numpy statements of the same rules, the tests'
oracle, are tests/oracle_walls.py.

Units: um, min, kg.  Stress 1 kg/(um min^2) = 277.78 Pa (:data:`KPA_PER_STRESS_UNIT`).
"""
from __future__ import annotations

from ...support.tolerances import WALL_CONTACT_TOL
from .constraints import constrain_step, corner_segments, edges_clear, hold_edges
from .profile import KPA_PER_STRESS_UNIT, Channel, clamp, in_contact, wall_normal

__all__ = [
    "KPA_PER_STRESS_UNIT",
    "WALL_CONTACT_TOL",
    "Channel",
    "in_contact",
    "wall_normal",
    "constrain_step",
    "clamp",
    "hold_edges",
    "corner_segments",
    "edges_clear",
]
