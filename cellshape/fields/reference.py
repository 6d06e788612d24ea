"""The reference implementation of the field equations: scikit-fem forms, the oracle of the tests.

The production solvers (:class:`cellshape.fields.signal.Signal`, :class:`cellshape.fields.substrate.Substrate`)
assemble their constant matrices once and apply everything else as compiled stencils on
the tensor grid.  This module states the same discrete equations once more in the most
direct form -- scikit-fem forms at module level, assembled every step, ``spsolve`` -- so
that the tests can compare the two (``fast=False`` selects this path; tests/test_fast_path.py
runs a whole transit on both).  Nothing in a production run calls it.

* Signal (thesis Eq 7.1): backward Euler, P1, Robin boundary, explicit convection
  ``int c v . grad w`` (:func:`signal_step`).
* Substrate (thesis Eq 7.2-7.3): the semi-implicit step of the module docstring of
  :mod:`cellshape.fields.substrate`, tensor-form strain update (:func:`strain_update`), upwind
  transport of the P0 strain edge by edge (:meth:`SubstrateReference.convect`).

Units: um, min; D um^2/min, kappa 1/um; E and stresses kg/(um min^2), mu_1 and mu_2
kg/(um min), rho kg/um^3, alpha 1/min.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse.linalg as spla
import skfem
from skfem.helpers import ddot, dot, eye, grad, mul, sym_grad, trace, transpose

__all__ = ["SubstrateReference", "convection", "signal_step", "strain_update"]


# ------------------------------------------------------------------------------ signal
@skfem.BilinearForm
def signal_system(u, w, p):
    """``int u w / dt + D grad u . grad w`` (backward Euler, Eq 7.1)."""
    return u * w / p.dt + p.D * dot(grad(u), grad(w))


@skfem.BilinearForm
def signal_robin(u, w, p):
    """``D kappa int_dOmega u w`` (Robin condition dc/dn + kappa c = 0)."""
    return p.D * p.kappa * u * w


@skfem.LinearForm
def signal_old(w, p):
    """``int c^n w / dt``: the old step's mass term."""
    return p.c * w / p.dt


@skfem.LinearForm
def convection(w, p):
    """``int c v . grad w`` (= -int div(v c) w for v = 0 on the boundary), explicit."""
    return p.c * (p.vx * grad(w)[0] + p.vy * grad(w)[1])


def signal_step(mesh, c, D: float, kappa: float, dt: float, sources, rates, v=None,
                extra_load=None) -> np.ndarray:
    """One backward-Euler step of Eq 7.1 on the P1 space of ``mesh``; returns c^{n+1} (nv,).

    c : (nv,) c^n; sources : (m, 2) point sources (um) with rates (m,) ((conc) um^2/min),
    tested against the basis (``Basis.probes``); v : (nv, 2) nodal v^n (um/min) or None;
    extra_load : optional (nv,) vector added to the right-hand side.
    """
    skmesh = mesh.skfem
    basis = skfem.Basis(skmesh, skfem.ElementTriP1())
    fbasis = skfem.FacetBasis(skmesh, skfem.ElementTriP1())
    A = signal_system.assemble(basis, D=D, dt=dt) + signal_robin.assemble(fbasis, D=D,
                                                                          kappa=kappa)
    cq = basis.interpolate(c)
    b = signal_old.assemble(basis, c=cq, dt=dt)
    if v is not None:
        b = b + convection.assemble(basis, c=cq, vx=basis.interpolate(v[:, 0]),
                                    vy=basis.interpolate(v[:, 1]))
    rates = np.asarray(rates, dtype=float).ravel()
    on = rates != 0.0
    if on.any():
        pts = np.asarray(sources, dtype=float).reshape(-1, 2)[on]
        b = b + basis.probes(pts.T).T @ rates[on]
    if extra_load is not None:
        b = b + extra_load
    return spla.spsolve(A.tocsc(), b)


# --------------------------------------------------------------------------- substrate
def strain_update(eps: np.ndarray, L: np.ndarray, dt: float, alpha: float,
                  L_products: np.ndarray | None = None) -> np.ndarray:
    """Semi-implicit step of the strain equation of Eq 7.2 (convection excluded), tensor form.

    ``eps^{n+1} = (eps + dt [skw(Lp) eps - eps skw(Lp) - tr(eps) sym(Lp) + sym(L)]) / (1 + alpha dt)``

    eps, L : (..., 2, 2) strain (dimensionless) and velocity gradient L_ij = d v_i/d x_j
    (1/min); dt (min); alpha (1/min); ``L_products`` (Lp) the gradient used in the
    products with eps, default L (the implicit scheme; the lagged one passes L^n).  For a
    rigid rotation (L skew) the strain rotates with the material; for a uniaxial stretch at
    rate a it follows the Eulerian strain ``1 - exp(-a t)`` (to first order in dt).
    """
    Lp = L if L_products is None else L_products
    W = 0.5 * (Lp - np.swapaxes(Lp, -1, -2))
    Dp = 0.5 * (Lp + np.swapaxes(Lp, -1, -2))
    D = 0.5 * (L + np.swapaxes(L, -1, -2))
    tr = eps[..., 0, 0] + eps[..., 1, 1]
    return (eps + dt * (W @ eps - eps @ W - tr[..., None, None] * Dp + D)) / (1.0 + alpha * dt)


def _products(L, E):
    """``skw(L) E - E skw(L) - tr(E) sym(L)``: the products of the strain with L in Eq 7.2."""
    W = 0.5 * (L - transpose(L))
    return mul(W, E) - mul(E, W) - trace(E) * 0.5 * (L + transpose(L))


@skfem.BilinearForm
def substrate_operator(v, w, p):
    """``int sigma^{n+1}(v) : grad w``: the part of the stress linear in v^{n+1}.

    ``k C : X + mu_1 sym L + mu_2 tr(L) I`` with k = c dt, c = 1/(1 + alpha dt), X = sym L
    (+ the eps x L products when ``implicit``).
    """
    D = sym_grad(v)
    X = D + _products(grad(v), p.eps) if p.implicit else D
    sig = p.k * (2.0 * p.mu * X + p.lam * eye(trace(X), 2)) + p.mu1 * D + p.mu2 * eye(trace(D), 2)
    return ddot(sig, grad(w))


@skfem.LinearForm
def substrate_known(w, p):
    """``-int S : grad w`` of the stress known before the solve: c C : eps* (+ the lagged
    products with L^n)."""
    E = p.eps
    S = p.c * (2.0 * p.mu * E + p.lam * eye(trace(E), 2))
    if not p.implicit:
        X = _products(p.Lold, E)
        S = S + p.k * (2.0 * p.mu * X + p.lam * eye(trace(X), 2))
    return -ddot(S, grad(w))


@skfem.LinearForm
def substrate_inertia(w, p):
    """``-rho int [(v . grad) v + v div v] . w`` at the old step."""
    vo = p.vold
    return -p.rho * dot(mul(grad(vo), vo) + vo * trace(grad(vo)), w)


class SubstrateReference:
    """The substrate step (Eq 7.2-7.3) assembled with scikit-fem forms every step.

    mesh : a GridMesh (um).  Holds the one-point (centroid) vector P1 basis, the P1
    gradients and areas, and the interior edges for the upwind transport.
    """

    def __init__(self, mesh) -> None:
        m = mesh.skfem
        self.p, self.t = np.asarray(mesh.p, float), np.asarray(mesh.t)
        centroid = (np.array([[1.0 / 3.0], [1.0 / 3.0]]), np.array([0.5]))  # one-point rule
        self.basis = skfem.Basis(m, skfem.ElementVector(skfem.ElementTriP1()),
                                 quadrature=centroid)
        x = self.p[:, self.t]
        d1, d2 = x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]
        det = d1[0] * d2[1] - d1[1] * d2[0]
        g1 = np.stack([d2[1], -d2[0]], axis=-1) / det[:, None]
        g2 = np.stack([-d1[1], d1[0]], axis=-1) / det[:, None]
        self.G = np.stack([-g1 - g2, g1, g2], axis=1)      # (ne, 3, 2) grad phi, 1/um
        self.area = 0.5 * det
        f2t, facets = np.asarray(m.f2t), np.asarray(m.facets)
        inner = f2t[1] >= 0
        self.cf = facets[:, inner]                          # (2, nfi) interior edges
        self.e1, self.e2 = f2t[0, inner], f2t[1, inner]
        pa, pb = self.p[:, self.cf[0]], self.p[:, self.cf[1]]
        n = np.vstack([(pb - pa)[1], -(pb - pa)[0]])       # normal scaled by |edge|
        cent1 = self.p[:, self.t[:, self.e1]].mean(axis=1)
        self.cn = n * np.sign(np.sum(n * (0.5 * (pa + pb) - cent1), axis=0))  # e1 -> e2

    def convect(self, eps: np.ndarray, v: np.ndarray, dt: float) -> tuple[np.ndarray, int]:
        """(eps - dt (v . grad) eps, sub-steps): first-order upwind across interior edges,
        ``rate_e = sum_{f in} |q_f| (eps_e - eps_upwind) / |e|`` with the flux
        ``q_f = |f| n_f . (v_a + v_b)/2``; sub-cycled to a Courant number <= 0.9."""
        e1, e2 = self.e1, self.e2
        q = np.einsum("fi,if->f", 0.5 * (v[self.cf[0]] + v[self.cf[1]]), self.cn)
        inflow = np.zeros(eps.shape[0])
        np.add.at(inflow, e2, np.maximum(q, 0.0))
        np.add.at(inflow, e1, np.maximum(-q, 0.0))
        nsub = max(1, math.ceil(float(np.max(inflow / self.area)) * dt / 0.9))
        h = dt / nsub
        for _ in range(nsub):  # convection sub-steps
            rate = np.zeros_like(eps)
            np.add.at(rate, e2, np.maximum(q, 0.0)[:, None, None] * (eps[e2] - eps[e1]))
            np.add.at(rate, e1, np.maximum(-q, 0.0)[:, None, None] * (eps[e1] - eps[e2]))
            eps = eps - h * rate / self.area[:, None, None]
        return eps, nsub

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """Element gradients L = sum_a v_a (x) grad phi_a, (ne, 2, 2), of nodal x (flat)."""
        v = x.reshape(-1, 2)
        L = np.zeros((self.t.shape[1], 2, 2))
        for a in range(3):  # the 3 local vertices
            L += v[self.t[a]][:, :, None] * self.G[:, a, None, :]
        return L

    def step(self, eps, v, L_old, load, *, dt, alpha, lam, mu, mu_1, mu_2, rho, implicit,
             convection, mass, free) -> dict:
        """One step from eps^n (ne, 2, 2), v^n (nv, 2), L^n (ne, 2, 2) under the nodal load
        (nv, 2); mass: the P1 vector mass matrix (used when rho > 0); free: the free DOFs.

        Returns ``{x (2 nv,) v^{n+1}, eps, L (ne, 2, 2), substeps, residual}``.
        """
        substeps = 1
        if convection:
            eps, substeps = self.convect(eps, v, dt)
        c = 1.0 / (1.0 + alpha * dt)
        prm = dict(lam=lam, mu=mu, mu1=mu_1, mu2=mu_2, k=c * dt, c=c, implicit=implicit)
        epsq = np.transpose(eps, (1, 2, 0))[..., None]     # (2, 2, ne, 1 quadrature point)
        K = substrate_operator.assemble(self.basis, eps=epsq, **prm).tocsr()
        Lold = np.transpose(L_old, (1, 2, 0))[..., None]
        b = load.reshape(-1) + substrate_known.assemble(self.basis, eps=epsq, Lold=Lold, **prm)
        if rho > 0:
            K = K + (rho / dt) * mass
            b = b + (rho / dt) * (mass @ v.reshape(-1))
            b = b + substrate_inertia.assemble(self.basis, vold=v.reshape(-1), rho=rho)
        Kff = K[free][:, free].tocsc()
        x = np.zeros(b.size)
        x[free] = spla.spsolve(Kff, b[free])
        nb = np.linalg.norm(b[free])
        residual = float(np.linalg.norm(b[free] - Kff @ x[free]) / nb) if nb > 0 else 0.0
        L = self.gradient(x)
        eps = strain_update(eps, L, dt, alpha, None if implicit else L_old)
        return {"x": x, "eps": eps, "L": L, "substeps": substeps, "residual": residual}
