"""Morphoelastic substrate: velocity v and effective Eulerian strain eps (thesis Eq 7.2-7.3).

Equations (docs/model.md section 4; thesis Eq 7.2-7.3, chapter 3.2 Eq 3.4-3.5)::

    rho [Dv/Dt + v (div v)] - div sigma = f                              in Omega
    D eps/Dt + eps skw(L) - skw(L) eps + (tr eps - 1) sym(L) = -alpha eps in Omega
    v = 0 on the outer boundary
    sigma = E/(1+nu) [eps + nu/(1-2nu) tr(eps) I] + mu_1 sym(L) + mu_2 tr(sym L) I
    L = grad v,  D/Dt = d/dt + (v . grad)

Units: lengths um, time min, E and stresses kg/(um min^2), mu_1 and mu_2 kg/(um min),
rho kg/um^3, alpha 1/min, velocities um/min, nodal forces kg um/min^2.

Discretisation (decisions; the README's model section repeats them)
-------------------------------------------------------------------
* A FIXED Eulerian mesh (:class:`cellshape.fields.mesh.GridMesh`).  The velocity is continuous
  P1, stored nodally as ``v`` of shape (nv, 2); flattened C-order it is interleaved
  ``[x0, y0, x1, y1, ...]``, the DOF order of skfem's ``ElementVector(ElementTriP1())``.
  The strain is P0, ``eps`` of shape (ne, 2, 2), symmetric; every eps-dependent term
  uses one-point (centroid) quadrature, exact for P0 x grad(P1).
* Semi-implicit backward Euler, ``scheme="implicit"`` (one linear solve per step; linear
  in v^{n+1} but not symmetric, the skw(L) terms couple rotation into the stress)::

      eps* = eps^n - dt (v^n . grad) eps^n                      (explicit convection)
      eps^{n+1} = (eps* + dt [skw(L) eps* - eps* skw(L) + (1 - tr eps*) sym(L)]) / (1 + alpha dt)
      L = grad v^{n+1},  sigma^{n+1} = sigma(eps^{n+1}, L)
      int sigma^{n+1} : grad w + rho/dt int (v^{n+1} - v^n) . w
          = <f, w> - rho int [(v^n . grad) v^n + v^n div v^n] . w      for all w, w = 0 on dOmega

  ``<f, w>`` is the nodal load vector (Dirac point forces through the P1 basis,
  :func:`cellshape.fields.coupling.point_load`; or the Gaussian-smoothed alternative).
  The rho terms use the consistent P1 mass matrix and one-point quadrature.
* Convection of the P0 strain, ``(v . grad) eps``: first-order upwind finite volumes
  across interior element edges with the previous velocity, ``(v . grad) eps ~
  sum_f q_f (eps_upwind - eps_e) / |e|``; the flux through an edge is
  ``q_f = |edge| (v_a + v_b)/2 . n`` (exact for P1 v).  Sub-cycled automatically if the
  Courant number exceeds 0.9 (never at cell-scale velocities).  On triangles this
  scheme is consistent only on average over neighbouring elements (for flow along a
  grid line the two halves of a grid rectangle get 2/3 and 4/3 of the exact rate);
  it is a few per cent of d eps/dt at cell scale.  ``convection=False`` drops it.
* Displacement ``u += v dt`` at the fixed mesh nodes: the Eulerian approximation
  u(x, t) ~ int_0^t v(x, s) ds of the thesis (section 7.2.2), valid while displacements
  are small compared with the length over which v varies (the mesh does not move).
  With alpha = 0 the tissue returns to its original shape up to a residual of second
  order in the strain (relative residual ~ 2 x the peak strain): the P0 strain's
  nonlinear and convective terms leave a small self-equilibrated part.
* ``scheme="lagged"`` (the default) uses the previous step's L^n in the products of eps
  with L, so the operator is the constant symmetric positive definite K0, factorised once
  as L D L^T (:mod:`cellshape.fields.cholesky`): one forward and one backward solve per
  step, equally first order in dt, 2.5-3x cheaper than the implicit scheme's GMRES.  On
  every shipped scenario (without the random walk) the two differ by at most the implicit
  scheme's own dt error (docs/decisions/substrate-scheme.md).

Production solver (:class:`GridSubstrateSolver`, the default of :class:`Substrate`)
-----------------------------------------------------------------------------------
The eps-independent part of the operator K0 (viscosity, the ``c dt C : sym(L)`` part of
the elastic update, ``rho/dt M``; c = 1/(1 + alpha dt)) is assembled once and factorised
as L D L^T in the 2x2 blocks of the vertices (:class:`cellshape.fields.cholesky.BlockLDL`, the
factor the lagged scheme solves with).  The implicit system K(eps*) v = b is solved by
right-preconditioned GMRES (:mod:`.solver`) with that factor as the preconditioner
(K(0) = K0), from v = 0, until ``||b - K v||_2 <= rtol ||b||_2`` (free DOFs).  K(eps) is
applied matrix-free, K0's part and the eps-dependent part together, as one compiled pass
over the grid rectangles (gradient, 2x2 algebra, scatter of the load;
:func:`kernels._grid_eps_load`), plus ``rho/dt M x`` when rho > 0; the Gram-Schmidt of
the Arnoldi step is compiled too (:func:`solver._orthogonalise`).  An iteration costs one
triangular solve with the factor and one operator application; each gains a factor of
about ``0.2 max|eps|`` (the eps-dependent part is that small relative to K0), so
rtol = 1e-10 takes ~4 iterations at the migration scenario's peak strain 9e-3.  A solve
that needs ``refactor_after`` iterations, or fails to converge, refactorises K(eps) at
the current strain by sparse LU (assembled by vectorised numpy into a fixed CSR pattern)
for the steps that follow; a `fresh` copy starts again from K0's factor.  The known load
``b = f - int c C : eps* : grad w``, the gradient L^{n+1} and the strain update are
compiled passes as in the lagged step.  The tests' oracle (``tests/oracle_fields.py``,
the same :class:`cellshape.fields.solvers.SubstrateSolver` interface) assembles the whole
operator with scikit-fem forms every step, calls ``spsolve`` and updates the strain in
tensor form, convection edge by edge.

The measured cost of a step and of the alternatives tried: docs/performance.md.

Cost of a step: the free DOFs are
numbered in a fill-reducing order (minimum degree on the vertex graph, both DOFs of a
vertex together; :func:`assembly._fill_reducing_order`), which shrinks L + U of K0 from 673k to
561k nonzeros on the SNB10 mesh; on the :class:`cellshape.fields.mesh.GridMesh` the gradient
L = B v of the lagged step, the upwind transport and the load of the known stress are
compiled stencils (:class:`kernels._GridKernels`, numba); the product terms of eps with
L^n are formed once, in one pass, for the stress and the strain update (:func:`kernels._lagged_known`);
the residual check is evaluated only when read
(:class:`SolveStats`); and a substrate at rest (v = eps = L = 0) under zero load skips
the arithmetic of a step whose every term is exactly zero.

Layout: :mod:`.params` (material parameters, solve statistics), :mod:`.assembly` (P1
gradients, element matrices, the fixed CSR pattern, K0: :class:`.assembly.Operators`),
:mod:`.solver` (:class:`GridSubstrateSolver`: the step, GMRES, the lagged scheme's solve),
:mod:`.transport` (upwind strain transport), :mod:`.kernels` (the compiled grid
stencils), :mod:`.core` (the :class:`Substrate`: state, step through its solver,
sampling).
"""
from .assembly import p1_gradients
from .core import Substrate
from .params import SolveStats, SubstrateParams
from .solver import GridSubstrateSolver

__all__ = ["GridSubstrateSolver", "SubstrateParams", "SolveStats", "Substrate", "p1_gradients"]
