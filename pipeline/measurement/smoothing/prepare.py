"""The smoothing methods by name, and measured points made ready for the contact search.

:data:`SMOOTHERS` maps each method to its function; :func:`prepare_material` smooths the
points, interpolates the curve along its arc (:func:`_densify`) and resamples it as z(y) at
:data:`RESAMPLE_STEP_MM` over its material envelope.
"""

from __future__ import annotations

import numpy as np

from ...profiles.base import not_a_knot_spline
from ...profiles.envelope import interp_envelope, material_envelope
from .adaptive import smooth_adaptive, smooth_arcs
from .curve import curve_parameter
from .noise import DEFAULT_ERROR_MM
from .spline import smooth_spline
from ...stages import timed

#: Spacing of the resampled profile, mm.
RESAMPLE_STEP_MM = 0.05
#: Default smoothing method.
DEFAULT_METHOD = "adaptive"
#: Points per mm along the smoothed curve before it is resampled as z(y).
DENSIFY_PER_MM = 100


def smooth_none(y_mm, z_mm, error_mm=DEFAULT_ERROR_MM):
    """No smoothing: the points as measured."""
    return y_mm, z_mm


SMOOTHERS = {"adaptive": smooth_adaptive, "arcs": smooth_arcs, "spline": smooth_spline,
             "none": smooth_none}


def prepare_points(y_mm, z_mm, method=DEFAULT_METHOD, error_mm=DEFAULT_ERROR_MM,
                   step_mm=RESAMPLE_STEP_MM, kind="rail"):
    """Smooth measured points and resample them as z(y) on a uniform grid.

    Parameters
    ----------
    y_mm, z_mm : array_like
        Points in the pipeline's right-hand frame, in measuring order (either direction).
    method : str
        A key of :data:`SMOOTHERS`.
    error_mm : float
        Random error of the gauge, mm; sets the smoothing strength.
    step_mm : float
        Spacing of the output grid, mm.
    kind : {"rail", "wheel"}
        Which side the other profile meets the material from (see below).

    Returns
    -------
    y_grid, z_grid : ndarray
        Uniform y, increasing, interpolated along the smoothed curve (see :func:`_densify`).
        Where the curve turns back in y (a lip over a rail's gauge face, a notch, a
        vertical flange back) the grid follows its top-of-material envelope
        (:func:`pipeline.profiles.envelope.material_envelope`): for a rail the first
        material met from above, for a wheel from below.
    """
    grid, z, _ = prepare_material(y_mm, z_mm, method, error_mm, step_mm, kind)
    return grid, z


@timed("smooth")
def prepare_material(y_mm, z_mm, method=DEFAULT_METHOD, error_mm=DEFAULT_ERROR_MM,
                     step_mm=RESAMPLE_STEP_MM, kind="rail", name="profile"):
    """:func:`prepare_points`, and the material behind the grid: ``(y_grid, z_grid,
    envelope)``, ``envelope`` a :class:`pipeline.profiles.envelope.Envelope` of the smoothed
    curve (its loop-free polyline in measuring order and the warnings for loops cut out)."""
    if method not in SMOOTHERS:
        raise ValueError(f"smoothing must be one of {sorted(SMOOTHERS)}, not {method!r}")
    y = np.asarray(y_mm, dtype=float)
    z = np.asarray(z_mm, dtype=float)
    if y[-1] < y[0]:
        y, z = y[::-1], z[::-1]
    y, z = SMOOTHERS[method](y, z, error_mm)
    y, z = _densify(y, z)  # also unsmoothed: a polygon's corners make the contact hop
    # A curve that never turns back in y is its own envelope (every point kept).
    envelope = material_envelope(y, z, kind, name)
    y, z = envelope.y_mm, envelope.z_mm
    k = np.arange(int(np.ceil(y[0] / step_mm - 1e-9)), int(np.floor(y[-1] / step_mm + 1e-9)) + 1)
    grid = step_mm * k
    return grid, interp_envelope(grid, y, z), envelope


def _densify(y, z, per_mm=DENSIFY_PER_MM):
    """The smoothed curve, interpolated as a parametric cubic spline over its chord length,
    at ``per_mm`` points per mm: a z(y) spline would swing by millimetres where the curve
    is nearly vertical (flange back, rail sides), linear interpolation between these
    points is exact to 1e-6 mm on an R13 arc."""
    t = curve_parameter(y, z)
    apart = t[1:] - t[:-1] > 1e-9
    if not apart.all():
        keep = np.concatenate(([True], apart))
        t, y, z = t[keep], y[keep], z[keep]
    if t.size < 4:
        return y, z
    curve = not_a_knot_spline(t, np.column_stack((y, z)))
    fine = np.linspace(0.0, t[-1], int(np.ceil(t[-1] * per_mm)) + 1)
    return curve(fine).T
