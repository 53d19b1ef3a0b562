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

A process that has to compile a loop (none cached, or the cache is stale) says so once, on
stderr (:data:`COMPILING`), when numba starts the first compilation: numba reports that
only for a loop it does not find in its cache, so a run with a warm cache says nothing.
"""

from __future__ import annotations

import sys

from numba import njit
from numba.core import event

#: The line a process prints on stderr when it starts compiling the loops, once.
COMPILING = ("conicity: compiling the pipeline's loops with numba, once after an install or "
             "an update (about 20 to 40 s; later runs load them from numba's cache) ...")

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


#: The loops announced: those of the pipeline's modules (not numba's own or other packages').
_PACKAGE = __name__.split(".")[0] + "."


class _FirstCompilation(event.Listener):
    """Prints :data:`COMPILING` when numba starts compiling one of the pipeline's loops for
    the first time in this process (numba's ``"numba:compile"`` event comes only where the
    cache has no loop to load)."""

    def __init__(self):
        self.said = False

    def on_start(self, ev):
        if self.said:
            return
        function = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        if getattr(function, "__module__", "").startswith(_PACKAGE):
            self.said = True
            print(COMPILING, file=sys.stderr, flush=True)

    def on_end(self, ev):
        pass


event.register("numba:compile", _FirstCompilation())
