"""Smoothing and resampling of measured profile points before the contact search.

The contact search follows the slopes of both profiles, and the equivalent conicity at small
amplitudes follows their curvature over a few millimetres, so UIC 519 [1]_ (section 4,
Appendix G) validates the smoothing together with the gauge and the calculation
(:mod:`pipeline.validation.measurement_errors`). The smoothing must remove a gauge's random
scatter without bending a profile that has none: exact design exports and the already
smoothed exports of MiniProf software pass (nearly) unchanged. What was tried and measured,
and the figures: ``docs/smoothing.md``.

How much to smooth
------------------
The smoothing is told the bound ``error_mm`` of the device's error (uniform in
+/-error_mm, standard deviation ``error_mm / sqrt(3)``; a digitising grid of resolution g
is ``g / 2``), by default the file's own (:func:`.device.device_error`): the one its header
states (an error, or an instrument serial: a profile gauge), else the one its points show
(a design export its rounding, a gauge its scatter).
It works with the smaller of that and :data:`.noise.SCATTER_FACTOR` times the scatter the
points themselves show (:func:`.noise.point_scatter`): a gauge's stated accuracy bounds its
systematic errors too, which no smoothing removes, and an export that is smooth already has
nothing to remove. Points told only their digitising (below :data:`.noise.SIGMA_FLOOR_MM`)
pass unchanged.

Method ``adaptive`` (default)
-----------------------------
Profiles are piecewise smooth: arcs and lines meeting at curvature jumps and a few kinks.

1. The points are a curve (y(i), z(i)) over the point index, in measuring order (the arc
   length for a gauge sampling at constant spacing s, the median chord over ten points,
   :func:`.curve.point_spacing`), so vertical flange backs and rail sides need no special
   case and an error in y only matters where the profile is steep.
2. Junctions (:func:`.breaks.find_breaks`): likelihood-ratio tests of one local quadratic
   against a quadratic plus a kink and a curvature jump, on the offsets normal to the curve,
   at every gap and half-windows :data:`.breaks.BREAK_SCALES_MM`, chi-square (2 degrees of
   freedom) against :data:`.breaks.BREAK_THRESHOLD`; the strongest of each stretch is placed
   by maximum likelihood and the stretches either side are searched again.
3. Between junctions a Whittaker smoother [2]_ with a third-difference penalty
   (:func:`.whittaker.whittaker`; it keeps local quadratics: arcs and lines are not
   flattened). Its equivalent window
   ``H = 12 mm (sigma / sigma_0)^(2/3) (s / 0.1 mm)^(1/3)`` keeps the slope noise on a
   straight tread near 1e-4 for any error and spacing (sigma_0: +/-0.025 mm uniform), cut
   where the bias on an arc of radius R, ``0.008 H^4 / R^3``, would exceed a quarter of the
   smoother's noise (R from a pilot fit of the piece).
4. At curvature jumps between large radii (both above :data:`.adaptive.JOIN_RADIUS_MM`) the
   pieces are joined again, continuous with a continuous tangent; at kinks and next to tight
   arcs they stay apart. Off a digitising grid each joined junction is then placed again
   where the joined fit of the whole curve fits the points best
   (:func:`.joins._refine_joined`).
5. A digitising grid (the values of a coordinate on a lattice of resolution g,
   :func:`.grid.detect_grid`) with g / 2 at least :data:`.grid.GRID_SHARE` of the error:
   each point is the interval ``q +/- g/2`` it was snapped from
   (:func:`.grid.fit_within_grid`), so a flat stretch on one grid level takes its height
   from the arc it joins; a piece's curvature counts for the joins only where it shows on
   the grid (:func:`.grid._resolved_on_grid`).
6. Method ``arcs`` only (:func:`.adaptive.smooth_arcs`): off a digitising grid, where the
   points scatter as a gauge's do (at least :data:`.arcs.ARC_SIGMA_MIN_MM`), each chain of
   joined flat pieces is fitted as what rails and wheels are made of, tangent circular arcs
   and lines with every curvature and junction free (:func:`.arcs.fit_arc_chains`), and
   that fit replaces the chain where its residuals are what the noise gives. The Whittaker
   smoother lets the curvature wander inside a piece and places a junction from a local
   window; the arc spline leaves less of the scatter in the slope, close to the bound the
   information in the points sets (``docs/smoothing.md``). On a grid the snapping errors of
   neighbouring points are not independent (a staircase), which least squares and its
   residual test assume. It costs about five times the rest of the smoothing of a noisy
   profile (24 -> 124 ms CPU a sample wheel), for 3 more passing runs of 180 per Appendix G
   cell at 0.25 mm and the same tan γe from ŷ = 2 mm on noisy worn wheels, so it is not the
   default.
7. Each point's normal distance from the smoothed curve is returned in the details
   (:func:`.noise.normal_residual`); points further than the device error allows
   (``error_mm (|n_y| + |n_z|)``) plus :data:`.noise.OUTLIER_SIGMAS` standard errors of the
   curve are reported as outliers.

The smoothed curve is interpolated along its arc (:func:`.prepare._densify`) and resampled
as z(y) at :data:`.prepare.RESAMPLE_STEP_MM`; so are unsmoothed points. Method ``spline``
(:mod:`.spline`): a fixed-window parametric smoothing spline, kept for comparison. Method
``none``: the points only ordered, interpolated and resampled. Methods are plain functions
in :data:`.prepare.SMOOTHERS`.

Modules, in the order data flows
--------------------------------
- :mod:`.curve`: chord length along the points, and their spacing;
- :mod:`.device`: the device error told and where it came from (header, estimated, config);
- :mod:`.noise`: the scatter the points show, the written resolution, normal residuals;
- :mod:`.whittaker`: the third-difference Whittaker smoother, its cuts and joins;
- :mod:`.breaks`: junctions (kinks, curvature jumps) found and placed;
- :mod:`.grid`: a digitising grid detected, and the fit of snapped points as intervals;
- :mod:`.arcs`: arc splines (tangent arcs and lines) and their fit to chains of pieces;
- :mod:`.joins`: joined junctions placed again by the joined fit;
- :mod:`.adaptive`: methods ``adaptive`` and ``arcs``, the chain of steps 1-7;
- :mod:`.spline`: method ``spline``;
- :mod:`.prepare`: the methods by name, and the smoothed curve resampled as z(y).

References
----------
.. [1] UIC leaflet 519, 1st ed., December 2004, section 4 and Appendix G.
.. [2] E. T. Whittaker, "On a new method of graduation", Proc. Edinburgh Math. Soc. 41
   (1923); P. H. C. Eilers, "A perfect smoother", Anal. Chem. 75 (2003) 3631-3636.
"""

from .adaptive import smooth_adaptive, smooth_arcs
from .arcs import arc_spline
from .curve import curve_parameter, point_spacing
from .grid import detect_grid
from .device import (ERROR_SOURCES, DeviceError, configured, device_error, device_error_mm,
                     estimated_error_mm)
from .noise import DEFAULT_ERROR_MM, point_scatter, written_resolution_mm
from .prepare import (DEFAULT_METHOD, RESAMPLE_STEP_MM, SMOOTHERS, prepare_material,
                      prepare_points, smooth_none)
from .spline import smooth_spline

__all__ = ["DEFAULT_ERROR_MM", "DEFAULT_METHOD", "ERROR_SOURCES", "RESAMPLE_STEP_MM", "SMOOTHERS",
           "DeviceError", "arc_spline", "configured", "curve_parameter", "detect_grid",
           "device_error", "device_error_mm", "estimated_error_mm", "point_scatter",
           "point_spacing", "prepare_material", "prepare_points", "smooth_adaptive",
           "smooth_arcs", "smooth_none", "smooth_spline", "written_resolution_mm"]
