"""Mesh-convergence study of the substrate solver (thesis section 7.3.1).

The thesis solves Eq 7.2 with the traction forces of Eq 7.4 of "one large non-moving
cell" on dimensionless parameters, refines the mesh and reports the observed
convergence rate of the L2 norm of the velocity, 1.8998 (theory for smooth solutions:
2 for P1 elements).  :func:`fe_convergence` repeats that experiment:

* domain: the unit square, v = 0 on its boundary; a fixed circular cell (a polygon of
  ``n_nodes`` nodes, radius ``radius``, centre ``centre``) that pulls with point forces
  ``P n_j dGamma_j`` at its segment midpoints (Eq 7.4, n_j the inward normal);
* ``levels`` nested uniform meshes, h = h0, h0/2, ..., each run for ``steps`` steps of
  ``dt`` from rest with the same forces;
* error of level k: ``||I v_k - v_finest||_L2``, the coarse P1 velocity interpolated at
  the finest mesh's vertices (exact: the meshes are nested) and the norm taken with the
  finest mesh's P1 mass matrix; observed rates ``log2(e_k / e_{k+1})``.

What the numbers mean (defaults: 5 levels h = 1/8 .. 1/128, N = 40, P = 0.01, E = 1,
nu = 0.3, mu_1 = mu_2 = 1, alpha = 0.1, 10 steps of dt = 0.1; tests/test_verification.py):

* Dirac point forces make v logarithmically singular at every force point.  No P1
  function approximates ``log r`` in L2 better than ~c h on the element holding the
  point, so the *global* L2 error is O(h) asymptotically: measured rates 1.16, 0.72,
  0.73 against the finest mesh (they fluctuate with the position of the points in their
  elements).  The thesis's 1.8998 is not reproducible in this norm; a single Dirac
  force in plain linear elasticity behaves the same (rates 0.6-1.3).
* Away from the force points (``exclude_radius=0.1``: the norm over the elements whose
  centroid is farther than that from every force point) the error is O(h^2 |log h|):
  rates 1.72, 1.91, 2.01 against the finest mesh, 1.69, 1.84, 1.74 between
  consecutive meshes.
* Point forces denser than the mesh (``n_nodes=400``: a line of traction, the regime
  of a cell much larger than h): 1.41, 1.55, 2.07 (consecutive: 1.34, 1.38, 1.88).
* Gaussian-smoothed forces (``forces="gaussian"``, Part II of the thesis) give a smooth
  solution and second order: 1.75, 1.97, 2.25 (consecutive: 1.71, 1.90, 1.97).
* Comparing every level against the finest mesh biases the last rate upwards: for
  errors ``C h^p`` aligned between levels the last ratio is ``2^p + 1`` instead of
  ``2^p`` (p = 1.5 reads as 1.94).  The consecutive-mesh rates
  ``log2(|v_k - v_{k+1}| / |v_{k+1} - v_{k+2}|)`` are returned too
  (``pairwise_rates``), free of that bias; the last of them is the headline
  ``observed_rate``.
* P sets the strain: the singular strain at the force points grows like 1/h, and the
  (1 - tr eps) and rotation terms of Eq 7.2 are nonlinear, so with strains of order one
  near the points the far field stops converging cleanly (P = 1: max strain 0.39 on the
  finest mesh, global rates 0.95, 0.42, 0.65).  The default P = 0.01 keeps the strain
  below 0.01 (the linear regime).
"""
from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["THEORY", "circle_traction", "fe_convergence"]

#: The expected L2 order of the velocity per force model (printed with every result).
THEORY = {
    "dirac": ("Dirac point loads make v log-singular at each force point; on uniform meshes "
              "the global L2 error of P1 elements is then O(h) (rate 1), O(h^2 |log h|) away "
              "from the points or for point forces denser than the mesh"),
    "gaussian": ("Gaussian-smoothed forces (thesis Part II) give a smooth solution, for which "
                 "P1 elements recover the L2 error O(h^2) (rate 2)"),
}


def circle_traction(n_nodes: int = 40, radius: float = 0.3, centre=(0.5, 0.5),
                    P: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints (n, 2) and point forces (n, 2) of a circular cell pulling with traction P.

    The cell is the counter-clockwise polygon ``centre + radius (cos t_j, sin t_j)``,
    t_j = 2 pi j / n_nodes; segment j carries ``P n_j dGamma_j`` at its midpoint, n_j the
    unit normal into the cell (Eq 7.4).  Units: lengths as given, P force per length.
    """
    if n_nodes < 3:
        raise ValueError(f"circle_traction needs n_nodes >= 3, got {n_nodes}")
    th = 2.0 * np.pi * np.arange(n_nodes) / n_nodes
    x = np.asarray(centre, float) + radius * np.stack([np.cos(th), np.sin(th)], axis=1)
    d = np.roll(x, -1, axis=0) - x
    length = np.linalg.norm(d, axis=1)
    inward = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]  # left of a CCW edge
    return x + 0.5 * d, P * inward * length[:, None]


def _solve_level(h, points, forces, params, dt, steps, force_model, width, convection):
    from cellshape.fields.coupling import gaussian_load, locate, point_load
    from cellshape.fields.mesh import uniform_grid
    from cellshape.fields.substrate import Substrate

    mesh = uniform_grid(1.0, 1.0, h)
    if force_model == "dirac":
        load = point_load(mesh, locate(mesh, points), forces)
    else:
        load = gaussian_load(mesh, points, forces, width)
    sub = Substrate(mesh, params, dt, convection=convection)
    for _ in range(steps):
        sub.step(load)
    return mesh, sub.v.copy(), float(np.abs(sub.eps).max())


def fe_convergence(levels: int = 5, h0: float = 1.0 / 8.0, *, n_nodes: int = 40,
                   radius: float = 0.3, P: float = 0.01, E: float = 1.0, nu: float = 0.3,
                   mu_1: float = 1.0, mu_2: float = 1.0, alpha: float = 0.1, dt: float = 0.1,
                   steps: int = 10, forces: str = "dirac", width: float = 0.03,
                   exclude_radius: float | None = None, convection: bool = True) -> dict:
    """Observed L2 convergence rate of the substrate velocity under mesh refinement (sec 7.3.1).

    Parameters (all dimensionless; the module docstring describes the experiment)
    ----------
    levels : number of nested uniform meshes (h0, h0/2, ..., h0 / 2^(levels-1)); the
        finest is the reference, so ``levels - 1`` errors and ``levels - 2`` rates.
    h0 : coarsest mesh spacing on the unit square.
    n_nodes, radius, P : the cell polygon and its traction per unit length (Eq 7.4).
    E, nu, mu_1, mu_2, alpha : substrate parameters (Eq 7.2-7.3).
    dt, steps : time step and number of steps from rest (same on every level).
    forces : ``"dirac"`` (point forces through the P1 basis) or ``"gaussian"`` (each
        delta replaced by a Gaussian of standard deviation ``width``).
    exclude_radius : if given, the L2 norm is taken only over the elements whose
        centroid is farther than this from every force point.
    convection : include the (v . grad) eps transport.

    Returns
    -------
    dict with ``observed_rate`` (the headline: the last consecutive-mesh rate,
    ``pairwise_rates[-1]``, free of the finest-mesh bias), ``pairwise_errors``
    (``||v_k - v_{k+1}||``) and ``pairwise_rates`` (``log2`` of their ratios), ``h``
    (spacings of the compared levels), ``errors`` (L2 errors against the finest mesh) and
    ``rates_vs_finest`` (their rates; also under the old name ``rates``), ``theory``
    (the expected order for the ``forces`` given, one sentence), ``max_strain`` (largest
    |eps| component on the finest mesh), ``seconds``.
    """
    import skfem
    from scipy.spatial import cKDTree

    from cellshape.fields.coupling import interpolate, locate
    from cellshape.fields.substrate import SubstrateParams

    if levels < 3:
        raise ValueError(f"fe_convergence needs levels >= 3 to observe a rate, got {levels}")
    if forces not in ("dirac", "gaussian"):
        raise ValueError(f"fe_convergence forces must be 'dirac' or 'gaussian', got {forces!r}")
    t0 = time.perf_counter()
    params = SubstrateParams(E=E, nu=nu, mu_1=mu_1, mu_2=mu_2, alpha=alpha)
    points, frc = circle_traction(n_nodes, radius, (0.5, 0.5), P)
    hs = [h0 / 2**k for k in range(levels)]
    sols = [_solve_level(h, points, frc, params, dt, steps, forces, width, convection) for h in hs]

    fine, v_fine, max_strain = sols[-1]
    basis = skfem.Basis(fine.skfem, skfem.ElementTriP1())
    if exclude_radius is None:
        weight = np.ones(fine.n_elements)
    else:
        centroids = fine.p[:, fine.t].mean(axis=1).T
        dist, _ = cKDTree(points).query(centroids)
        weight = (dist > exclude_radius).astype(float)

    @skfem.BilinearForm
    def weighted_mass(u, w, p):
        return p.weight * u * w

    M = weighted_mass.assemble(basis, weight=np.repeat(weight[:, None], basis.X.shape[1], axis=1))

    def norm(d: np.ndarray) -> float:
        return math.sqrt(float(sum(d[:, i] @ (M @ d[:, i]) for i in range(2))))

    on_fine = [interpolate(mesh, v, locate(mesh, fine.p.T)) for mesh, v, _ in sols]
    errors = np.array([norm(v - v_fine) for v in on_fine[:-1]])
    pairwise = np.array([norm(a - b) for a, b in zip(on_fine[:-1], on_fine[1:])])
    rates = np.log2(errors[:-1] / errors[1:])
    pair_rates = np.log2(pairwise[:-1] / pairwise[1:])
    return {
        "observed_rate": float(pair_rates[-1]),
        "rates_vs_finest": rates.tolist(),
        "rates": rates.tolist(),
        "theory": THEORY[forces],
        "h": hs[:-1],
        "errors": errors.tolist(),
        "pairwise_errors": pairwise.tolist(),
        "pairwise_rates": pair_rates.tolist(),
        "max_strain": max_strain,
        "seconds": time.perf_counter() - t0,
    }
