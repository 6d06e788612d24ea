"""The stored factorisations of the two constant operators: SuperLU's LU, CHOLMOD's Cholesky, our 2x2-block L D L^T.

Run: ``python benchmarks/factorisations.py [--h 2 1 0.5]`` from the repository root.

For the shipped SNB10 scenario (``scenarios/microtube_snb10.yaml``) at each ``mesh.h``
(um), the two operators a step solves with - the signal's ``M/dt + D K + D kappa R``
(Eq 7.1) and the lagged substrate's K0 (Eq 7.2-7.3) - are factorised three ways:
as before issue 19 (``scipy.sparse.linalg.splu``: the signal with MMD on A^T + A, the
substrate in the vertex-block minimum-degree order of
``substrate.assembly._fill_reducing_order``); as from 2026-12-20 to 2026-12-23 (CHOLMOD's
simplicial Cholesky in its METIS order, through ``cholespy``: ``pip install cholespy``,
skipped if absent); and as now (:class:`cellshape.fields.cholesky.BlockLDL`: SuperLU's
symmetric-mode L and D, solved in 2x2 blocks).  Printed per operator: unknowns, the
values of L, the factorisation time (s) and the median time of one solve (ms) back to
back, and the relative difference of the solutions.  Times are of this machine at this
moment: compare the columns of one run, not runs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from cellshape.fields.cholesky import BlockLDL  # noqa: E402
from cellshape.scenario.schema import load  # noqa: E402
from cellshape.simulation.loop import Simulation  # noqa: E402

SCENARIO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenarios",
                        "microtube_snb10.yaml")


def median_ms(solve, b, repeats: int) -> float:
    for _ in range(5):
        solve(b)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        solve(b)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", type=float, nargs="+", default=[2.0, 1.0, 0.5],
                    help="mesh.h values (um)")
    ap.add_argument("--repeats", type=int, default=100)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    for h in args.h:
        sim = Simulation(load(SCENARIO, [f"mesh.h={h}"]), seed=1)
        print(f"mesh.h = {h} um: {sim.mesh.n_vertices} vertices")
        for name, A, spec in (("signal", sim.signal.solver.A, "MMD_AT_PLUS_A"),
                              ("substrate", sim.substrate.solver.ops.K0, "NATURAL")):
            A = A.tocsc()
            b = rng.standard_normal(A.shape[0])
            t0 = time.perf_counter()
            lu = spla.splu(A, permc_spec=spec)
            t_lu = time.perf_counter() - t0
            t0 = time.perf_counter()
            ldl = BlockLDL(A, ordered=(name == "substrate"))
            t_ldl = time.perf_counter() - t0
            x = ldl.solve(b)
            line = (f"  {name:9s} n {A.shape[0]:6d}, values of L {4 * ldl._idx.size + 3 * A.shape[0] // 2:8d}: "
                    f"LU {median_ms(lu.solve, b, args.repeats):7.3f} ms ({t_lu:.2f} s)")
            cholmod = _cholmod(A)
            if cholmod is not None:
                solve, t_ch = cholmod
                line += (f", CHOLMOD {median_ms(solve, b, args.repeats):7.3f} ms ({t_ch:.2f} s, "
                         f"differs by {np.abs(solve(b) - x).max() / np.abs(x).max():.1e})")
            line += (f", 2x2 blocks {median_ms(ldl.solve, b, args.repeats):7.3f} ms ({t_ldl:.2f} s); "
                     f"|x_LU - x| / |x| = {np.abs(lu.solve(b) - x).max() / np.abs(x).max():.1e}")
            print(line)


def _cholmod(A):
    """(solve, factorisation time) of CHOLMOD's simplicial Cholesky of A, or None without cholespy."""
    try:
        import cholespy
    except ImportError:
        return None
    import scipy.sparse as sp

    t0 = time.perf_counter()
    lower = sp.tril(0.5 * (A + A.T), format="csr")
    lower.sort_indices()
    f = cholespy.CholeskySolverD(A.shape[0], lower.indptr.astype(np.int32),
                                 lower.indices.astype(np.int32), lower.data, cholespy.MatrixType.CSR)
    t = time.perf_counter() - t0

    def solve(b):
        x = np.empty_like(b)
        f.solve(np.ascontiguousarray(b), x)
        return x
    return solve, t

if __name__ == "__main__":
    main()
