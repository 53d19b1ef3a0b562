"""Loops compiled by numba for the engine's hot paths.

:mod:`~pipeline.engine.kernels.contact` holds the contact search without and with roll and
the flange-contact search, :mod:`~pipeline.engine.kernels.conicity` the turning points,
quadrature, harmonic linearisation and regression nodes of the equivalent conicity. Each
kernel and every helper it calls live in one file: numba's cache is checked against the
source file of the cached function only. :mod:`pipeline.jit` holds the one
set of options they are all compiled with, and their cache.
"""
