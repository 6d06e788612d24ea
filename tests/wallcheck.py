"""Test helper: the area of cell polygons inside the microtube's wall solids (shapely).

The wall solids of a `Channel` are, for each section [x_k, x_k+1] of width w_k, the two
rectangles beyond y_axis +- w_k/2 (reaching `reach` um from the axis).  This is the
independent oracle of `channel.hold_edges`: it knows nothing of corners or lever rules.
"""
from __future__ import annotations

import numpy as np
import shapely


def wall_solids(channel, reach: float = 1.0e4):
    """The wall solids of `channel` as one shapely geometry (um)."""
    boxes = []
    e, w, y0 = channel.edges, channel.widths, channel.y_axis
    for k in range(len(w)):
        boxes.append(shapely.box(e[k], y0 + w[k] / 2, e[k + 1], y0 + reach))
        boxes.append(shapely.box(e[k], y0 - reach, e[k + 1], y0 - w[k] / 2))
    return shapely.union_all(boxes)


def area_in_walls(channel, nodes, solids=None) -> float:
    """Area (um^2) of the polygon `nodes` (N, 2) inside the wall solids."""
    solids = wall_solids(channel) if solids is None else solids
    poly = shapely.make_valid(shapely.polygons(np.asarray(nodes, float)))
    return float(shapely.area(shapely.intersection(poly, solids)))
