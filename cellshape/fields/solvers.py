"""The interfaces of the field solvers, and the choice of solver a simulation is given.

A field object (:class:`cellshape.fields.signal.Signal`,
:class:`cellshape.fields.substrate.Substrate`) holds the state of its field and delegates
the discrete step to a solver object built for it:

* :class:`SignalSolver`, built as ``solver(mesh, D, kappa, dt)``; production:
  :class:`cellshape.fields.signal.GridSignalSolver` (matrix assembled and factorised once,
  grid stencils for the right-hand side).
* :class:`SubstrateSolver`, built as ``solver(substrate)`` from the substrate's mesh,
  parameters, dt and scheme; production:
  :class:`cellshape.fields.substrate.GridSubstrateSolver` (matrix-free operator, GMRES
  preconditioned by the factor of the constant operator, compiled grid stencils).

The tests' oracles (scikit-fem forms assembled every step, ``spsolve``) implement the
same interfaces in ``tests/oracle_fields.py``.  :class:`FieldSolvers` names the solver of
each field for a :class:`cellshape.simulation.loop.Simulation`; ``None`` is the production
solver.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

__all__ = ["FieldSolvers", "SignalSolver", "SolveClock", "SubstrateSolver"]


class SignalSolver(Protocol):
    """One step of Eq 7.1 for a :class:`cellshape.fields.signal.Signal`."""

    def step(self, c: np.ndarray, sources: np.ndarray, rates: np.ndarray,
             v: np.ndarray | None, extra_load: np.ndarray | None) -> np.ndarray:
        """c^{n+1} (nv,) from c^n, point sources (m, 2) um with rates (m,), nodal v^n
        (nv, 2) um/min or None, and an optional (nv,) right-hand-side term."""

    def source_load(self, sources: np.ndarray, rates: np.ndarray) -> np.ndarray:
        """Nodal load ``sum_s k_s phi_i(x_s)`` (nv,) (may be read-only)."""

    def steady(self, load: np.ndarray) -> np.ndarray:
        """The steady state ``(D K + D kappa R) c = load`` (v = 0)."""

    def fresh(self) -> "SignalSolver":
        """A solver for a new signal at rest, sharing what a step never changes."""


class SubstrateSolver(Protocol):
    """One step of Eq 7.2-7.3 for a :class:`cellshape.fields.substrate.Substrate`.

    ``stats`` (:class:`cellshape.fields.substrate.SolveStats`) describes its solves.
    """

    stats: object

    def step(self, e: np.ndarray, Lc: np.ndarray, v: np.ndarray, v_prev: np.ndarray,
             moving: bool, load: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(v^{n+1} flat (2 nv,), L^{n+1} (4, ne), eps^{n+1} (3, ne)) from the strain
        components e (3, ne; xx, xy, yy), the gradient Lc (4, ne; 00, 01, 10, 11) of
        v^n (nv, 2), v^{n-1}, whether some v^n != 0, and the nodal load (nv, 2)."""

    def fresh(self) -> "SubstrateSolver":
        """A solver for a new substrate at rest, sharing what a step never changes."""

    def restore(self, e: np.ndarray) -> None:
        """Rebuild what pickling dropped, for the strain components e (3, ne)."""


@dataclass(frozen=True)
class FieldSolvers:
    """The solver of each field of a simulation: a factory per field, None = production.

    signal : ``(mesh, D, kappa, dt) -> SignalSolver``; substrate : ``(substrate) ->
    SubstrateSolver``.  Frozen and hashable: simulations with equal choices share the
    cached field solvers of :func:`cellshape.simulation.setup.field_solvers`.
    """

    signal: Callable | None = None
    substrate: Callable | None = None


class SolveClock:
    """The calls and the total wall time (s) of a solver's triangular solves.

    ``solve(factor, b)`` is ``factor.solve(b)``, timed; `cellshape bench` reads ``calls``
    and ``total`` to split the solves out of a step.
    """

    __slots__ = ("calls", "total")

    def __init__(self) -> None:
        self.calls, self.total = 0, 0.0

    def solve(self, factor, b: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        x = factor.solve(b)
        self.total += time.perf_counter() - t0
        self.calls += 1
        return x
