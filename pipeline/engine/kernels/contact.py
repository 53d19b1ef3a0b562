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

The last section holds the whole iteration of the contact with wheelset roll
(:func:`roll_contact`, for :mod:`pipeline.engine.roll`), displacement by displacement, on the same
terms.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from ...jit import kernel

#: Grid points per block of the pruned minimum search (a power of two: the wheel's block
#: maxima come from log2(BLOCK) doublings).
BLOCK = 32

#: The columns of value, slope and curvature of a (4, m, 3) piecewise cubic, as int64: a
#: loop handed a literal column would compile :func:`cubic` once for each constant (numba's
#: ``Literal[int]``), a specialisation each.
VALUE, SLOPE, CURVATURE = np.int64(0), np.int64(1), np.int64(2)


@kernel()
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


@kernel()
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


@kernel()
def _max(a, b):
    """``np.maximum(a, b)`` for a bound b that is never NaN (a NaN a stays NaN)."""
    return b if a < b else a


@kernel()
def _min(a, b):
    """``np.minimum(a, b)`` for a bound b that is never NaN."""
    return b if a > b else a


@kernel()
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


@kernel(fastmath={"nnan", "nsz", "reassoc"})
def _block_min(grid_z, z_wheel, offset, start, stop):
    """The smallest gap ``grid_z[j] - z_wheel[offset + j]`` for j in [start, stop). The gaps
    are never NaN (undefined rail points are +inf, wheel points -inf) and a minimum does not
    depend on the order or on the sign of a zero: the flags let the loop run in SIMD."""
    low = np.float32(np.inf)
    # Unsigned indices: numba then drops its negative-index wrap-around test, which is
    # what kept this loop from running in SIMD (15 instead of 64 ns a block).
    shift = np.uint64(offset)
    for j in range(np.uint64(start), np.uint64(stop)):
        g = grid_z[j] - z_wheel[shift + np.uint64(j)]  # uint64 also as plain Python
        if g < low:
            low = g
    return low


@kernel(inline="always")
def _visited_block(visit, first):
    """The block a pruned search visits at step ``visit`` of ``n_blocks + 1``: the block
    ``first`` (the previous shift's minimum, mostly the right one), then all blocks in order,
    -1 for the second visit of ``first``."""
    if visit == 0:
        return first
    return -1 if visit - 1 == first else visit - 1


@kernel()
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
            b = _visited_block(visit, first)
            if b < 0:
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


@kernel()
def wheel_samples(c, x, step, u_first, h, count):
    """The wheel's z at ``u_first + h * arange(count)`` (column 0 of ``c``; NaN outside the
    profile), and the same as float32 with -inf there, for the gap grid."""
    fine = np.empty(count)
    low = np.empty(count, np.float32)
    for k in range(count):
        u = u_first + h * k
        i = interval(x, step, u)
        fine[k] = cubic(c, x, i, VALUE, u) if i >= 0 else np.nan
        low[k] = np.float32(fine[k]) if i >= 0 else -np.inf
    return fine, low


@kernel()
def local_contact_point(v, rail_at, wheel_c, wheel_x, wheel_step, shift, offset):
    """The contact of :func:`pipeline.engine.flags.local_contact` on its rail grid: the first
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
        g = rail_at[j, 0] - cubic(wheel_c, wheel_x, i, VALUE, x)
        if np.isfinite(g) and (at < 0 or g < best):
            best = g
            at = j
    if at < 0:
        return np.nan, np.nan, np.nan
    vc = v[at]
    x = vc - shift - offset
    i = interval(wheel_x, wheel_step, x)
    slope = cubic(wheel_c, wheel_x, i, SLOPE, x)
    curvature = cubic(wheel_c, wheel_x, i, CURVATURE, x)
    bend = rail_at[at, 2] - curvature
    step = 0.0
    if np.isfinite(bend) and bend > 0:
        step = min(max(-(rail_at[at, 1] - slope) / bend, v[max(at - 1, 0)] - vc),
                   v[min(at + 1, n - 1)] - vc)
    return vc + step - shift - offset, vc + step, -(slope + curvature * step)


@kernel()
def side_contact_points(v, grid_z, z_near, shifts, offset, m, h, rail_c, rail_x, rail_step,
                        wheel_c, wheel_x, wheel_step, newton_steps, radius, flange_tan_gamma,
                        jump_mm, edge_first, edge_last):
    """The contact of one side for each shift: the grid minimum of the gap
    (:func:`grid_minima`), the parabola through it and its neighbours, then Newton steps on
    the gap's slope within the neighbouring cells (:func:`pipeline.engine.contact.contact_sides`).

    Shift k meets rail grid point j with the wheel point ``v[0] - offset - shifts[-1] +
    h ((n_shift - 1 - k) m + j)``. ``rail_c``/``wheel_c`` are the (4, m, 3) coefficients of
    value, slope and curvature (``spline_derivatives``); ``radius`` is the nominal rolling
    radius, mm. ``edge_first``, ``edge_last``: whether the grid's first (last) point is an
    edge of the rail's material (a lip's tip: no material beyond it, seen from above), so
    that a minimum there is the wheel touching that edge; otherwise the measurement merely
    stops there, and a minimum on it is a contact beyond the rail (undefined).

    Returns
    -------
    columns : ndarray, shape (5, n_shift)
        Wheel contact point, rail contact point, the rail's z there, rolling radius and
        tan(gamma_a) (NaN where the minimum lies on an end of the grid that is no edge of
        material, or no gap is defined).
    marks : ndarray of bool, shape (2, n_shift)
        Flange contact (tan(gamma_a) at least ``flange_tan_gamma``) and a contact jump (the
        wheel point moves more than ``jump_mm`` to or from the neighbouring shift).
    """
    n_shift = shifts.size
    n = v.size
    fine, z_wheel = wheel_samples(wheel_c, wheel_x, wheel_step, v[0] - offset - shifts[-1], h,
                                  n + (n_shift - 1) * m)
    i_min, gap_min = grid_minima(grid_z, z_wheel, n_shift, m)
    columns = np.empty((5, n_shift))
    marks = np.zeros((2, n_shift), np.bool_)
    nan = np.nan
    for k in range(n_shift):
        i = i_min[k]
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
                bend = (cubic(rail_c, rail_x, ir, CURVATURE, vc)
                        - cubic(wheel_c, wheel_x, iw, CURVATURE, u))
                if bend > 0:
                    step = (cubic(rail_c, rail_x, ir, SLOPE, vc)
                            - cubic(wheel_c, wheel_x, iw, SLOPE, u)) / bend
            vc = _min(_max(vc - step, lo), hi)
        u = vc - shift - offset
        iw = interval(wheel_x, wheel_step, u)
        ir = interval(rail_x, rail_step, vc)
        # 1 where the wheel touches inside the grid or on an edge of material, NaN elsewhere
        # (a multiplier, as the array code applied it: every column keeps its bits where it
        # is defined).
        inside = 0 < i < n - 1 or (i == 0 and edge_first) or (i == n - 1 and edge_last)
        defined = 1.0 if np.isfinite(gap_min[k]) and inside else nan
        columns[0, k] = u * defined
        columns[1, k] = vc * defined
        columns[2, k] = (cubic(rail_c, rail_x, ir, VALUE, vc) if ir >= 0 else nan) * defined
        columns[3, k] = (radius + (cubic(wheel_c, wheel_x, iw, VALUE, u) if iw >= 0 else nan)) \
            * defined
        columns[4, k] = -(cubic(wheel_c, wheel_x, iw, SLOPE, u) if iw >= 0 else nan) * defined
        marks[0, k] = columns[4, k] >= flange_tan_gamma
        if k > 0 and abs(columns[0, k] - columns[0, k - 1]) > jump_mm:
            marks[1, k] = marks[1, k - 1] = True
    return columns, marks


# ---------------------------------------------------------------------------------------------
# Contact with wheelset roll (pipeline.engine.roll): the whole iteration of a roll table.
#
# The iteration makes some 40 small passes over the shifts still iterating (Newton steps,
# searches, checks of a searched point), each a few dozen operations on a few hundred
# points: as array code, numpy's call cost is most of its time. Here each shift is worked
# through on its own with the arithmetic of that array code (each expression in its order,
# cos and sin from the C library as numpy's, the splines as PPoly), so that its decisions
# and numbers are the same to the bit.
# ---------------------------------------------------------------------------------------------

#: One side of the wheelset as the roll kernels read it. ``v``, ``grid_z``: the rail's search
#: grid (float32 z, inf where undefined); ``z_wheel``, ``lever``: the wheel on the shared
#: grid (float32; ``-inf`` and 0 where undefined, :func:`wheel_search_grid`); ``shifts`` of
#: the wheel over its rail, mm, ``offset`` of the placement, mm, ``radius`` the nominal one,
#: mm, ``m`` grid steps per shift step; ``*_c``, ``*_x``, ``*_step``: the (4, m, 3)
#: coefficients of value, slope and curvature, breakpoints and inverse step (0: bisection)
#: of the wheel's and the rail's :class:`~pipeline.profiles.base.CubicEvaluator`;
#: ``u_min``, ``u_max``: the wheel profile's ends, mm; ``edge_first``, ``edge_last``: whether
#: the rail's ends ``v_min``, ``v_max`` (mm) are edges of its material (a lip's tip,
#: :func:`pipeline.engine.contact.material_edges`), on which the wheel may touch.
RollSide = namedtuple("RollSide", "v grid_z z_wheel lever shifts offset radius m wheel_c "
                                  "wheel_x wheel_step rail_c rail_x rail_step u_min u_max "
                                  "edge_first edge_last v_min v_max")

#: Newton steps that bring a rolled wheel point onto a rail's edge of material, and how far
#: inside the edge (mm) they aim, so that the rail's cubic is defined there.
EDGE_STEPS = 4
EDGE_INSET_MM = 1e-9
#: Newton steps that refine a searched point on a rail with an edge of material before its
#: gap is compared with the current point's.
REFINE_STEPS = 8
#: Points of the scan about a point before its refinement, and their reach either side, mm.
REFINE_POINTS = 201
REFINE_REACH_MM = 1.0
#: Newton or bisection steps on the roll of each shift where a rail has an edge of material.
POLISH_STEPS = 60


@kernel(inline="always")
def _profiles(side):
    """The side's wheel and rail cubics as ``(coefficients, breakpoints, inverse step)``
    tuples, read out of the :data:`RollSide` once, before a loop: a loop that reads the
    arrays of its argument tuple pays reference counting on each read (several times the
    cost of the arithmetic)."""
    return ((side.wheel_c, side.wheel_x, side.wheel_step),
            (side.rail_c, side.rail_x, side.rail_step))


@kernel(inline="always")
def _spline3(profile, t):
    """Value, slope and curvature of a three-column cubic ``profile`` at t; NaN outside its
    breakpoints (PPoly without extrapolation)."""
    c, x, inverse_step = profile
    i = interval(x, inverse_step, t)
    if i < 0:
        return np.nan, np.nan, np.nan
    return cubic(c, x, i, VALUE, t), cubic(c, x, i, SLOPE, t), cubic(c, x, i, CURVATURE, t)


@kernel(inline="always")
def _spline1(profile, t):
    """Value of a three-column cubic ``profile`` at t (column 0), NaN outside its breakpoints."""
    c, x, inverse_step = profile
    i = interval(x, inverse_step, t)
    if i < 0:
        return np.nan
    return cubic(c, x, i, VALUE, t)


@kernel()
def wheel_search_grid(u, wheel_c, wheel_x, wheel_step, radius, y_w):
    """The wheel's float32 z at the grid points u (``-inf`` where undefined, so that such
    points never hold a gap's minimum) and the first-order change of the rolled wheel's
    height over a fixed rail point per unit roll, ``z'(u) (z(u) + R) + u + Y_w`` (0 where
    undefined), for the whole-profile searches of :func:`roll_contact`.

    Parameters
    ----------
    u : ndarray
        Wheel points, mm.
    wheel_c, wheel_x, wheel_step
        The wheel's three-column cubic (:data:`RollSide`).
    radius, y_w : float
        Nominal radius and lateral distance of the wheel origin from the wheelset centre, mm.

    Returns
    -------
    z_wheel, lever : ndarray of float32
    """
    wheel = (wheel_c, wheel_x, wheel_step)
    z_wheel = np.empty(u.size, np.float32)
    lever = np.empty(u.size, np.float32)
    for j in range(u.size):
        z, z1, _ = _spline3(wheel, u[j])
        z_wheel[j] = np.float32(z)
        lever[j] = np.float32(z1 * (z + radius) + u[j] + y_w)
        if np.isnan(z_wheel[j]):
            z_wheel[j] = -np.inf
            lever[j] = 0.0
        elif np.isnan(lever[j]):
            lever[j] = 0.0
    return z_wheel, lever


@kernel(inline="always")
def _rolled_gap(wheel, rail, radius, y_w, shift, u, theta):
    """The gap between rail and rolled wheel at the wheel point u (wheel rolled by theta
    about the wheelset centre ``(-Y_w, -R)``, ``shift`` the lateral shift plus placement
    offset) and its derivatives: g, dg/du, d2g/du2, dg/dtheta, then the rail point v, the
    rail's z and slope there and the wheel's z at u (:mod:`pipeline.engine.roll`)."""
    z, z1, z2 = _spline3(wheel, u)
    c, s = np.cos(theta), np.sin(theta)
    ds, dz = u + y_w, z + radius
    v = -y_w + ds * c - dz * s + shift
    z_rot = -radius + ds * s + dz * c
    r0, r1, r2 = _spline3(rail, v)
    v1, v2 = c - z1 * s, -z2 * s
    w1, w2 = s + z1 * c, z2 * c
    g = r0 - z_rot
    g1 = r1 * v1 - w1
    g2 = r2 * v1 * v1 + r1 * v2 - w2
    g_theta = r1 * (-ds * s - dz * c) - (ds * c - dz * s)
    return g, g1, g2, g_theta, v, r0, r1, z


@kernel(inline="always")
def _newton(u, g, g1, g2, u_min, u_max, step_limit):
    """One safeguarded Newton step on g'(u) = 0, at most ``step_limit`` mm and u kept on the
    wheel ``[u_min, u_max]``: the new u, the predicted minimum ``g - (u - u_new) g' / 2``, and
    whether the step was the whole Newton step (else the prediction is no minimum)."""
    step = g1 / g2 if g2 > 0 else 0.0  # a concave or flat gap: no step
    if not np.isfinite(step):
        step = 0.0
    whole = step
    step = _min(_max(step, -step_limit), step_limit)
    new = _min(_max(u - step, u_min), u_max)
    return new, g - 0.5 * (u - new) * g1, step == whole and new == u - step


@kernel()
def _grid_candidates(side):
    """Wheel point u of each shift's grid minimum of the gap without roll, whether it lies
    inside both profiles, and its grid index (:func:`grid_minima`, the search of the
    contact without roll)."""
    v, shifts, offset = side.v, side.shifts, side.offset
    index, gap = grid_minima(side.grid_z, side.z_wheel, shifts.size, side.m)
    u = np.empty(shifts.size)
    touching = np.empty(shifts.size, np.bool_)
    for k in range(shifts.size):
        i = index[k]
        u[k] = v[i] - shifts[k] - offset
        touching[k] = np.isfinite(gap[k]) and _inside_rail(side, i)
    return u, touching, index


@kernel(inline="always")
def _inside_rail(side, i):
    """Whether rail grid point i holds a contact: inside the grid, or on an end of it that
    is an edge of the rail's material."""
    n = side.v.size
    return 0 < i < n - 1 or (i == 0 and side.edge_first) or (i == n - 1 and side.edge_last)


@kernel()
def _block_bounds(side):
    """What bounds the linearised gap of a grid block from below: each block's lowest rail
    z, and for each window of :data:`BLOCK` wheel grid points (by its first point) the
    wheel's highest z and the largest and smallest lever."""
    grid_z = side.grid_z
    n = grid_z.size
    n_blocks = (n + BLOCK - 1) // BLOCK
    rail_min = np.empty(n_blocks, np.float32)
    for b in range(n_blocks):
        rail_min[b] = grid_z[b * BLOCK:min(n, (b + 1) * BLOCK)].min()
    lever_min = _block_maxima(-side.lever, BLOCK)
    for i in range(lever_min.size):
        lever_min[i] = -lever_min[i]
    return (rail_min, _block_maxima(side.z_wheel, BLOCK), _block_maxima(side.lever, BLOCK),
            lever_min)


@kernel()
def _linearised_gap_scan(side, k, theta):
    """:func:`_linearised_candidate` by a scan of the whole row: the first of equal minima,
    and the first NaN if any, as ``np.argmin``."""
    grid_z, z_wheel, lever = side.grid_z, side.z_wheel, side.lever
    offset = (side.shifts.size - 1 - k) * side.m
    t = np.float32(theta)
    best = np.float32(np.inf)
    at = 0
    for j in range(grid_z.size):
        g = (grid_z[j] - z_wheel[offset + j]) - t * lever[offset + j]
        if np.isnan(g):
            return j, g
        if j == 0 or g < best:
            best, at = g, j
    return at, best


@kernel()
def _linearised_candidate(side, bounds, k, theta, first):
    """Wheel point u of the grid minimum of shift k's gap over the whole profile with its
    change linearised in the roll theta (float32, ``gap - theta lever``), and whether it lies
    inside both profiles.

    The first of equal minima, as ``np.argmin`` over the row, found block by block from the
    block ``first`` on (that of the minimum without roll), a block skipped where a lower
    bound of its gaps exceeds the best gap so far: its lowest rail z less the wheel's
    highest z, less the largest ``theta lever`` over it (``bounds``, :func:`_block_bounds`;
    rounding is monotone, so the bound holds in float32). A NaN gap (an infinite lever)
    falls back to :func:`_linearised_gap_scan`.
    """
    grid_z, z_wheel, lever = side.grid_z, side.z_wheel, side.lever
    rail_min, wheel_max, lever_max, lever_min = bounds
    n = grid_z.size
    n_blocks = (n + BLOCK - 1) // BLOCK
    full = n // BLOCK
    offset = (side.shifts.size - 1 - k) * side.m
    t = np.float32(theta)
    extreme = lever_max if t >= 0 else lever_min  # where t lever is largest
    best = np.float32(np.inf)
    at = np.int64(0)  # not a literal 0: numba would compile _candidate_at for it as well
    for visit in range(n_blocks + 1):
        b = _visited_block(visit, first)
        if b < 0:
            continue
        if b < full:
            w = offset + b * BLOCK
            if (rail_min[b] - wheel_max[w]) - t * extreme[w] > best:
                continue
        for j in range(b * BLOCK, min(n, (b + 1) * BLOCK)):
            g = (grid_z[j] - z_wheel[offset + j]) - t * lever[offset + j]
            if np.isnan(g):
                at, best = _linearised_gap_scan(side, k, theta)
                return _candidate_at(side, k, at, best)
            if g < best or (g == best and j < at):
                best, at = g, j
    return _candidate_at(side, k, at, best)


@kernel()
def _candidate_at(side, k, at, gap):
    """Wheel point u of grid point ``at`` at shift k, and whether it lies inside both
    profiles (a finite gap, not at an end of the grid that is no edge of material)."""
    touching = np.isfinite(gap) and _inside_rail(side, at)
    return side.v[at] - side.shifts[k] - side.offset, touching


@kernel()
def _rolled_candidate(side, y_w, k, theta, around, span, reach_mm):
    """Wheel point u of the smallest exact rolled gap of shift k (roll theta) at the points
    ``around + reach span`` (``reach = reach_mm + 2 R |theta|``, beyond the roll's lateral
    swing), and whether it lies inside both profiles (not at an end of the points)."""
    wheel, rail = _profiles(side)
    radius = side.radius
    reach = reach_mm + 2 * radius * abs(theta)
    c, s = np.cos(theta), np.sin(theta)
    shift = side.shifts[k] + side.offset
    best = np.inf
    at = 0
    best_u = around
    for j in range(span.size):
        u = around + reach * span[j]
        ds, dz = u + y_w, _spline1(wheel, u) + radius
        v = -y_w + ds * c - dz * s + shift
        z_rot = -radius + ds * s + dz * c
        g = _spline1(rail, v) - z_rot
        if np.isnan(g):
            g = np.inf  # off either profile: never the minimum
        if j == 0 or g < best:
            best, at, best_u = g, j, u
    return best_u, np.isfinite(best) and 0 < at < span.size - 1


@kernel()
def _take(side, y_w, k, theta, u_now, u_new, touching, step_limit):
    """Whether a searched point u_new replaces the current contact point u_now of shift k
    (roll theta): it lies inside both profiles and its rolled gap is lower, or either gap is
    NaN; and the point to take. On a rail with an edge of material u_new is first refined
    (:func:`_refined`): a grid point on a lip's round tip may lie well above the gap's
    minimum there."""
    if not touching:
        return False, u_new
    wheel, rail = _profiles(side)
    shift = side.shifts[k] + side.offset
    if side.edge_first or side.edge_last:
        u_new = _refined(side, y_w, shift, u_new, theta, step_limit)
    g_now = _rolled_gap(wheel, rail, side.radius, y_w, shift, u_now, theta)[0]
    g_new = _rolled_gap(wheel, rail, side.radius, y_w, shift, u_new, theta)[0]
    return not g_now <= g_new, u_new


@kernel()
def _refined(side, y_w, shift, u, theta, step_limit):
    """The wheel point about u with the lowest exact rolled gap (roll theta, ``shift`` the
    shift plus placement offset): the lowest of :data:`REFINE_POINTS` points
    ``u +- REFINE_REACH_MM`` (off the rail: never), then :data:`REFINE_STEPS` safeguarded
    Newton steps kept on the rail's edges of material (:func:`_kept_on_rail`), taken only
    where they lower the gap (on a lip's round tip the gap's curvature grows without bound
    and Newton steps alone wander)."""
    wheel, rail = _profiles(side)
    radius = side.radius
    edges = (side.edge_first, side.edge_last, side.v_min, side.v_max)
    best, best_u = np.inf, u
    for j in range(REFINE_POINTS):
        t = _min(_max(u + REFINE_REACH_MM * (2.0 * j / (REFINE_POINTS - 1) - 1.0),
                      side.u_min), side.u_max)
        g = _rolled_gap(wheel, rail, radius, y_w, shift, t, theta)[0]
        if g < best:
            best, best_u = g, t
    u = best_u
    for _ in range(REFINE_STEPS):
        g, g1, g2 = _rolled_gap(wheel, rail, radius, y_w, shift, u, theta)[:3]
        t = _newton(u, g, g1, g2, side.u_min, side.u_max, step_limit)[0]
        t = _kept_on_rail(wheel, rail, radius, y_w, shift, t, theta, 0.0, 0.0, edges,
                          side.u_min, side.u_max)[0]
        g_t = _rolled_gap(wheel, rail, radius, y_w, shift, t, theta)[0]
        if not g_t < best:
            break
        best, u = g_t, t
    return u


@kernel()
def _on_edge(wheel, rail, radius, y_w, shift, u, theta, edge, u_min, u_max):
    """The wheel point whose image, rolled by theta, lies on the rail point ``edge`` (Newton
    steps on ``v(u) = edge`` from u), the gap there and its derivative in theta with the
    rail point held on the edge: ``dg/dtheta - dg/du (dv/dtheta) / (dv/du)``."""
    c, s = np.cos(theta), np.sin(theta)
    for _ in range(EDGE_STEPS):
        z, z1, _z2 = _spline3(wheel, u)
        v = -y_w + (u + y_w) * c - (z + radius) * s + shift
        v1 = c - z1 * s
        if not (np.isfinite(v) and v1 > 0):
            break
        u = _min(_max(u - (v - edge) / v1, u_min), u_max)
    z, z1, _z2 = _spline3(wheel, u)
    g, g1, _g2, g_theta = _rolled_gap(wheel, rail, radius, y_w, shift, u, theta)[:4]
    v_theta = -(u + y_w) * s - (z + radius) * c
    return u, g, g_theta - g1 * v_theta / (c - z1 * s)


@kernel(inline="always")
def _kept_on_rail(wheel, rail, radius, y_w, shift, u, theta, g, dg, edges, u_min, u_max):
    """A Newton step's wheel point u (predicted gap g, roll derivative dg) whose rolled image
    passed an edge of the rail's material, ``edges = (edge_first, edge_last, v_min,
    v_max)``: moved back onto that edge (:func:`_on_edge`), where the constrained minimum of
    the gap then lies; unchanged otherwise. The last value tells whether it was moved."""
    edge_first, edge_last, v_min, v_max = edges
    if not (edge_first or edge_last):
        return u, g, dg, False
    z = _spline1(wheel, u)
    v = -y_w + (u + y_w) * np.cos(theta) - (z + radius) * np.sin(theta) + shift
    if edge_first and v < v_min:
        return _on_edge(wheel, rail, radius, y_w, shift, u, theta, v_min + EDGE_INSET_MM,
                        u_min, u_max) + (True,)
    if edge_last and v > v_max:
        return _on_edge(wheel, rail, radius, y_w, shift, u, theta, v_max - EDGE_INSET_MM,
                        u_min, u_max) + (True,)
    return u, g, dg, False


@kernel()
def _whole_profile_search(right, left, bounds_r, bounds_l, index_r, index_l, y_w, phi, u_r,
                          u_l, lo, hi, keep, changeover_rows, limit_rad, step_limit):
    """The search of :func:`roll_contact` over the whole profile with the gap linearised in
    the roll (:func:`_linearised_candidate`), on the shifts within ``changeover_rows`` of a
    change-over of the current contact points ``u_r``, ``u_l``: a lower point replaces the
    current one and its shift iterates again from the full bracket (``keep``). Updates
    ``u_r``, ``u_l``, ``lo``, ``hi``, ``keep`` in place; returns whether a point moved."""
    n = phi.size
    moved = False
    near = _near_changeover(u_r, changeover_rows) | _near_changeover(u_l, changeover_rows)[::-1]
    for k in np.flatnonzero(near):
        kl = n - 1 - k
        c_r, t_r = _linearised_candidate(right, bounds_r, k, phi[k], index_r[k] // BLOCK)
        c_l, t_l = _linearised_candidate(left, bounds_l, kl, -phi[k], index_l[kl] // BLOCK)
        take_r, c_r = _take(right, y_w, k, phi[k], u_r[k], c_r, t_r, step_limit)
        take_l, c_l = _take(left, y_w, kl, -phi[k], u_l[kl], c_l, t_l, step_limit)
        if take_r:
            u_r[k] = c_r
        if take_l:
            u_l[kl] = c_l
        if take_r or take_l:  # F was bracketed with the old points' gaps
            lo[k], hi[k], keep[k] = -limit_rad, limit_rad, True
            moved = True
    return moved


@kernel()
def _points_kept_on_rail(side, y_w, u, theta):
    """:func:`_kept_on_rail` for each shift k's wheel point ``u[k]`` (in place) at its final
    roll ``theta[k]``: the roll moved on after a point was last brought onto an edge."""
    if not (side.edge_first or side.edge_last):
        return
    wheel, rail = _profiles(side)
    edges = (side.edge_first, side.edge_last, side.v_min, side.v_max)
    for k in range(u.size):
        u[k] = _kept_on_rail(wheel, rail, side.radius, y_w, side.shifts[k] + side.offset, u[k],
                             theta[k], 0.0, 0.0, edges, side.u_min, side.u_max)[0]


@kernel()
def _edge_newton(wheel, rail, radius, y_w, shift, u, theta, edges, u_min, u_max, step_limit):
    """The Newton step of :func:`_roll_steps` on a rail with an edge of material (``edges``,
    :func:`_kept_on_rail`): steps on the rolled gap at roll theta, each kept on the rail,
    until one is a whole Newton step, or a step from the edge is held on it again (at most
    :data:`REFINE_STEPS`; on a lip's round tip the gap's curvature grows without bound and
    steps are cut short). The new u, the predicted gap, its roll derivative, and whether
    that gap is a minimum."""
    g_new, dg, minimum, on_edge = np.nan, np.nan, False, False
    for _ in range(REFINE_STEPS):
        g, g1, g2, dg = _rolled_gap(wheel, rail, radius, y_w, shift, u, theta)[:4]
        u, g_new, whole = _newton(u, g, g1, g2, u_min, u_max, step_limit)
        u, g_new, dg, held = _kept_on_rail(wheel, rail, radius, y_w, shift, u, theta, g_new,
                                           dg, edges, u_min, u_max)
        minimum = (whole and not held) or (held and on_edge)
        on_edge = held
        if minimum:
            break
    return u, g_new, dg, minimum


@kernel()
def _lowest_point(side, bounds, y_w, k, theta, u_now, step_limit):
    """The lowest of the refined points (:func:`_refined`) of shift k at roll theta: the
    current point ``u_now``, the whole-profile grid minimum of the linearised gap
    (:func:`_linearised_candidate`) and the wheel points on the rail's edges of material.
    Returns u, its exact rolled gap and dg/dtheta, and whether the point found lies inside
    both profiles."""
    wheel, rail = _profiles(side)
    shift = side.shifts[k] + side.offset
    u = _refined(side, y_w, shift, u_now, theta, step_limit)
    g, _g1, _g2, dg = _rolled_gap(wheel, rail, side.radius, y_w, shift, u, theta)[:4]
    c, touching = _linearised_candidate(side, bounds, k, theta, np.int64(0))
    for candidate in range(3):
        if candidate == 0 and not touching:
            continue
        if candidate == 1 or candidate == 2:
            # The wheel point on an edge of material at this roll.
            if not (side.edge_first if candidate == 1 else side.edge_last):
                continue
            edge = side.v_min + EDGE_INSET_MM if candidate == 1 else side.v_max - EDGE_INSET_MM
            c = _on_edge(wheel, rail, side.radius, y_w, shift, side.v[0] - shift
                         if candidate == 1 else side.v[-1] - shift, theta, edge, side.u_min,
                         side.u_max)[0]
        c = _refined(side, y_w, shift, c, theta, step_limit)
        gc, _g1, _g2, dgc = _rolled_gap(wheel, rail, side.radius, y_w, shift, c, theta)[:4]
        if not g <= gc:
            u, g, dg = c, gc, dgc
    return u, g, dg, np.isfinite(g)


@kernel()
def _settled_on_lips(right, left, bounds_r, bounds_l, y_w, phi, u_r, u_l, ok_r, ok_l,
                     limit_rad, settled_mm, settled_rad, step_limit):
    """The roll of each shift solved again where a rail has an edge of material, with each
    side's gap the lowest of its current and its whole-profile point (:func:`_lowest_point`)
    at every roll tried: Newton steps on ``F(phi) = g_r(phi) - g_l(-phi)`` inside a bracket
    grown from the full roll range, to ``|F| < settled_mm`` or a bracket narrower than
    ``settled_rad``. On a lip's tip the iteration's points may stop short of the lowest
    point, or settle on a roll that only a point that is no minimum balances. Updates phi,
    u_r, u_l, ok_r, ok_l in place."""
    n = phi.size
    for k in range(n):
        kl = n - 1 - k
        a, b, p = -limit_rad, limit_rad, phi[k]
        ur, ul = u_r[k], u_l[kl]
        inside_r = inside_l = False
        for _ in range(POLISH_STEPS):
            ur, g_r, dg_r, inside_r = _lowest_point(right, bounds_r, y_w, k, p, ur, step_limit)
            ul, g_l, dg_l, inside_l = _lowest_point(left, bounds_l, y_w, kl, -p, ul, step_limit)
            residual = g_r - g_l
            if not np.isfinite(residual) or abs(residual) < settled_mm or b - a < settled_rad:
                break
            if residual > 0:
                a = p
            else:
                b = p
            slope = dg_r + dg_l
            newton = p - residual / slope if slope < 0 else np.nan
            p = newton if a < newton < b else 0.5 * (a + b)
        phi[k], u_r[k], u_l[kl] = p, ur, ul
        ok_r[k] = ok_r[k] and inside_r
        ok_l[kl] = ok_l[kl] and inside_l


@kernel()
def _near_changeover(u, reach):
    """Shifts within ``reach`` rows of one whose contact point moves by more than half a
    millimetre to the next: where a roll may move a two-point contact's change-over."""
    n = u.size
    moved = np.zeros(n, np.bool_)
    for i in range(n - 1):
        if abs(u[i + 1] - u[i]) > 0.5:
            moved[i] = moved[i + 1] = True
    near = np.zeros(n, np.bool_)
    for i in range(n):
        if moved[i]:
            near[max(0, i - reach):min(n, i + reach + 1)] = True
    return near


@kernel()
def _roll_steps(right, left, y_w, act, phi, lo, hi, u_r, u_l, steps, step_limit, settled_mm,
                settled_rad):
    """Joint Newton steps on both contact points and the roll angle of the shifts ``act``
    (in the right side's order; the left side's shift of displacement k is n - 1 - k), the
    roll kept inside its bracket ``[lo, hi]`` of ``F(phi) = g_r(phi) - g_l(-phi)``, which
    falls with phi; the gap's minimum over u is predicted as ``g - g'^2 / (2 g'')``. Updates
    phi, lo, hi, u_r, u_l in place and returns which shifts have settled (``|F| <
    settled_mm`` or a bracket narrower than ``settled_rad``, F falling)."""
    n = phi.size
    wheel_r, rail_r = _profiles(right)
    wheel_l, rail_l = _profiles(left)
    shifts_r, shifts_l = right.shifts, left.shifts
    edges_r = (right.edge_first, right.edge_last, right.v_min, right.v_max)
    edges_l = (left.edge_first, left.edge_last, left.v_min, left.v_max)
    edged_r = right.edge_first or right.edge_last
    edged_l = left.edge_first or left.edge_last
    settled = np.empty(act.size, np.bool_)
    for j in range(act.size):
        k = act[j]
        kl = n - 1 - k
        shift_r, shift_l = shifts_r[k] + right.offset, shifts_l[kl] + left.offset
        p, a, b, ur, ul = phi[k], lo[k], hi[k], u_r[k], u_l[kl]
        residual, falling = np.nan, False
        for _ in range(steps):
            if edged_r:
                ur, g_r, dg_r, minimum_r = _edge_newton(wheel_r, rail_r, right.radius, y_w,
                                                        shift_r, ur, p, edges_r, right.u_min,
                                                        right.u_max, step_limit)
            else:
                g, g1, g2, dg_r = _rolled_gap(wheel_r, rail_r, right.radius, y_w, shift_r, ur,
                                              p)[:4]
                ur, g_r, minimum_r = _newton(ur, g, g1, g2, right.u_min, right.u_max,
                                             step_limit)
            if edged_l:
                ul, g_l, dg_l, minimum_l = _edge_newton(wheel_l, rail_l, left.radius, y_w,
                                                        shift_l, ul, -p, edges_l, left.u_min,
                                                        left.u_max, step_limit)
            else:
                g, g1, g2, dg_l = _rolled_gap(wheel_l, rail_l, left.radius, y_w, shift_l, ul,
                                              -p)[:4]
                ul, g_l, minimum_l = _newton(ul, g, g1, g2, left.u_min, left.u_max,
                                             step_limit)
            residual = g_r - g_l
            slope = dg_r + dg_l  # d/dphi of g_r(phi) - g_l(-phi)
            # On a rail with an edge of material a gap whose Newton steps were cut short is
            # no minimum: it brackets nothing. Elsewhere every predicted gap brackets.
            minima = (minimum_r or not edged_r) and (minimum_l or not edged_l)
            if residual > 0 and minima:
                a = _max(a, p)
            if residual < 0 and minima:
                b = _min(b, p)
            falling = slope < 0
            newton = p - residual / slope if falling else p
            p = newton if falling and a <= newton <= b else 0.5 * (a + b)
        phi[k], lo[k], hi[k], u_r[k], u_l[kl] = p, a, b, ur, ul
        settled[j] = (abs(residual) < settled_mm or b - a < settled_rad) and falling
    return settled


@kernel()
def roll_contact(right, left, y_w, span, limit_rad, newton_steps, newton_steps_after, searches,
                 changeover_rows, settled_mm, settled_rad, research_rad, reach_mm, step_limit):
    """The roll iteration of :mod:`pipeline.engine.roll` for all displacements: roll angles and
    both sides' contact points.

    The grid search without roll gives each side's first contact points; then, up to
    ``searches`` times, joint Newton steps (:func:`_roll_steps`) on the shifts still
    iterating, followed by a search for a lower contact point elsewhere: the first time over
    the whole profile with the gap linearised in the roll, on the rows within
    ``changeover_rows`` of a contact change-over; later exactly, at the points ``span``
    about the current contact point, on the shifts that have not settled or whose roll moved
    by more than ``research_rad`` since their last search. A shift whose contact point moved
    starts again with the full bracket; the iteration ends when no shift is left.

    Parameters
    ----------
    right, left : RollSide
        The sides; the left side's shifts are the displacements' negatives in reverse order.
    y_w : float
        Lateral distance from the wheelset centre to each wheel profile origin, mm.
    span : ndarray
        Points of the rolled searches in units of their reach, -1 .. 1.
    limit_rad, newton_steps, newton_steps_after, searches, changeover_rows, settled_mm,
    settled_rad, research_rad, reach_mm, step_limit
        The constants of :mod:`pipeline.engine.roll` (``ROLL_LIMIT_RAD`` ... ``NEWTON_STEP_MM``).

    Returns
    -------
    phi : ndarray
        Roll angle per displacement, rad (positive lowers the right wheel).
    u_r, u_l : ndarray
        Wheel contact points, mm, each side in its own shifts' order.
    ok_r, ok_l : ndarray of bool
        Whether a search found each side's point inside both profiles.
    """
    n = right.shifts.size
    edged = right.edge_first or right.edge_last or left.edge_first or left.edge_last
    u_r, ok_r, index_r = _grid_candidates(right)
    u_l, ok_l, index_l = _grid_candidates(left)
    bounds_r, bounds_l = _block_bounds(right), _block_bounds(left)
    phi = np.zeros(n)
    lo = np.full(n, -limit_rad)
    hi = np.full(n, limit_rad)
    searched = np.zeros(n)  # the roll angle of each shift's last grid search
    act = np.arange(n)  # the shifts still iterating
    steps = newton_steps
    for search in range(searches):
        settled = _roll_steps(right, left, y_w, act, phi, lo, hi, u_r, u_l, steps,
                              step_limit, settled_mm, settled_rad)
        keep = np.zeros(n, np.bool_)  # the shifts to iterate on next
        for j in range(act.size):
            keep[act[j]] = not settled[j]
        if search == 0:
            # Two-point contacts change over at small rolls: search the whole profile.
            _whole_profile_search(right, left, bounds_r, bounds_l, index_r, index_l, y_w, phi,
                                  u_r, u_l, lo, hi, keep, changeover_rows, limit_rad, step_limit)
            act = np.flatnonzero(keep)
            continue
        # On a rail with an edge of material the roll moves the change-over from the tread
        # onto the lip's tip by more than the rows searched first: search the whole profile
        # about the change-overs of the current points as well.
        moved = edged and _whole_profile_search(right, left, bounds_r, bounds_l, index_r,
                                                index_l, y_w, phi, u_r, u_l, lo, hi, keep,
                                                changeover_rows, limit_rad, step_limit)
        rows = np.zeros(n, np.bool_)
        for j in range(act.size):
            k = act[j]
            rows[k] = not settled[j] or abs(phi[k] - searched[k]) > research_rad
        if not rows.any():
            if not moved:
                break
            act = np.flatnonzero(keep)
            steps = newton_steps_after
            continue
        for k in np.flatnonzero(rows):
            kl = n - 1 - k
            searched[k] = phi[k]
            c_r, t_r = _rolled_candidate(right, y_w, k, phi[k], u_r[k], span, reach_mm)
            c_l, t_l = _rolled_candidate(left, y_w, kl, -phi[k], u_l[kl], span, reach_mm)
            # Keep the current point unless the search found a lower gap elsewhere.
            take_r, c_r = _take(right, y_w, k, phi[k], u_r[k], c_r, t_r, step_limit)
            take_l, c_l = _take(left, y_w, kl, -phi[k], u_l[kl], c_l, t_l, step_limit)
            if take_r:
                u_r[k] = c_r
            if take_l:
                u_l[kl] = c_l
            ok_r[k] |= t_r
            ok_l[kl] |= t_l
            if take_r or take_l:
                lo[k], hi[k], keep[k] = -limit_rad, limit_rad, True
        # Iterate on where the contact moved or the roll has not settled; a settled shift
        # whose search found nothing lower is done.
        act = np.flatnonzero(keep)
        if act.size == 0:
            break
        steps = newton_steps_after
    if edged:
        _settled_on_lips(right, left, bounds_r, bounds_l, y_w, phi, u_r, u_l, ok_r, ok_l,
                         limit_rad, settled_mm, settled_rad, step_limit)
    _points_kept_on_rail(right, y_w, u_r, phi)
    _points_kept_on_rail(left, y_w, u_l, -phi[::-1])
    return phi, u_r, u_l, ok_r, ok_l


@kernel()
def rolled_contact_points(side, y_w, u, theta):
    """At each shift k's wheel point ``u[k]`` with the wheel rolled by ``theta[k]``: the gap
    (the wheelset's sink to contact), the rail point, the rail's z and slope there and the
    wheel's z, mm (:func:`_rolled_gap`)."""
    wheel, rail = _profiles(side)
    shifts = side.shifts
    n = u.size
    g, v, z_rail, slope, z_wheel = (np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                                    np.empty(n))
    for k in range(n):
        g[k], _, _, _, v[k], z_rail[k], slope[k], z_wheel[k] = _rolled_gap(
            wheel, rail, side.radius, y_w, shifts[k] + side.offset, u[k], theta[k])
    return g, v, z_rail, slope, z_wheel
