"""Compiled loops of the equivalent conicity (numba).

:func:`pipeline.engine.conicity.equivalent_conicity` does, for every amplitude, a few scalar steps
that numpy can only express as passes over short arrays (bracket the amplitude between grid
levels of the potential, solve for the energy of that width, refine it by Newton steps) and
one quadrature of 128 nodes. As array code each step pays numpy's call cost on 71 values;
as compiled loops the amplitudes are done one after the other, without temporaries.

The same loops serve the harmonic linearisation (the mean of delta-r over 512 phase nodes,
per amplitude and Newton step) and the regression's nodes and delta-r zero.

The arithmetic is that of the array code, to the bit: the same cells (the uniform grid's
division, or bisection), the same quadratic roots and safeguards, the same iteration
counts, numpy's pairwise summation of sums and means (:func:`pairwise_sum`) and numpy's
bisection (:func:`searchsorted_left`). NaN and infinities follow numpy's rules (numba's
numpy error model, :data:`pipeline.jit.OPTIONS`: a division by zero gives
inf or NaN, as the array code's silenced divisions did). The callers' tests pin the
numbers.

Nothing here knows the standard; the constants (tolerances of the jump check) come from
:mod:`pipeline.engine.conicity` as arguments.
"""

from __future__ import annotations

import numpy as np

from ...jit import kernel

#: Index 0 as an int64: a literal 0 handed to another loop would compile that loop for the
#: constant (numba's ``Literal[int](0)``) besides int64, a second specialisation.
_FIRST = np.int64(0)


@kernel()
def _maximum(a, b):
    """``np.maximum`` of two floats (NaN propagates; b where they are equal)."""
    if a != a or b != b:
        return a + b
    return a if a > b else b


@kernel()
def _clip(x, lo, hi):
    """``np.clip`` of a float (NaN stays NaN)."""
    if x != x:
        return x
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@kernel()
def _less(a, b):
    """numpy's sort order of floats: NaN after every number."""
    return a < b or (b != b and a == a)


@kernel()
def _block_sum(a, start, n):
    """numpy's pairwise sum of at most 128 values: eight running sums, then the rest."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    while i < n - n % 8:
        j = start + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@kernel()
def _first_half(n):
    """Where numpy's pairwise sum splits n values: half of them, down to a multiple of 8."""
    half = n // 2
    return half - half % 8


@kernel()
def pairwise_sum(a, start, n):
    """``np.sum(a[start:start + n])`` for float64, in numpy's pairwise order: up to 128
    values :func:`_block_sum`, above that the sum of two halves (:func:`_first_half`). The
    halving as a walk over an explicit stack of halves (numba's cache does not keep
    recursive functions)."""
    if n <= 128:
        return _block_sum(a, start, n)
    starts = np.empty(64, np.int64)
    sizes = np.empty(64, np.int64)
    lefts = np.empty(64)
    left_done = np.zeros(64, np.bool_)
    top = 0
    starts[0], sizes[0] = start, n
    while True:
        if sizes[top] > 128:  # split: the first half next
            starts[top + 1], sizes[top + 1] = starts[top], _first_half(sizes[top])
            left_done[top + 1] = False
            top += 1
            continue
        value = _block_sum(a, starts[top], sizes[top])
        while True:  # hand the finished half to its parent
            top -= 1
            if top < 0:
                return value
            if left_done[top]:
                value = lefts[top] + value
                continue
            lefts[top] = value
            left_done[top] = True
            half = _first_half(sizes[top])
            starts[top + 1], sizes[top + 1] = starts[top] + half, sizes[top] - half
            left_done[top + 1] = False
            top += 1
            break


@kernel()
def searchsorted_left(arr, keys):
    """``np.searchsorted(arr, keys, side="left")``, numpy's own bisection step for step
    (it starts each key from the previous key's bounds, so an unsorted ``arr`` gives the
    same indices as numpy's)."""
    out = np.empty(keys.size, np.int64)
    n = arr.size
    if keys.size == 0:
        return out
    lo, hi = _FIRST, n  # int64 from the start (see _FIRST)
    last = keys[0]
    for i in range(keys.size):
        key = keys[i]
        if _less(last, key):
            hi = n
        else:
            lo = _FIRST
            hi = hi + 1 if hi < n else n
        last = key
        lo = hi = _bisect(arr, key, lo, hi)  # the next key starts from these bounds
        out[i] = lo
    return out


@kernel()
def _bisect(arr, key, lo, hi):
    """The first index in ``[lo, hi)`` whose value is not below ``key`` (numpy's step)."""
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if _less(arr[mid], key):
            lo = mid + 1
        else:
            hi = mid
    return lo


@kernel()
def _lower_bound(arr, key):
    """``np.searchsorted(arr, key, side="left")`` for a sorted ``arr``."""
    return _bisect(arr, key, _FIRST, arr.size)


@kernel()
def piecewise(y, d):
    """delta-r linear between its points: the cells' slopes, half slopes (the t^2
    coefficient of P in each cell), the exact antiderivative P at the points (trapezoids
    summed in order, as ``np.cumsum``), and 1 / step on a uniform grid (steps equal within
    0.2 / n of a step), 0 otherwise."""
    n = y.size
    slope = np.empty(n - 1)
    half_slope = np.empty(n - 1)
    p = np.empty(n)
    p[0] = 0.0
    dy_min, dy_max, nan = np.inf, -np.inf, False
    for i in range(n - 1):
        dy = y[i + 1] - y[i]
        slope[i] = (d[i + 1] - d[i]) / dy
        half_slope[i] = 0.5 * slope[i]
        term = 0.5 * (d[i + 1] + d[i]) * dy
        p[i + 1] = term if i == 0 else p[i] + term
        if dy != dy:
            nan = True
        dy_min = min(dy_min, dy)
        dy_max = max(dy_max, dy)
    inverse_step = 0.0
    m = n - 1
    if m >= 2 and not nan:
        step = (y[n - 1] - y[0]) / m
        if step > 0 and dy_max - dy_min < 0.2 * step / m:
            inverse_step = 1.0 / step
    return slope, half_slope, p, inverse_step


@kernel()
def cell(y, inverse_step, v):
    """The cell k of ``y[k] <= v < y[k + 1]``, clipped to the cells (bisection's cell, found
    from the uniform grid's division where there is one); the last cell for NaN."""
    last = y.size - 2
    if v != v:
        return last
    if inverse_step > 0.0:
        x = (v - y[0]) * inverse_step
        k = 0 if not x >= 0.0 else (last if x >= last else int(x))
        while k > 0 and v < y[k]:
            k -= 1
        while k < last and v >= y[k + 1]:
            k += 1
        return k
    lo, hi = 0, y.size  # searchsorted(y, v, side="right") - 1
    while lo < hi:
        mid = (lo + hi) >> 1
        if v < y[mid]:
            hi = mid
        else:
            lo = mid + 1
    return min(max(lo - 1, 0), last)


@kernel()
def delta_r(y, d, slope, inverse_step, v):
    """delta-r at v."""
    k = cell(y, inverse_step, v)
    return d[k] + slope[k] * (v - y[k])


@kernel()
def potential(y, d, half_slope, p, inverse_step, divided, v):
    """P at v. ``divided``: the cell from the uniform grid's division alone (a point a
    rounding error past its cell's end has the same P from either cell), as the array code
    does on many points; else bisection's cell."""
    if divided:
        last = y.size - 2
        x = (v - y[0]) * inverse_step
        k = 0 if not x >= 0.0 else (last if x >= last else int(x))
    else:
        k = cell(y, inverse_step, v)
    t = v - y[k]
    return p[k] + t * (d[k] + half_slope[k] * t)


@kernel()
def crossing(y, d, half_slope, p, k, energy):
    """y in cell k where P equals ``energy`` (P monotone there): the root in [0, h] of
    ``a t^2 + b t + c``, the one that avoids cancellation first."""
    a = half_slope[k]
    b = d[k]
    y0 = y[k]
    h = y[k + 1] - y0
    sign = 1.0 if b >= 0 else -1.0
    c = p[k] - energy
    q = -0.5 * (b + sign * np.sqrt(_maximum(b * b - 4 * a * c, 0.0)))
    t1 = c / q if q != 0 else 0.0
    if a != 0:
        t2 = q / a
    elif b != 0:
        t2 = -c / b
    else:
        t2 = 0.0
    t = t1 if (t1 >= -1e-12 and t1 <= h + 1e-12) else t2
    return y0 + _clip(t, 0.0, h)


@kernel()
def equal_level(y, d, half_slope, p, left, right, twice):
    """The energy at which P has the same value at y in cell ``left`` and at y + ``twice``
    in cell ``right``: with both cells' quadratics ``P = p + d t + q t^2`` and
    ``delta = y_left + twice - y_right``, the left point's ``s`` solves
    ``(q_l - q_r) s^2 + (d_l - d_r - 2 q_r delta) s + p_l - p_r - d_r delta - q_r delta^2 = 0``
    (the root that avoids cancellation first, then the other or the linear one); NaN where
    neither root lies in both cells (within 1e-9 mm)."""
    y_l, y_r = y[left], y[right]
    h_l, h_r = y[left + 1] - y_l, y[right + 1] - y_r
    p_l, d_l, q_l = p[left], d[left], half_slope[left]
    d_r, q_r = d[right], half_slope[right]
    delta = y_l + twice - y_r
    a = q_l - q_r
    b = d_l - d_r - 2 * q_r * delta
    c = p_l - p[right] - delta * (d_r + q_r * delta)
    sign = 1.0 if b >= 0 else -1.0
    root = -0.5 * (b + sign * np.sqrt(_maximum(b * b - 4 * a * c, 0.0)))
    first = c / root
    second = root / a if a != 0 else -c / b
    tol = 1e-9
    if (first >= -tol and first <= h_l + tol and first + delta >= -tol
            and first + delta <= h_r + tol):
        s = first
    elif (second >= -tol and second <= h_l + tol and second + delta >= -tol
            and second + delta <= h_r + tol):
        s = second
    else:
        s = np.nan
    s = _clip(s, 0.0, h_l)
    return p_l + s * (d_l + q_l * s)


@kernel()
def _crossings(y, d, half_slope, p, bottom, energy):
    """Turning points at ``energy`` around the potential's lowest point (NaN beyond range)."""
    n = y.size
    right = -1
    for i in range(n - bottom):
        if p[bottom + i] >= energy:
            right = i
            break
    left = -1
    for i in range(bottom + 1):
        if p[bottom - i] >= energy:
            left = i
            break
    if right <= 0 or left <= 0:
        return np.nan, np.nan
    return (crossing(y, d, half_slope, p, bottom - left, energy),
            crossing(y, d, half_slope, p, bottom + right - 1, energy))


@kernel()
def shallow_jump(y, d, half_slope, p, bottom, e_below, e_above, energy, yhat, depth_share,
                 depth_conicity):
    """True where the width's jump at ``energy`` crosses only a shallow dip of the potential
    (:func:`pipeline.engine.conicity._turning_points`): the dip between the turning points at the
    bracket's ends is at most ``depth_share`` of the energy above the bottom, or the depth
    of a cone of ``depth_conicity`` over the amplitude."""
    p_min = p[bottom]
    a_lo, b_lo = _crossings(y, d, half_slope, p, bottom, e_below)
    a_hi, b_hi = _crossings(y, d, half_slope, p, bottom, e_above)
    if not (np.isfinite(a_lo) and np.isfinite(b_lo) and np.isfinite(a_hi)
            and np.isfinite(b_hi)):
        return False
    lowest = np.inf
    found = False
    for i in range(y.size):
        if (y[i] >= a_hi and y[i] <= a_lo) or (y[i] >= b_lo and y[i] <= b_hi):
            if not found or p[i] < lowest:
                lowest = p[i]
            found = True
    depth = energy - lowest if found else 0.0
    limit = depth_share * (energy - p_min)
    other = depth_conicity * (yhat * yhat)
    if other > limit:
        limit = other
    return depth <= limit


@kernel()
def _newton_energy(y, d, slope, half_slope, p, inverse_step, left, right, lo, hi, w_lo, w_hi,
                   twice):
    """Safeguarded Newton iteration on the energy for the amplitude ``twice / 2`` whose
    energy lies in ``(lo, hi]`` (the turning points in cells ``left`` and ``right``), from
    the width's linear interpolation between the bracket's ends; at most 8 steps, a step
    outside the bracket replaced by bisection. Returns energy, lo, hi and both turning
    points."""
    share = (twice - w_lo) / (w_hi - w_lo)
    share = _clip(share, 0.0, 1.0)
    if share != share:
        share = 0.5
    energy = lo + share * (hi - lo)
    for _ in range(8):
        a = crossing(y, d, half_slope, p, left, energy)
        b = crossing(y, d, half_slope, p, right, energy)
        error = b - a - twice
        if abs(error) <= 1e-12:
            return energy, lo, hi, a, b
        if error > 0:
            hi = energy
        else:
            lo = energy
        slow_a = 1.0 / delta_r(y, d, slope, inverse_step, a)
        slow_b = 1.0 / delta_r(y, d, slope, inverse_step, b)
        newton = energy - error / (slow_b - slow_a)
        energy = newton if (newton > lo and newton < hi) else 0.5 * (lo + hi)
    return (energy, lo, hi, crossing(y, d, half_slope, p, left, energy),
            crossing(y, d, half_slope, p, right, energy))


@kernel()
def turning_points(y, d, slope, half_slope, p, inverse_step, yhat, flat_mm, depth_share,
                   depth_conicity):
    """Turning points of the oscillation of each amplitude, and where delta-r is too flat
    (:func:`pipeline.engine.conicity._turning_points`, which says how). Returns y_min, y_max,
    flat, covered."""
    n = y.size
    m = yhat.size
    y_min = np.full(m, np.nan)
    y_max = np.full(m, np.nan)
    flat = np.zeros(m, np.bool_)
    covered = np.zeros(m, np.bool_)
    bottom = 0
    for i in range(n):
        if p[i] != p[i]:
            bottom = i
            break
        if p[i] < p[bottom]:
            bottom = i
    # The envelopes of P outwards from the bottom (np.maximum.accumulate).
    right_env = np.empty(n - bottom)
    left_env = np.empty(bottom + 1)
    right_env[0] = p[bottom]
    for i in range(1, n - bottom):
        right_env[i] = _maximum(right_env[i - 1], p[bottom + i])
    left_env[0] = p[bottom]
    for i in range(1, bottom + 1):
        left_env[i] = _maximum(left_env[i - 1], p[bottom - i])
    p_bottom = p[bottom]
    e_max = right_env[-1]
    if left_env[-1] < e_max:
        e_max = left_env[-1]
    # The grid levels: the envelopes' values merged, sorted, unique, above the bottom.
    levels = np.empty(right_env.size + left_env.size)
    count = 0
    i = j = 0
    while i < right_env.size or j < left_env.size:
        if j >= left_env.size or (i < right_env.size and right_env[i] <= left_env[j]):
            v = right_env[i]
            i += 1
        else:
            v = left_env[j]
            j += 1
        if v > p_bottom and v <= e_max and (count == 0 or v != levels[count - 1]):
            levels[count] = v
            count += 1
    if count == 0:  # no well: delta-r has no zero crossing with a restoring slope
        return y_min, y_max, flat, covered
    levels = levels[:count]
    level_width = np.empty(count)
    for i in range(count):
        e = levels[i]
        k = _lower_bound(left_env, e)
        j = _lower_bound(right_env, e)
        level_width[i] = (crossing(y, d, half_slope, p, bottom + j - 1, e)
                          - crossing(y, d, half_slope, p, bottom - k, e))
    # Width of the stretch around the bottom where delta-r is zero.
    flat_width = 0.0
    if abs(d[bottom]) <= flat_mm:
        lo_i = bottom
        while lo_i > 0 and abs(d[lo_i - 1]) <= flat_mm:
            lo_i -= 1
        hi_i = bottom
        while hi_i < n - 1 and abs(d[hi_i + 1]) <= flat_mm:
            hi_i += 1
        flat_width = y[hi_i] - y[lo_i]
    twice_all = 2 * yhat
    idx_all = searchsorted_left(level_width, twice_all)
    for i in range(m):
        twice = twice_all[i]
        flat[i] = twice <= flat_width + 1e-12
        idx = idx_all[i]
        reachable = idx < count and not flat[i]
        covered[i] = reachable or flat[i]
        if not reachable:
            continue
        hi = levels[idx]
        lo = levels[idx - 1] if idx > 0 else p_bottom
        w_hi = level_width[idx]
        w_lo = level_width[idx - 1] if idx > 0 else flat_width
        left = bottom - _lower_bound(left_env, hi)  # the cells stay while E moves inside
        right = bottom + _lower_bound(right_env, hi) - 1
        # The energy at which the two turning points are 2 yhat apart, in closed form; kept
        # where its turning points are 2 yhat apart.
        energy = equal_level(y, d, half_slope, p, left, right, twice)
        a = crossing(y, d, half_slope, p, left, energy)
        b = crossing(y, d, half_slope, p, right, energy)
        w = b - a
        # Not at the bracket's lower end where the width jumps there.
        jump_end = energy <= lo and twice - w_lo > 1e-12
        if jump_end or not energy <= hi or not abs(w - twice) <= 1e-12:
            energy, lo, hi, a, b = _newton_energy(y, d, slope, half_slope, p, inverse_step,
                                                  left, right, lo, hi, w_lo, w_hi, twice)
            w = b - a
        exists = abs(w - twice) <= 1e-3
        if not exists:
            exists = shallow_jump(y, d, half_slope, p, bottom, lo, hi, energy, yhat[i],
                                  depth_share, depth_conicity)
        if exists:
            y_min[i] = a
            y_max[i] = b
    return y_min, y_max, flat, covered


@kernel()
def wavelength_integral(y, d, half_slope, p, inverse_step, y_min, y_max, cos, sin, small):
    """``integral dy / sqrt(E - P(y))`` from y_min to y_max for each amplitude, by the
    Gauss-Chebyshev rule in ``y = m - h cos(theta)`` at the nodes ``cos``, ``sin``, summed
    as ``np.sum``. ``small``: the cells by bisection (the array code did so on few points);
    else, on a uniform grid, the division's cell alone (see :func:`potential`). The nodes
    and their cell positions, then the square roots and divisions, in loops of their own
    that the compiler turns into vector instructions."""
    m = y_min.size
    nodes = cos.size
    divided = inverse_step > 0.0 and not small
    out = np.empty(m)
    integrand = np.empty(nodes)
    node = np.empty(nodes)
    position = np.empty(nodes)
    weight = np.pi / nodes
    y0 = y[0]
    last = float(y.size - 2)
    for i in range(m):
        a, b = y_min[i], y_max[i]
        mid = 0.5 * (b + a)
        half = 0.5 * (b - a)
        energy = 0.5 * (potential(y, d, half_slope, p, inverse_step, divided, a)
                        + potential(y, d, half_slope, p, inverse_step, divided, b))
        if divided:
            for k in range(nodes):  # the nodes and their cells' positions: vector code
                v = mid - half * cos[k]
                node[k] = v
                x = (v - y0) * inverse_step
                x = x if x >= 0.0 else 0.0  # NaN too, as np.fmax
                position[k] = x if x < last else last
            for k in range(nodes):
                j = int(position[k])
                t = node[k] - y[j]
                gap = energy - (p[j] + t * (d[j] + half_slope[j] * t))
                integrand[k] = gap if (gap > 0.0 or gap != gap) else 0.0  # np.maximum
            for k in range(nodes):  # contiguous: vector square roots and divisions
                integrand[k] = sin[k] / np.sqrt(integrand[k])
        else:
            for k in range(nodes):
                at = potential(y, d, half_slope, p, inverse_step, divided,  # False here
                               mid - half * cos[k])
                integrand[k] = sin[k] / np.sqrt(_maximum(energy - at, 0.0))
        out[i] = weight * half * pairwise_sum(integrand, _FIRST, nodes)
    return out


@kernel()
def klingel(y, d, slope, half_slope, p, inverse_step, yhat, cos, sin, flat_mm, depth_share,
            depth_conicity, pi_squared, scale):
    """The Klingel curve up to the first amplitude the delta-r range does not cover: the
    turning points (:func:`turning_points`), the wavelength integral
    (:func:`wavelength_integral`), ``tan(gamma_e) = pi_squared / integral^2`` and the
    wavelength ``scale * integral / 1000`` m (0 and inf where delta-r is flat). Returns
    y_min, y_max, flat, tan(gamma_e) and the wavelength."""
    y_min, y_max, flat, covered = turning_points(y, d, slope, half_slope, p, inverse_step,
                                                 yhat, flat_mm, depth_share, depth_conicity)
    stop = covered.size
    for i in range(covered.size):
        if not covered[i]:
            stop = i
            break
    y_min, y_max, flat = y_min[:stop], y_max[:stop], flat[:stop]
    small = stop * (cos.size + 2) < 400  # the array code's cells by bisection
    integral = wavelength_integral(y, d, half_slope, p, inverse_step, y_min, y_max, cos, sin,
                                   small)
    tan = np.empty(stop)
    wavelength_m = np.empty(stop)
    for i in range(stop):
        tan[i] = 0.0 if flat[i] else pi_squared / (integral[i] * integral[i])
        wavelength_m[i] = np.inf if flat[i] else scale * integral[i] / 1000.0
    return y_min, y_max, flat, tan, wavelength_m


@kernel()
def cell_checked(y, inverse_step, v):
    """The cell of v as the array code finds it on many points: on a uniform grid the
    division's cell, moved once down and once up against its neighbouring grid points, then
    clipped; elsewhere bisection's (:func:`cell`)."""
    last = y.size - 2
    if not inverse_step > 0.0:
        return cell(y, inverse_step, v)
    x = (v - y[0]) * inverse_step
    k = 0 if not x >= 0.0 else (last if x >= last else int(x))  # NaN: cell 0, as np.fmax
    if v < y[k]:
        k -= 1
    if v >= y[k + 1]:
        k += 1
    return min(max(k, 0), last)


@kernel()
def _harmonic_mean(y, d, slope, inverse_step, centre, yhat, sin, values, slopes):
    """Mean of delta-r (and of its slope) over ``centre + yhat sin(phi)`` at the nodes
    ``sin``, summed pairwise as ``np.mean`` sums."""
    n = sin.size
    for k in range(n):
        v = centre + yhat * sin[k]
        j = cell_checked(y, inverse_step, v)
        values[k] = d[j] + slope[j] * (v - y[j])
        slopes[k] = slope[j]
    return pairwise_sum(values, _FIRST, n) / n, pairwise_sum(slopes, _FIRST, n) / n


@kernel()
def harmonic(y, d, slope, inverse_step, yhat, sin, iterations):
    """Harmonic linearisation (:func:`pipeline.engine.conicity.harmonic_conicity`): the centre where
    the mean of delta-r over ``y_c + yhat sin(phi)`` is zero, by the safeguarded Newton
    iteration that moves all amplitudes together until every one has converged (at most
    ``iterations`` steps), then ``tan = a1 / (2 yhat)``. Returns tan and the centre (NaN
    where the oscillation leaves delta-r or no zero mean exists)."""
    m = yhat.size
    n = sin.size
    values = np.empty(n)
    slopes = np.empty(n)
    lo = np.empty(m)
    hi = np.empty(m)
    centre = np.full(m, np.nan)
    valid = np.zeros(m, np.bool_)
    any_valid = False
    for i in range(m):
        lo[i] = y[0] + yhat[i]
        hi[i] = y[y.size - 1] - yhat[i]
        a_lo = _harmonic_mean(y, d, slope, inverse_step, lo[i], yhat[i], sin, values,
                              slopes)[0]
        a_hi = _harmonic_mean(y, d, slope, inverse_step, hi[i], yhat[i], sin, values,
                              slopes)[0]
        valid[i] = lo[i] < hi[i] and a_lo <= 0 and a_hi >= 0
        if valid[i]:
            centre[i] = 0.5 * (lo[i] + hi[i])
            any_valid = True
    for _ in range(iterations):
        if not any_valid:
            break
        all_done = True
        for i in range(m):
            if not valid[i]:
                continue
            a0, mean_slope = _harmonic_mean(y, d, slope, inverse_step, centre[i], yhat[i],
                                            sin, values, slopes)
            if a0 < 0:
                lo[i] = centre[i]
            else:
                hi[i] = centre[i]
            newton = centre[i] - a0 / mean_slope
            step = newton if (newton >= lo[i] and newton <= hi[i]) else 0.5 * (lo[i] + hi[i])
            if not (abs(step - centre[i]) < 1e-9 or abs(a0) < 1e-12):
                all_done = False
            centre[i] = step
        if all_done:
            break
    tan = np.full(m, np.nan)
    for i in range(m):
        c = centre[i] if valid[i] else 0.0
        for k in range(n):
            v = c + yhat[i] * sin[k]
            j = cell_checked(y, inverse_step, v)
            values[k] = (d[j] + slope[j] * (v - y[j])) * sin[k]
        a1 = 2 * (pairwise_sum(values, _FIRST, n) / n)
        if valid[i]:
            tan[i] = a1 / (2 * yhat[i])
    return tan, centre


@kernel()
def regression_nodes(y, d, slope, inverse_step, y_min, y_max, cos, zero_points, flat_mm):
    """The nodes and delta-r of the regression over each [y_min, y_max]
    (``y = m - h cos(theta)``, the cells as :func:`cell_checked`), and the middle of where
    delta-r changes sign between them, sampled at ``zero_points`` points as ``np.linspace``
    places them (the middle of the oscillation where it does not change sign). NaN rows
    where y_min is NaN."""
    m = y_min.size
    n = cos.size
    nodes = np.full((m, n), np.nan)
    values = np.full((m, n), np.nan)
    zero = np.full(m, np.nan)
    div = zero_points - 1
    for i in range(m):
        a, b = y_min[i], y_max[i]
        if not np.isfinite(a):
            continue
        mid = 0.5 * (a + b)
        half = 0.5 * (b - a)
        for k in range(n):
            v = mid - half * cos[k]
            j = cell_checked(y, inverse_step, v)
            nodes[i, k] = v
            values[i, k] = d[j] + slope[j] * (v - y[j])
        delta = b - a
        step = delta / div
        last_negative = -np.inf
        first_positive = np.inf
        neg = pos = False
        for k in range(zero_points):
            if k == div:
                v = b
            elif step == 0:
                v = k / div * delta + a
            else:
                v = k * step + a
            j = cell_checked(y, inverse_step, v)
            dr = d[j] + slope[j] * (v - y[j])
            if dr < -flat_mm and (not neg or v > last_negative):
                last_negative = v
                neg = True
            if dr > flat_mm and (not pos or v < first_positive):
                first_positive = v
                pos = True
        zero[i] = 0.5 * (a + b) if not (neg and pos) else 0.5 * (last_negative + first_positive)
    return nodes, values, zero
