"""The geometric tolerances of the contact rules, each stated once (um, um^2).

They are different tolerances, not one value written twice: a wall is a line the
clamped nodes sit on up to rounding, while a cell-cell interface leaves the two cells'
nodes a deliberate gap (`contact.INTERFACE_GAP`, 1e-5 um) that must count as touching.
This module imports nothing of the package.
"""

#: A node within this distance (um) of a channel wall touches it (Eq 7.8, 7.13-7.14);
#: clamped nodes sit exactly on the wall up to rounding.
WALL_CONTACT_TOL: float = 1.0e-6

#: A node within this distance (um) of another cell's polygon touches it (Eq 7.5-7.7);
#: far above the interface gap `contact.INTERFACE_GAP` the contact resolution leaves.
CELL_CONTACT_TOL: float = 1.0e-3

#: A polygon is clear of the wall solids when no node or edge lies deeper in them than
#: this (um): `channel.edges_clear` and the final check of `channel.hold_edges`.
WALL_CLEAR_TOL: float = 1.0e-9

#: Overlap area (um^2) above which two proposed cell polygons are taken to overlap
#: (`contact.overlap`).
OVERLAP_AREA_TOL: float = 1.0e-9
