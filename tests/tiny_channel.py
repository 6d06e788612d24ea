"""The tiny channel scenario the Monte Carlo tests run (a transit in ~0.1 s): a 16-node
cell of R = 5 through a 7 um x 4 um barrier at V = 6 um/min, on a 64 x 30 um domain."""
import copy

BASE = {
    "name": "tiny_channel",
    "time": {"dt": 0.1, "t_end": 8.0},
    "domain": {"width": 64, "height": 30},
    "mesh": {"h": 6},
    "signal": {"D": 200, "sources": [{"x": 60, "y": 15, "k": 2.5}]},
    "motility": {"mechanism": "velocity", "V": 6},
    "cell_defaults": {"n_nodes": 16},
    "cells": [{"centre": [8, 15], "shape": {"kind": "circle", "R": 5}}],
    "channel": {"x_start": 14, "y_axis": 15, "lc_width": 12, "snb_width": 7, "snb_length": 4,
                "lc_length_before": 4, "lc_length_after": 12},
    "phases": {"tolerance": 0.25},
}


def tiny_channel(tolerance: float = 0.25) -> dict:
    """A fresh copy of `BASE` with the phase-3 tolerance (um) given."""
    data = copy.deepcopy(BASE)
    data["phases"]["tolerance"] = tolerance
    return data
