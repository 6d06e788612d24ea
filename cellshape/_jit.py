"""The decorator of cellshape's compiled kernels (numba).

A step of the SNB10 scenario is ~40 small array operations on the cell's nodes and ~60 on
the mesh's 7040 elements; as numpy calls each costs a few microseconds of dispatch and a
pass over memory, and together they cost more than the two triangular solves that are the
step's irreducible work (``cellshape bench``).  The kernels that replace them are plain
loops compiled by numba: one pass, no temporaries.

``kernel`` compiles in nopython mode, caches the machine code on disk (``__pycache__``
beside the module, or numba's user cache directory when that is not writable), so a
process pays the compilation once per installation, and releases the GIL.  Kernels are
private (``_`` names) and called by the public functions of their module, which check
and convert the arguments.  This module imports nothing of the package (it is below
every kernel); loading the kernels of a step once a process is :mod:`cellshape.warmup`.
"""
from __future__ import annotations

from numba import njit


def kernel(fn):
    """Compile ``fn`` with numba (nopython, on-disk cache, no GIL)."""
    return njit(cache=True, nogil=True)(fn)
