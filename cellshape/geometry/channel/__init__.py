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
* the walls hold the polygon's *edges*, not only its nodes (:func:`hold_edges`): an edge
  whose end nodes are in the channel may still cross a section boundary farther from the
  axis than the narrower width allows, cutting the wall's corner.  Such an edge is put on
  the corner by moving its end node on the *wider* side of the boundary towards the axis
  (the node inside the narrower section is held there by that section's walls and
  stays); the edge then rests on the corner ("corner-to-edge contact") and counts as a
  wall contact segment for the force of Eq 7.8 (:func:`cellshape.contact.walls.wall_forces`,
  ``corner``) and, at its end nodes, for the friction of Eq 7.14 (:func:`constrain_step`,
  ``corner``).

Profiles: w(x) is piecewise *linear* - segments of constant width or linear
tapers (:class:`Channel` ``sections``), the SNB device being the shorthand of three of
them - so a wall may slope.  On a sloped wall the node rule is still the squeeze
(n_ob = +-e_y, tau = e_x, a node ending inside is clamped vertically onto the wall;
docs/model.md section 2).  The edge rule is exact for sloped walls: within a section the
wall is a straight line, so a straight edge between free nodes can cut the solid only at
a section boundary, bounded there by the smaller one-sided half width (:func:`kernels._cut`).

Forces on the wall (Eq 7.8) follow the Hertz scaling of Eq 7.6-7.7; see
:func:`cellshape.contact.walls.wall_forces`.

Friction (Eq 7.14): ``|f_j|`` in ``dx_j -= min(1, mu_f |f_j|) (dx_j . tau) tau`` is
**Q_m at node j, the repelling force per unit membrane length** (kg/min^2, the units of
the traction P of Eq 7.4; :attr:`cellshape.contact.walls.WallLoad.node_force`): Eq 7.8 is
the quadrature of a line force -Q_m n on the contact part of the membrane, so the force
"at" a membrane point x_j is the density Q_m n, and the friction does not depend on N.
The readings compared and their measurements: docs/decisions/wall-friction.md.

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
