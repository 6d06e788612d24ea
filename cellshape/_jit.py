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


_KERNELS: list = []


def kernel(fn):
    """Compile ``fn`` with numba (nopython, on-disk cache, no GIL)."""
    compiled = njit(cache=True, nogil=True)(fn)
    _KERNELS.append(compiled)
    return compiled


def _index(k) -> str | None:
    """The path of kernel k's index file in numba's on-disk cache (None if unknown)."""
    try:
        return k._cache._cache_file._index_path
    except AttributeError:            # a numba without these internals
        return None


def _stale(index: str | None, k) -> bool:
    """No cached machine code for k, or older than its module's source (numba recompiles)."""
    import inspect
    import os

    if index is None:
        return False
    try:
        return os.path.getmtime(index) < os.path.getmtime(inspect.getsourcefile(k.py_func))
    except (OSError, TypeError):
        return True


def will_compile() -> bool:
    """Whether the warm-up will compile: a kernel it compiles (those with signatures after
    the last warm-up, or all of them before the first) has no up-to-date cache entry."""
    used = [k for k in _KERNELS if k.signatures]
    if not used:                      # nothing compiled or loaded yet in this process
        used = _KERNELS
    stale = [k for k in used if _stale(_index(k), k)]
    # kernels a warm-up never calls (e.g. rare geometry cases) have no cache entry for good
    return len(stale) > len(used) // 2
