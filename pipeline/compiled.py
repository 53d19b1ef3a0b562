"""Compiled loops of the contact search (numba).

The contact search does, for every displacement, a small piece of work that numpy can only
express as passes over whole arrays: find the smallest gap on a grid, then refine it by a
few Newton steps. As array code it streams the whole (displacements x grid) gap array and
pays numpy's call cost on a few hundred points at a time; as compiled loops it skips the
grid blocks that cannot hold the minimum and evaluates the splines point by point.

The arithmetic is that of the array code, to the bit: the same float32 gap grid and the
same (first) minimum, PPoly's interval rule and summation order for the splines
(:class:`pipeline.profiles.base.CubicEvaluator`), the same Newton steps and clipping. The
callers' tests pin the numbers of the array code this replaced.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Grid points per block of the pruned minimum search (a power of two: the wheel's block
#: maxima come from log2(BLOCK) doublings).
BLOCK = 32


@njit(cache=True, nogil=True)
def interval(x, inverse_step, t):
    """Index i of the breakpoint interval ``x[i] <= t < x[i + 1]`` (the last one closed), as
    PPoly finds it; -1 for t outside ``[x[0], x[-1]]`` or NaN. ``inverse_step`` > 0 for
    breakpoints within a quarter step of a uniform grid: the index from one division,
    corrected against its neighbours; 0 for bisection."""
    last = x.size - 2
    if not (t >= x[0] and t <= x[last + 1]):
        return -1
    if inverse_step > 0.0:
        i = min(int((t - x[0]) * inverse_step), last)
        while i > 0 and t < x[i]:
            i -= 1
        while i < last and t >= x[i + 1]:
            i += 1
        return i
    lo, hi = 0, last  # the number of inner breakpoints x[1 .. last] at or below t
    while lo < hi:
        mid = (lo + hi) // 2
        if x[mid + 1] <= t:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def cubic(c, x, i, column, t):
    """Column ``column`` of the piecewise cubic ``c`` (shape (4, m, k), highest power first)
    at t in interval i, summed as PPoly sums it: ``c3 + c2 s + c1 s^2 + c0 s^3``."""
    s = t - x[i]
    z = 1.0
    out = 0.0
    for power in range(4):
        out = out + c[3 - power, i, column] * z
        if power < 3:
            z *= s
    return out


@njit(cache=True, nogil=True)
def _max(a, b):
    """``np.maximum(a, b)`` for a bound b that is never NaN (a NaN a stays NaN)."""
    return b if a < b else a


@njit(cache=True, nogil=True)
def _min(a, b):
    """``np.minimum(a, b)`` for a bound b that is never NaN."""
    return b if a > b else a


@njit(cache=True, nogil=True)
def _block_maxima(z, width):
    """``out[i] = max(z[i : i + width])`` for each full window (width a power of two)."""
    out = z.copy()
    n = z.size
    span = 1
    while span < width:
        for i in range(n - span):
            if out[i + span] > out[i]:
                out[i] = out[i + span]
        n -= span
        span *= 2
    return out[:n]


@njit(cache=True, nogil=True, fastmath={"nnan", "nsz", "reassoc"})
def _block_min(grid_z, z_wheel, offset, start, stop):
    """The smallest gap ``grid_z[j] - z_wheel[offset + j]`` for j in [start, stop). The gaps
    are never NaN (undefined rail points are +inf, wheel points -inf) and a minimum does not
    depend on the order or on the sign of a zero: the flags only let the loop run in SIMD."""
    low = np.float32(np.inf)
    for j in range(start, stop):
        g = grid_z[j] - z_wheel[offset + j]
        low = min(low, g)
    return low


@njit(cache=True, nogil=True)
def grid_minima(grid_z, z_wheel, n_shift, m):
    """For each shift k, the index of the first smallest ``grid_z[j] - z_wheel[(n_shift - 1
    - k) m + j]`` (float32) and that gap: ``argmin`` over the whole row, found block by
    block, a block skipped where its rail minimum less the wheel's maximum over it (a lower
    bound of its gaps, rounding being monotone) exceeds the best gap so far. The search
    starts in the block of the previous shift's minimum, which is mostly the right one."""
    n = grid_z.size
    n_blocks = (n + BLOCK - 1) // BLOCK
    full = n // BLOCK
    rail_min = np.empty(n_blocks, np.float32)
    for b in range(n_blocks):
        low = grid_z[b * BLOCK]
        for j in range(b * BLOCK + 1, min(n, (b + 1) * BLOCK)):
            if grid_z[j] < low:
                low = grid_z[j]
        rail_min[b] = low
    wheel_max = _block_maxima(z_wheel, BLOCK)
    index = np.zeros(n_shift, np.int64)
    gap = np.empty(n_shift, np.float32)
    first = 0
    for k in range(n_shift):
        offset = (n_shift - 1 - k) * m
        best = np.float32(np.inf)
        at = 0
        for visit in range(n_blocks + 1):
            if visit == 0:
                b = first
            else:
                b = visit - 1
                if b == first:
                    continue
            if b < full and rail_min[b] - wheel_max[offset + b * BLOCK] > best:
                continue
            start, stop = b * BLOCK, min(n, (b + 1) * BLOCK)
            low = _block_min(grid_z, z_wheel, offset, start, stop)
            if low < best or (low == best and start < at):
                j = start
                while grid_z[j] - z_wheel[offset + j] != low:
                    j += 1
                if low < best or j < at:
                    best = low
                    at = j
        index[k] = at
        gap[k] = best
        first = at // BLOCK
    return index, gap


@njit(cache=True, nogil=True)
def wheel_samples(c, x, step, u_first, h, count):
    """The wheel's z at ``u_first + h * arange(count)`` (column 0 of ``c``; NaN outside the
    profile), and the same as float32 with -inf there, for the gap grid."""
    fine = np.empty(count)
    low = np.empty(count, np.float32)
    for k in range(count):
        u = u_first + h * k
        i = interval(x, step, u)
        fine[k] = cubic(c, x, i, 0, u) if i >= 0 else np.nan
        low[k] = np.float32(fine[k]) if i >= 0 else -np.inf
    return fine, low


@njit(cache=True, nogil=True)
def local_contact_point(v, rail_at, wheel_c, wheel_x, wheel_step, shift, offset):
    """The contact of :func:`pipeline.flags.local_contact` on its rail grid: the first
    smallest gap ``rail_at[j, 0] - z_wheel(v[j] - shift - offset)`` (undefined gaps +inf),
    then one Newton step on the gap's slope, kept within the neighbouring grid cells.

    ``rail_at`` holds the rail's value, slope and curvature at ``v``; ``wheel_c`` the
    (4, m, 3) coefficients of the wheel's. Returns ``(wheel_y, rail_y, tan_gamma_a)``, NaN
    where no gap is defined.
    """
    n = v.size
    best = np.inf
    at = -1
    for j in range(n):
        x = v[j] - shift - offset
        i = interval(wheel_x, wheel_step, x)
        if i < 0:
            continue
        g = rail_at[j, 0] - cubic(wheel_c, wheel_x, i, 0, x)
        if np.isfinite(g) and (at < 0 or g < best):
            best = g
            at = j
    if at < 0:
        return np.nan, np.nan, np.nan
    vc = v[at]
    x = vc - shift - offset
    i = interval(wheel_x, wheel_step, x)
    slope, curvature = cubic(wheel_c, wheel_x, i, 1, x), cubic(wheel_c, wheel_x, i, 2, x)
    bend = rail_at[at, 2] - curvature
    step = 0.0
    if np.isfinite(bend) and bend > 0:
        step = min(max(-(rail_at[at, 1] - slope) / bend, v[max(at - 1, 0)] - vc),
                   v[min(at + 1, n - 1)] - vc)
    return vc + step - shift - offset, vc + step, -(slope + curvature * step)


@njit(cache=True, nogil=True)
def side_contact_points(v, grid_z, z_near, shifts, offset, m, h, rail_c, rail_x, rail_step,
                        wheel_c, wheel_x, wheel_step, newton_steps):
    """The contact points of one side for each shift: the grid minimum of the gap
    (:func:`grid_minima`), the parabola through it and its neighbours, then Newton steps on
    the gap's slope within the neighbouring cells (:func:`pipeline.contact.contact_sides`).

    Shift k meets rail grid point j with the wheel point ``v[0] - offset - shifts[-1] +
    h ((n_shift - 1 - k) m + j)``. ``rail_c``/``wheel_c`` are the (4, m, 3) coefficients of
    value, slope and curvature (``spline_derivatives``). Returns the wheel points u, the rail
    points v, the rail's z there, the wheel's z and slope at u, and whether the minimum lies
    inside the grid.
    """
    n_shift = shifts.size
    n = v.size
    fine, z_wheel = wheel_samples(wheel_c, wheel_x, wheel_step, v[0] - offset - shifts[-1], h,
                                  n + (n_shift - 1) * m)
    i_min, gap_min = grid_minima(grid_z, z_wheel, n_shift, m)
    u_out = np.empty(n_shift)
    v_out = np.empty(n_shift)
    z_rail = np.empty(n_shift)
    z_at = np.empty(n_shift)
    slope_at = np.empty(n_shift)
    touching = np.empty(n_shift, np.bool_)
    nan = np.nan
    for k in range(n_shift):
        i = i_min[k]
        touching[k] = np.isfinite(gap_min[k]) and 0 < i < n - 1
        ic = min(max(i, 1), n - 2)
        at = (n_shift - 1 - k) * m + ic
        g0 = z_near[ic, 0] - fine[at - 1]
        g1 = z_near[ic, 1] - fine[at]
        g2 = z_near[ic, 2] - fine[at + 1]
        lo, hi = v[ic - 1], v[ic + 1]
        curvature = g0 - 2 * g1 + g2
        delta = 0.5 * (g0 - g2) / curvature if curvature > 0 else 0.0
        vc = _min(_max(v[ic] + delta * h, lo), hi)
        shift = shifts[k]
        for _ in range(newton_steps):
            ir = interval(rail_x, rail_step, vc)
            u = vc - shift - offset
            iw = interval(wheel_x, wheel_step, u)
            step = 0.0
            if ir >= 0 and iw >= 0:
                bend = cubic(rail_c, rail_x, ir, 2, vc) - cubic(wheel_c, wheel_x, iw, 2, u)
                if bend > 0:
                    step = (cubic(rail_c, rail_x, ir, 1, vc)
                            - cubic(wheel_c, wheel_x, iw, 1, u)) / bend
            vc = _min(_max(vc - step, lo), hi)
        u = vc - shift - offset
        iw = interval(wheel_x, wheel_step, u)
        ir = interval(rail_x, rail_step, vc)
        u_out[k] = u
        v_out[k] = vc
        z_rail[k] = cubic(rail_c, rail_x, ir, 0, vc) if ir >= 0 else nan
        z_at[k] = cubic(wheel_c, wheel_x, iw, 0, u) if iw >= 0 else nan
        slope_at[k] = cubic(wheel_c, wheel_x, iw, 1, u) if iw >= 0 else nan
    return u_out, v_out, z_rail, z_at, slope_at, touching
