"""An O(N) iterative solve against the stored factorisation, on the refined SNB10 mesh.

Run: ``python benchmarks/iterative.py [--fine 0.5] [--coarse 2]`` from the repository root.

Issue 19 asks for a step whose cost grows like the mesh (h = 0.5 um against h = 2:
7.63x the vertices).  A direct solve cannot: its factor's values grow like N log N
(11.4x for the signal, 12.8x for the substrate between h = 2 and 0.5) and leave the
cache.  This script measures the best-placed O(N) alternative we could build from the
tensor grid: conjugate gradients preconditioned by a symmetric two-grid cycle,

    x-line block Jacobi, y-line block Jacobi (damped by omega), exact coarse correction
    on the h = `--coarse` grid (Galerkin: P^T A P with P the tensor-product linear
    interpolation), y-lines, x-lines,

where a line block holds every unknown of one grid row (x-lines) or column (y-lines),
so the strongly coupled directions of the graded grid's long thin cells are solved
exactly.  Printed per operator: CG iterations to a relative residual of 1e-10 from
zero (a random right-hand side), one operator application (ms), one preconditioner
application (ms, SuperLU-factorised line blocks) and the stored factor's solve (ms,
:class:`cellshape.fields.cholesky.BlockLDL`).  An iteration costs at least five operator
applications (four in the smoothers and the coarse residual, one in CG) plus the coarse
solve, whatever the implementation of the line solves.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from cellshape.fields.cholesky import BlockLDL  # noqa: E402
from cellshape.scenario.schema import load  # noqa: E402
from cellshape.simulation.loop import Simulation  # noqa: E402

SCENARIO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenarios",
                        "microtube_snb10.yaml")


def median_ms(f, repeats: int = 20) -> float:
    f()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def interpolation(fine: np.ndarray, coarse: np.ndarray) -> sp.csr_matrix:
    """Linear interpolation from grid lines `coarse` to `fine` (same interval)."""
    k = np.clip(np.searchsorted(coarse, fine) - 1, 0, coarse.size - 2)
    w = (fine - coarse[k]) / (coarse[k + 1] - coarse[k])
    rows = np.arange(fine.size)
    return sp.csr_matrix((np.concatenate([1 - w, w]), (np.concatenate([rows, rows]),
                                                        np.concatenate([k, k + 1]))),
                         shape=(fine.size, coarse.size))


def line_blocks(A: sp.csr_matrix, key: np.ndarray):
    """SuperLU factor of A restricted to the couplings within each line (equal `key`)."""
    C = A.tocoo()
    keep = key[C.row] == key[C.col]
    return spla.splu(sp.csc_matrix((C.data[keep], (C.row[keep], C.col[keep])), shape=A.shape))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fine", type=float, default=0.5, help="mesh.h of the problem (um)")
    ap.add_argument("--coarse", type=float, default=2.0, help="mesh.h of the coarse grid (um)")
    ap.add_argument("--omega", type=float, default=0.7, help="damping of the line smoothers")
    args = ap.parse_args()
    fine = Simulation(load(SCENARIO, [f"mesh.h={args.fine}"]), seed=1)
    coarse = Simulation(load(SCENARIO, [f"mesh.h={args.coarse}"]), seed=1)
    mf, mc = fine.mesh, coarse.mesh
    print(f"fine grid {mf.nx} x {mf.ny} ({mf.n_vertices} vertices), "
          f"coarse grid {mc.nx} x {mc.ny} ({mc.n_vertices} vertices)")
    P1 = sp.kron(interpolation(mf.ys, mc.ys), interpolation(mf.xs, mc.xs)).tocsr()
    for name in ("signal", "substrate"):
        if name == "signal":
            A, P, vertex = sp.csr_matrix(fine.signal.solver.A), P1, np.arange(mf.n_vertices)
            factor = fine.signal.solver.factor
        else:
            rows, cols = fine.substrate.solver.ops.free_idx, coarse.substrate.solver.ops.free_idx
            A = sp.csr_matrix(fine.substrate.solver.ops.K0)
            P = sp.kron(P1, sp.identity(2)).tocsr()[rows][:, cols]
            vertex = rows // 2
            factor = fine.substrate.solver.factor
        i, j = vertex % (mf.nx + 1), vertex // (mf.nx + 1)
        x_lines, y_lines = line_blocks(A, j), line_blocks(A, i)
        Ac = BlockLDL((P.T @ A @ P).tocsr())
        w = args.omega

        def cycle(r):
            x = w * x_lines.solve(r)
            x += w * y_lines.solve(r - A @ x)
            x += P @ Ac.solve(P.T @ (r - A @ x))
            x += w * y_lines.solve(r - A @ x)
            x += w * x_lines.solve(r - A @ x)
            return x

        b = np.random.default_rng(0).standard_normal(A.shape[0])
        iterations = []
        _, info = spla.cg(A, b, M=spla.LinearOperator(A.shape, cycle), rtol=1e-10,
                          maxiter=500, callback=lambda _: iterations.append(1))
        print(f"  {name:9s} n {A.shape[0]:6d}: two-grid CG {len(iterations)} iterations "
              f"(converged: {info == 0}); operator {median_ms(lambda: A @ b):.3f} ms, "
              f"preconditioner {median_ms(lambda: cycle(b), 5):.2f} ms, "
              f"stored factor's solve {median_ms(lambda: factor.solve(b)):.3f} ms")


if __name__ == "__main__":
    main()
