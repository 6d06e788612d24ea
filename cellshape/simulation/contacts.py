"""The cell-cell contact resolution the membrane's acceptance rule is given.

`cells.membrane.move` (layer 3) resolves contacts through a `cells.membrane.Contacts`;
:class:`CellContacts` is that object for the cells of a simulation, made of the contact
layer's functions (`contact.cellcell`: bounding boxes, shared flat interfaces of Eq 7.13
for both cells at once, the overlap test).
"""
from __future__ import annotations

import numpy as np

from ..contact import cellcell as contact

__all__ = ["CellContacts"]


class CellContacts:
    """Contacts between polygons with node offsets `offsets` (cumulative node counts) and
    compliances `compliances` (`contact.law.compliance` of each cell's E_c, nu_c)."""

    def __init__(self, offsets: np.ndarray, compliances: list[float]):
        self.offsets = offsets
        self.compliances = compliances

    def pairs(self, polygons: list[np.ndarray]) -> list[tuple[int, int]]:
        return contact.box_pairs(contact.boxes(np.concatenate(polygons), self.offsets), 0.0)

    def resolve(self, polygons, pairs, fixed):
        return contact.resolve_contacts(polygons, self.compliances, pairs, fixed=fixed)

    def overlap(self, a: np.ndarray, b: np.ndarray) -> bool:
        return contact.overlap(a, b)
