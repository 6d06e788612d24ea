"""Material parameters of the substrate (Eq 7.3) and the statistics of its linear solves."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...params.model import SubstrateParams as _SubstrateSchema
from ...params.model import default

__all__ = ["SubstrateParams", "SolveStats"]


def _schema(name: str) -> float:
    """The scenario schema's default of substrate key `name` (the one place it is stated)."""
    return default(_SubstrateSchema, name)


@dataclass(frozen=True)
class SubstrateParams:
    """Material parameters of the morphoelastic substrate.

    The defaults are the scenario schema's (`cellshape.params.model.SubstrateParams`, Table 7.1):
    stated there once and read here.

    Attributes
    ----------
    E : float
        Young's modulus E_s, kg/(um min^2) (100 = 27.8 kPa).
    nu : float
        Poisson ratio nu_s, dimensionless, in (-1, 0.5).
    mu_1, mu_2 : float
        Shear and bulk viscosity, kg/(um min).
    rho : float
        Density, kg/um^3; 0 (default) is the quasi-static limit (the physical value
        1.02e-15 kg/um^3 is negligible at cell scale).
    alpha : float
        Rate of permanent (plastic) deformation in Eq 7.2, 1/min.
    """

    E: float = _schema("E_s")
    nu: float = _schema("nu_s")
    mu_1: float = _schema("mu_1")
    mu_2: float = _schema("mu_2")
    rho: float = _schema("rho")
    alpha: float = _schema("alpha")

    def __post_init__(self) -> None:
        for name in ("E", "nu", "mu_1", "mu_2", "rho", "alpha"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"SubstrateParams.{name} must be a finite number, got {value!r}")
        if self.E <= 0:
            raise ValueError(f"SubstrateParams.E must be > 0 (kg/(um min^2)), got {self.E}")
        if not -1.0 < self.nu < 0.5:
            raise ValueError(f"SubstrateParams.nu must lie in (-1, 0.5), got {self.nu}")
        for name in ("mu_1", "mu_2", "rho", "alpha"):
            if getattr(self, name) < 0:
                raise ValueError(f"SubstrateParams.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def lame(self) -> tuple[float, float]:
        """Plane-strain Lame parameters (lambda, mu) of E/(1+nu)[eps + nu/(1-2nu) tr eps I]."""
        lam = self.E * self.nu / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))
        mu = self.E / (2.0 * (1.0 + self.nu))
        return lam, mu


@dataclass
class SolveStats:
    """Statistics of the linear solves of a :class:`Substrate`.

    ``iterations`` (GMRES iterations = triangular solves with the stored LU in the last
    step; 1 for the lagged scheme and the reference path) and ``residual`` (final
    ``||b - K v|| / ||b||``) describe the last step; ``refactorisations`` (after the
    initial factorisation), ``total_iterations`` and ``steps`` are cumulative;
    ``substeps`` is the number of convection sub-steps of the last step.

    The lagged scheme's residual (one product with K0 and two norms, ~10% of a step) is
    evaluated only when ``residual`` is read: the step stores the solve's right-hand side
    and solution, nothing else changes.
    """

    iterations: int = 0
    residual_value: float = field(default=0.0, repr=False)
    refactorisations: int = 0
    total_iterations: int = 0
    steps: int = 0
    substeps: int = 1
    _pending: object = field(default=None, repr=False, compare=False)

    @property
    def residual(self) -> float:
        """``||b - K v|| / ||b||`` of the last step's solve."""
        if self._pending is not None:
            self.residual_value = float(self._pending())
            self._pending = None
        return self.residual_value

    @residual.setter
    def residual(self, value: float) -> None:
        self.residual_value = float(value)
        self._pending = None

    def defer_residual(self, evaluate) -> None:
        """Set the residual to ``evaluate()``, called on first read."""
        self._pending = evaluate

    def __getstate__(self) -> dict:
        self.residual  # evaluate before pickling (the closure holds the solver's arrays)
        return self.__dict__.copy()

