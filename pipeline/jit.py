"""numba's compiler, with its cache where one can be kept, and the one set of options of
every compiled loop.

The compiled loops (:mod:`pipeline.engine.kernels.contact`,
:mod:`pipeline.engine.kernels.conicity`) are compiled on their first call and cached beside
the sources, so later processes load them in about a second instead of compiling them again
(about 45 s for all of them). Where no cache folder can be written (a read-only
installation without a writable home; ``NUMBA_CACHE_DIR`` names one), numba refuses a
cached function when it is defined: such a loop is compiled without the cache instead, in
each process on its first call.

Every loop is compiled with :data:`OPTIONS`: numpy's error model (a division by zero gives
inf or NaN, as numpy's silenced array code did; no zero test before each division) and
without the GIL. A loop may add only ``inline`` (numba inlines it into its callers) and
``fastmath`` (flags a loop's result does not depend on), through :func:`kernel`'s arguments.
numba's cache does not notice a change of these options (it keys a cached loop by its
bytecode and its file's time stamp): after one, delete the cached loops (``*.nbi``,
``*.nbc`` in ``pipeline/engine/kernels/__pycache__``) or touch the kernel files.
"""

from __future__ import annotations

from numba import njit

#: The options of every compiled loop (with ``cache=True`` where a cache can be kept).
OPTIONS = {"error_model": "numpy", "nogil": True}


def kernel(*, inline="never", fastmath=False):
    """``numba.njit(cache=True, **OPTIONS)``, or the same without the cache where numba has
    no folder to keep it in.

    Parameters
    ----------
    inline : {"never", "always"}
        ``"always"``: numba inlines the loop into each caller (no dispatcher of its own is
        compiled).
    fastmath : bool or set of str
        LLVM's fast-math flags for this loop alone.
    """
    options = dict(OPTIONS, inline=inline, fastmath=fastmath)

    def decorate(function):
        try:
            return njit(cache=True, **options)(function)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            return njit(**options)(function)

    return decorate
