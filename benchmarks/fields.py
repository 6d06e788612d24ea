"""Per-step cost of the field solvers (substrate, and the signal if present).

Run: ``python benchmarks/fields.py [--steps N] [--P P]`` from the repository root.

Two meshes: the migration domain ``uniform_grid(120, 120, 2.0)`` and the microtube
domain ``graded_grid(400, 400, 1.5, 40, x_band=(130, 260), y_band=(185, 215))``.  On each,
circular cells (R 5 um on the first, one R 9 um cell on the channel axis on the second;
40 nodes) pull with traction P (kg/min^2, Eq 7.4) and move along x (10 um/min in the
channel, 3 um/min on the migration domain so they stay inside it), so the point forces
cross elements every step, the hardest case for the iterative solver.  Printed:
mesh sizes; the set-up time; the fast path's per-step time at several tolerances (mean
GMRES iterations per step and refactorisations) and with the lagged scheme (one
triangular solve per step); the reference path (skfem assembly +
spsolve); the "floor", one triangular solve with the stored factorisation; the cost of
one full operator assembly and factorisation; and the signal's step (Eq 7.1).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

# Small BLAS calls (dot products, SuperLU's triangular solves) slow down by 2-100x when
# multithreaded OpenBLAS competes for this machine's 2 cores; time the single-threaded
# case unless the caller chose otherwise (must be set before numpy is imported).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))

from cellshape.fields.coupling import locate, point_load  # noqa: E402
from cellshape.fields.mesh import graded_grid, uniform_grid  # noqa: E402
from cellshape.fields.substrate import Substrate, SubstrateParams  # noqa: E402
from oracle_fields import ReferenceSignalSolver, ReferenceSubstrateSolver  # noqa: E402


def ring_forces(centres, R, P, N=40):
    """Midpoints and traction point forces P n dGamma of circular cells (Eq 7.4)."""
    th = 2.0 * np.pi * np.arange(N) / N
    pts, frc = [], []
    for c in np.atleast_2d(centres):
        x = c + R * np.stack([np.cos(th), np.sin(th)], axis=1)
        d = np.roll(x, -1, axis=0) - x
        length = np.linalg.norm(d, axis=1)
        inward = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]
        pts.append(x + 0.5 * d)
        frc.append(P * inward * length[:, None])
    return np.vstack(pts), np.vstack(frc)


def loads(mesh, centres, R, P, speed, dt, steps):
    """Nodal loads of cells moving along +x at ``speed`` um/min, one per step."""
    out = []
    for k in range(steps):
        pts, frc = ring_forces(np.asarray(centres) + [speed * dt * k, 0.0], R, P)
        out.append(point_load(mesh, locate(mesh, pts), frc))
    return out


def best(f, repeat=20):
    f()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def run_substrate(mesh, load_list, dt, **kw):
    t = time.perf_counter()
    sub = Substrate(mesh, SubstrateParams(), dt, **kw)
    setup = time.perf_counter() - t
    times, its = [], []
    for F in load_list:
        t = time.perf_counter()
        sub.step(F)
        times.append(time.perf_counter() - t)
        its.append(sub.stats.iterations)
    return sub, setup, np.array(times) * 1e3, np.array(its)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150, help="fast-path steps per case")
    ap.add_argument("--ref-steps", type=int, default=5, help="reference-path steps per case")
    ap.add_argument("--P", type=float, default=10.0, help="traction (kg/min^2)")
    args = ap.parse_args(argv)
    dt = 0.1
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, load average "
          f"{os.getloadavg()[0]:.2f} (timings are medians over the steps)")
    cases = [
        ("uniform_grid(120, 120, 2.0)", uniform_grid(120, 120, 2.0),
         [(30, 40), (30, 80), (60, 60), (40, 60)], 5.0, 3.0),
        ("graded_grid(400, 400, 1.5, 40, x_band=(130, 260), y_band=(185, 215))",
         graded_grid(400, 400, 1.5, 40, x_band=(130, 260), y_band=(185, 215)), [(150, 200)], 9.0, 10.0),
    ]
    try:
        from cellshape.fields.signal import Signal
    except ImportError:  # pragma: no cover - the signal module is optional here
        Signal = None

    for name, mesh, centres, R, speed in cases:
        nv = mesh.n_vertices
        print(f"\n== {name}")
        print(f"   vertices {nv}, elements {mesh.n_elements}, vector DOFs {2 * nv}, "
              f"free DOFs {2 * (nv - mesh.boundary_vertices.size)}; {len(centres)} cell(s) "
              f"of R {R} um, P {args.P} kg/min^2, moving at {speed} um/min, dt {dt} min")
        load_list = loads(mesh, centres, R, args.P, speed, dt, args.steps)
        for rtol, scheme in ((1e-10, "implicit"), (1e-8, "implicit"), (1e-6, "implicit"),
                             (1e-4, "implicit"), (0.0, "lagged")):
            sub, setup, ms, its = run_substrate(mesh, load_list, dt, rtol=rtol or 1e-10,
                                                scheme=scheme)
            label = f"rtol {rtol:.0e}" if scheme == "implicit" else "lagged    "
            print(f"   substrate fast {label}: median {np.median(ms):6.2f} ms, mean "
                  f"{ms.mean():6.2f} ms/step, GMRES iterations/step {its.mean():4.2f}, "
                  f"refactorisations {sub.stats.refactorisations}, set-up {setup * 1e3:.0f} ms, "
                  f"max |eps| {np.abs(sub.eps).max():.2g}")
            if rtol == 1e-10 and scheme == "implicit":
                reference_sub = sub
        sub = reference_sub
        x = sub.solver.solve_floor()
        ref, setup, ms, _ = run_substrate(mesh, load_list[: args.ref_steps], dt,
                                          solver=ReferenceSubstrateSolver)
        print(f"   substrate reference (skfem assembly + spsolve): median {np.median(ms):7.1f} ms/step")
        print(f"   floor (one triangular solve, stored LU): {best(sub.solver.solve_floor):6.3f} ms; "
              f"operator apply {best(lambda: sub.solver.apply(x, sub._e)):6.3f} ms; "
              f"assembly {best(sub.operator, 5):5.1f} ms; factorisation "
              f"{best(lambda: sub.solver._factorise(sub._e), 3):5.1f} ms")
        if Signal is not None:
            src = np.array([[float(mesh.xs.mean()), float(mesh.ys.mean())]])
            sig = Signal(mesh, 200.0, 100.0, dt)
            v = sub.v
            fast = best(lambda: sig.step(src, [2.5], velocity=v))
            sig_ref = Signal(mesh, 200.0, 100.0, dt, solver=ReferenceSignalSolver)
            slow = best(lambda: sig_ref.step(src, [2.5], velocity=v), 3)
            print(f"   signal fast {fast:6.2f} ms/step, reference {slow:7.1f} ms/step")


if __name__ == "__main__":
    main()
