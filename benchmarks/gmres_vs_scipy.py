"""Hand-written GMRES vs scipy.sparse.linalg.gmres for the implicit substrate solve (SNB10 mesh).

Run from the repository root: python benchmarks/gmres_vs_scipy.py.  The same 40 captured
solves (the last 40 GMRES cycles of the first 120 steps of microtube_snb10 with
substrate.scheme=implicit, seed 1), timed twice.
"""
import time, numpy as np, scipy, scipy.sparse.linalg as spla
from cellshape.scenario import schema as scenario
from cellshape.simulation.loop import Simulation
s = scenario.load("scenarios/microtube_snb10.yaml", ["substrate.scheme=implicit"])
sim = Simulation(s, seed=1)
sub = sim.substrate.solver
captured = []
orig = type(sub)._gmres
def spy(self, b, x0, ec, tol):
    captured.append((b.copy(), x0.copy(), ec.copy(), tol))
    return orig(self, b, x0, ec, tol)
type(sub)._gmres = spy
for _ in range(120):
    sim.step()
type(sub)._gmres = orig
cases = captured[-40:]
print("scipy", scipy.__version__, "solves captured", len(captured), "mesh DOFs", sub.ops.nf)
n = sub.ops.nf
ec_now = [cases[0][2]]
A = spla.LinearOperator((n, n), matvec=lambda x: sub.apply(x, ec_now[0]))
M = spla.LinearOperator((n, n), matvec=lambda x: sub.factor.solve(x))
ec_now = [cases[0][2]]
for rep in range(2):
    t0 = time.perf_counter(); its = []
    for b, x0, ec, tol in cases:
        x, res, it = sub._gmres(b, x0, ec, tol); its.append(it)
    t_own = (time.perf_counter() - t0) / len(cases)
    t0 = time.perf_counter(); its2 = []; worst = 0.0
    for b, x0, ec, tol in cases:
        ec_now[0] = ec
        count = [0]
        def cb(r): count[0] += 1
        x, info = spla.gmres(A, b, x0=x0, rtol=tol / np.linalg.norm(b), atol=0.0, M=M,
                             restart=30, maxiter=1, callback=cb, callback_type="pr_norm")
        its2.append(count[0])
        worst = max(worst, np.linalg.norm(b - sub.apply(x, ec)) / np.linalg.norm(b))
    t_sp = (time.perf_counter() - t0) / len(cases)
    print(f"own: {1e3*t_own:.2f} ms/solve, {np.mean(its):.1f} it | scipy: {1e3*t_sp:.2f} ms/solve, "
          f"{np.mean(its2):.1f} it, worst true rel. residual {worst:.2e} (rtol {sub.rtol:g})")
