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
every kernel); loading the kernels of a step once a process is :mod:`cellshape.runs.warmup`.
"""
from __future__ import annotations

from numba import njit


_KERNELS: list = []


def kernel(fn=None, *, inline: bool = False):
    """Compile ``fn`` with numba (nopython, on-disk cache, no GIL).

    ``@kernel(inline=True)`` for a small helper that other kernels call in their loops
    (a min, a section's half width, an edge's corner cut): numba then inlines its IR into
    every caller.  A call to a separately compiled function is not inlined by LLVM, and
    the caller passes its arrays to it as reference-counted structs on every call:
    40 corner-cut tests of an edge loop took 2.9 us against 0.8 us with the helper's
    ``_minimum`` inlined (timeit); in a SNB10 sample hold_edges went from
    13.6 to 10 us a step and constrain_step from 8.7 to 6.2 us.  Same arithmetic either
    way (no fastmath).  The price: the first compilation of the kernels (the warm-up on
    a new installation) took ~30 s instead of ~22 s.  Helpers called once per kernel
    call (a sum, a centre) gain nothing and stay separate.
    An inlined helper has no machine code of its own to cache (it is compiled into its
    callers, and on its own when Python calls it), so it is not one of `_KERNELS`.
    """
    def compile_(f):
        compiled = njit(cache=True, nogil=True, inline="always" if inline else "never")(f)
        if not inline:
            _KERNELS.append(compiled)
        return compiled

    return compile_ if fn is None else compile_(fn)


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
