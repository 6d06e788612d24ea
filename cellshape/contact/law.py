"""The Hertz contact law (thesis Eq 7.6-7.7), stated once for cells and walls.

* :func:`compliance`: a body's share (1 - nu^2)/E of 1/E* (um min^2/kg);
* :func:`effective_modulus`: E* of two bodies, 1/E* = (1-nu_1^2)/E_1 + (1-nu_2^2)/E_2
  (Eq 7.6; E = inf is a rigid body, compliance 0);
* :func:`hertz_stress`: the Hertz stress scale (pi/4) d E* (kg/(um min^2));
* :func:`hertz_q`: the repelling force per unit membrane length Q = (pi/4) d E* / |l_m|
  (Eq 7.7; kg/min^2) for an overlap depth d (um) and a contact length |l_m| (um).

Every function is a scalar numba kernel inlined into its compiled callers (the walls'
pass, :mod:`cellshape.contact.wall_kernels`) and called from Python by cell-cell
contact and the forces on the substrate.  Moduli in kg/(um min^2), lengths in um.
"""
from __future__ import annotations

import math

from ..support.jit import kernel

__all__ = ["compliance", "effective_modulus", "hertz_stress", "hertz_q"]


@kernel(inline=True)
def compliance(E, nu):
    """(1 - nu^2) / E (um min^2/kg): a body's share of 1/E* (Eq 7.6); 0 for E = inf."""
    return (1.0 - nu * nu) / E


@kernel(inline=True)
def effective_modulus(E_1, nu_1, E_2=math.inf, nu_2=0.0):
    """E* of Eq 7.6 (kg/(um min^2)): 1 / ((1-nu_1^2)/E_1 + (1-nu_2^2)/E_2); E_2 = inf is
    a rigid body (the default; E* = E_1 / (1 - nu_1^2)), whose nu_2 does not matter."""
    return 1.0 / (compliance(E_1, nu_1) + compliance(E_2, nu_2))


@kernel(inline=True)
def hertz_stress(d, e_star):
    """The Hertz stress scale (pi/4) d E* (kg/(um min^2)) of an overlap depth d (um)."""
    return 0.25 * math.pi * d * e_star


@kernel(inline=True)
def hertz_q(d, e_star, l_m):
    """Q = (pi/4) d E* / |l_m| (Eq 7.7; kg/min^2): the repelling force per unit membrane
    length of an overlap depth d (um) spread over the contact length l_m (um)."""
    return hertz_stress(d, e_star) / l_m
