"""Equilibrium templates of cells (thesis section 7.2.3, Table 7.3, Eq 7.15; docs/model.md 1).

A template is the equilibrium shape of a cell in its own frame: the offsets xhat_j of
its N boundary nodes from the cell centre, sampled at the parameter angles
theta_j = 2 pi j / N, j = 0..N-1, returned as a float array of shape (N, 2) in
micrometres (um), counter-clockwise.  Each template is centred on the origin: the mean
of its nodes is 0 (to rounding), as the centre of a cell is the mean of its nodes.

Shapes (parameter t = theta_j):

- circle of radius R: R (cos t, sin t);
- ellipse with semi-axes a (along x) and b (along y): (a cos t, b sin t);
- hypocycloid with base-circle radius a and rolling-circle radius b:
  ((a - b) cos t + b cos((a - b) t / b), (a - b) sin t - b sin((a - b) t / b)).
  a/b = k must be an integer >= 3 so that the curve closes over one turn of t and is a
  simple star with k cusps (k = 4, the astroid, is the thesis's myofibroblast);
  its area is pi a^2 (k - 1)(k - 2) / k^2.

Table 7.3's ellipse (6.25, 4) and hypocycloid (20/sqrt(6), 5/sqrt(6)) both enclose
25 pi um^2, the circle R = 5: the polygons converge to it at O(N^-2).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["parameter_angles", "circle", "ellipse", "hypocycloid", "blend", "template", "from_spec",
           "KINDS"]


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
        raise ValueError(f"the number of boundary nodes n must be an integer >= 3; got {n!r}")
    return int(n)


def _check_positive(name: str, value) -> float:
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a positive finite length in um; got {value!r}")
    return value


def parameter_angles(n: int) -> np.ndarray:
    """The sampling angles theta_j = 2 pi j / n, j = 0..n-1 (rad), shape (n,)."""
    n = _check_n(n)
    return 2.0 * np.pi * np.arange(n) / n


def circle(R: float, n: int) -> np.ndarray:
    """Circle template of radius R (um) with n nodes: R (cos theta_j, sin theta_j).

    The polygon is the regular n-gon inscribed in the circle: area
    (n/2) R^2 sin(2 pi/n), CSI = (pi/n)/tan(pi/n).

    Returns
    -------
    ndarray, shape (n, 2)
        Offsets from the centre (um), counter-clockwise.
    """
    R = _check_positive("R", R)
    t = parameter_angles(n)
    return np.column_stack([R * np.cos(t), R * np.sin(t)])


def ellipse(a: float, b: float, n: int) -> np.ndarray:
    """Ellipse template (a cos theta_j, b sin theta_j), semi-axes a along x, b along y (um).

    The continuous ellipse has area pi a b; the sampled polygon has
    (n/2) a b sin(2 pi/n), an O(n^-2) deficit.  Table 7.3 fibroblast: a = 6.25, b = 4.

    Returns
    -------
    ndarray, shape (n, 2)
        Offsets from the centre (um), counter-clockwise.
    """
    a = _check_positive("a", a)
    b = _check_positive("b", b)
    t = parameter_angles(n)
    return np.column_stack([a * np.cos(t), b * np.sin(t)])


def hypocycloid(a: float, b: float, n: int) -> np.ndarray:
    """Hypocycloid template: base-circle radius a, rolling-circle radius b (um).

    ((a-b) cos t + b cos((a-b) t/b), (a-b) sin t - b sin((a-b) t/b)), t = theta_j.
    k = a/b must be an integer >= 3 (k cusps, the first at (a, 0)); Table 7.3
    myofibroblast: a = 20/sqrt(6), b = 5/sqrt(6) (k = 4, the astroid, area 25 pi).

    Returns
    -------
    ndarray, shape (n, 2)
        Offsets from the centre (um), counter-clockwise.

    Raises
    ------
    ValueError
        If a/b is not an integer >= 3 (to relative 1e-9): for other ratios the curve
        does not close over one turn (non-integer) or degenerates to a segment (k = 2).
    """
    a = _check_positive("a", a)
    b = _check_positive("b", b)
    k = a / b
    if abs(k - round(k)) > 1e-9 * k or round(k) < 3:
        raise ValueError(
            f"hypocycloid needs a/b to be an integer >= 3 (a closed, simple star); "
            f"got a={a}, b={b}, a/b={k}"
        )
    t = parameter_angles(n)
    m = (a - b) / b
    return np.column_stack(
        [(a - b) * np.cos(t) + b * np.cos(m * t), (a - b) * np.sin(t) - b * np.sin(m * t)]
    )


def blend(xhat_from, xhat_to, w: float) -> np.ndarray:
    """Node-wise blend of two templates, (1 - w) xhat_from + w xhat_to (um).

    The differentiation template of docs/model.md section 1 (the node-wise form of the thesis's
    parameter blend, Eq 7.15), with w = 1 - exp(-lambda_w (t - t_w)) supplied by the
    caller.  Both templates must have the same N and be sampled at the same theta_j;
    the blend of centred templates is centred.

    Parameters
    ----------
    xhat_from, xhat_to : array_like, shape (N, 2)
        Templates at w = 0 and w = 1 (um).
    w : float
        Blend weight in [0, 1] (dimensionless).
    """
    a = np.asarray(xhat_from, dtype=float)
    b = np.asarray(xhat_to, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(
            f"blend needs two templates of equal shape (N, 2); got {a.shape} and {b.shape}"
        )
    w = float(w)
    if not 0.0 <= w <= 1.0:
        raise ValueError(f"blend weight w must lie in [0, 1]; got {w!r}")
    return (1.0 - w) * a + w * b


_TEMPLATES = {
    "circle": (circle, ("R",)),
    "ellipse": (ellipse, ("a", "b")),
    "hypocycloid": (hypocycloid, ("a", "b")),
}
KINDS = tuple(_TEMPLATES)
"""The template kinds understood by :func:`template`."""


def template(kind: str, n: int, **params) -> np.ndarray:
    """Template of the given kind with n nodes: ``template("ellipse", 40, a=6.25, b=4)``.

    Parameters
    ----------
    kind : {"circle", "ellipse", "hypocycloid"}
    n : int
        Number of boundary nodes (>= 3).
    **params
        Exactly the shape's lengths in um: ``R`` for a circle; ``a, b`` for an ellipse
        (semi-axes) or a hypocycloid (base and rolling radii).

    Raises
    ------
    ValueError
        For an unknown kind, or missing or unexpected parameters.
    """
    try:
        func, names = _TEMPLATES[kind]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown template kind {kind!r}; choose one of {', '.join(KINDS)}"
        ) from None
    missing = [p for p in names if p not in params]
    extra = sorted(set(params) - set(names))
    if missing or extra:
        raise ValueError(
            f"template {kind!r} takes parameters {', '.join(names)}"
            + (f"; missing {', '.join(missing)}" if missing else "")
            + (f"; unexpected {', '.join(extra)}" if extra else "")
        )
    return func(*(params[p] for p in names), n)


def from_spec(shape, n: int) -> np.ndarray:
    """Template of a scenario shape (`params.model.Circle`, `Ellipse`, `Hypocycloid`: a
    dataclass with ``kind`` and its lengths in um) with n nodes."""
    params = {k: v for k, v in dataclasses.asdict(shape).items() if k != "kind"}
    return template(shape.kind, n, **params)
