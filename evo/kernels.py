"""Compiled kernels for detection: exact cone edges, entry times and reach, all rows in one call.

The same mathematics as :mod:`evo.cones_scalar` (which stays the readable reference, and the
path used when numba is missing), written as loops that numba compiles to machine code. Frame:
paper frame (radians CCW from +x, metres, m/s). ``forms`` (N, K, 3) hold the quadratic forms
``(qxx, qxy, qyy)`` of the K ellipses summed per row (see :mod:`evo.cones_batch`).

Why compiled: a decision is a few Newton iterations per intruder and edge; in Python each costs
microseconds of interpreter overhead, in numpy each is a dozen small-array calls. Compiled, one
intruder's cones and entry time take about 1 us.

Still pure: numbers in, numbers out. numba keeps compiled code in a cache (``__pycache__`` next
to this file, or ``NUMBA_CACHE_DIR``) as Python keeps ``.pyc`` files; where no cache is
writable the kernels compile in memory at first use instead. ``AVAILABLE`` is False when numba
cannot be imported, when the process may not map executable memory (a W^X policy such as
systemd's ``MemoryDenyWriteExecute=yes``), or with ``NUMBA_DISABLE_JIT=1``: callers then use
the Python/numpy paths, the same decisions 3-10x slower; ``WHY_NOT`` says which.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:
    import numba

    AVAILABLE = os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
    WHY_NOT = "" if AVAILABLE else "NUMBA_DISABLE_JIT is set"
except ImportError as exc:
    numba, AVAILABLE, WHY_NOT = None, False, f"numba is not installed ({exc})"
except OSError as exc:
    # llvmlite checks at import that it may map executable memory; a W^X policy (systemd's
    # MemoryDenyWriteExecute=yes, SELinux execmem, prctl PR_SET_MDWE) refuses it.
    numba, AVAILABLE, WHY_NOT = None, False, f"numba cannot JIT here: {exc}"


def _jit(fn):
    if numba is None:
        return fn
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # no writable cache location: compile in memory
        return numba.njit(cache=False, nogil=True)(fn)


_ITER = 50
_TOL = 1e-13
_STOP = 1e-7
_TWO_PI = 2.0 * math.pi
#: As :data:`evo.cones_batch.TINY_DISC` (r^2 of the stand-in disc of an uninflated row).
TINY_DISC = 1e-12


@_jit
def _radii(f):
    r_min = 0.0
    r_max = 0.0
    for k in range(f.shape[0]):
        qxx, qxy, qyy = f[k, 0], f[k, 1], f[k, 2]
        mid = 0.5 * (qxx + qyy)
        rad = math.hypot(0.5 * (qxx - qyy), qxy)
        r_min += math.sqrt(max(mid - rad, 0.0))
        r_max += math.sqrt(mid + rad)
    return r_min, r_max


@_jit
def _gap(f, d, beta, sigma, alpha):
    """``f(alpha) = d sin(alpha) - h(m(beta + sigma alpha))`` and its derivative."""
    psi = beta + sigma * alpha
    s = math.sin(psi)
    c = math.cos(psi)
    ss, cc, sc = s * s, c * c, s * c
    h = 0.0
    dh = 0.0
    for k in range(f.shape[0]):
        qxx, qxy, qyy = f[k, 0], f[k, 1], f[k, 2]
        hk = math.sqrt(qxx * ss - 2.0 * qxy * sc + qyy * cc)
        h += hk
        dh += (qxx * sc + qxy * (ss - cc) - qyy * sc) / hk
    return d * math.sin(alpha) - h, d * math.cos(alpha) - sigma * dh


@_jit
def _bracket(f, d, beta, sigma, r_max):
    if d > r_max * (1.0 + 1e-9):
        return math.asin(r_max / d)
    if _gap(f, d, beta, sigma, 0.5 * math.pi)[0] > 0.0:
        return 0.5 * math.pi
    for i in range(1, 65):  # within the domains' reach: coarse scan for a positive gap
        a = math.pi * i / 65.0
        if _gap(f, d, beta, sigma, a)[0] > 0.0:
            return a
    return math.nan


@_jit
def _first_root(f, d, beta, sigma, hi):
    lo = 0.0
    x = hi
    for _ in range(_ITER):
        fx, dfx = _gap(f, d, beta, sigma, x)
        if fx > 0.0:
            hi = x
        else:
            lo = x
        step = fx / dfx if dfx != 0.0 else math.inf
        if abs(step) < _STOP:
            return x - step
        x_new = x - step
        if not (lo < x_new < hi):
            x_new = 0.5 * (lo + hi)
        if hi - lo < _TOL:
            return x_new
        x = x_new
    return x


@_jit
def _edges(cx, cy, f):
    """``(right, left)`` edges of one relative cone; NaN, NaN when the origin is inside."""
    d = math.hypot(cx, cy)
    r_min, r_max = _radii(f)
    if d <= r_min:
        return math.nan, math.nan
    beta = math.atan2(cy, cx)
    hi = _bracket(f, d, beta, -1.0, r_max)
    if hi != hi:
        return math.nan, math.nan
    right = beta - _first_root(f, d, beta, -1.0, hi)
    hi = _bracket(f, d, beta, 1.0, r_max)
    if hi != hi:
        return math.nan, math.nan
    return right, beta + _first_root(f, d, beta, 1.0, hi)


@_jit
def _entry_derivs(cx, cy, ux, uy, px, py, s, f):
    mx, my = ux + s * px, uy + s * py
    g1 = cx * px + cy * py
    g2 = 0.0
    for k in range(f.shape[0]):
        qxx, qxy, qyy = f[k, 0], f[k, 1], f[k, 2]
        hk = math.sqrt(qxx * mx * mx + 2.0 * qxy * mx * my + qyy * my * my)
        qpm = qxx * px * mx + qxy * (px * my + py * mx) + qyy * py * my
        qpp = qxx * px * px + 2.0 * qxy * px * py + qyy * py * py
        g1 -= qpm / hk
        g2 -= (qpp - qpm * qpm / (hk * hk)) / hk
    return g1, g2


@_jit
def _entry_time(cx, cy, wx, wy, f):
    """Entry time (s) of relative velocity ``w`` into ``c + S``; precondition: ``w`` hits it."""
    speed = math.hypot(wx, wy)
    ux, uy = wx / speed, wy / speed
    px, py = -uy, ux
    d = math.hypot(cx, cy)
    th = math.atan2((cx * px + cy * py) / d, max((cx * ux + cy * uy) / d, 1e-3))
    lo, hi = -0.5 * math.pi, 0.5 * math.pi
    for _ in range(_ITER):
        s = math.tan(th)
        g1, g2 = _entry_derivs(cx, cy, ux, uy, px, py, s, f)
        if g1 > 0.0:
            lo = th
        else:
            hi = th
        th_new = math.atan(s - g1 / min(g2, -1e-300))
        if abs(th_new - th) < 1e-12 or hi - lo < 1e-12:
            th = th_new
            break
        th = th_new if lo < th_new < hi else 0.5 * (lo + hi)
    s = math.tan(th)
    mx, my = ux + s * px, uy + s * py
    g = cx * mx + cy * my
    for k in range(f.shape[0]):
        qxx, qxy, qyy = f[k, 0], f[k, 1], f[k, 2]
        g -= math.sqrt(qxx * mx * mx + 2.0 * qxy * mx * my + qyy * my * my)
    return max(g, 0.0) / speed


@_jit
def _entry_if_hit(cx, cy, wx, wy, right, left, f):
    """0 inside (NaN edges), inf when ``w`` is zero or outside the cone, else the entry time."""
    if right != right:
        return 0.0
    if wx == 0.0 and wy == 0.0:
        return math.inf
    off = (math.atan2(wy, wx) - right) % _TWO_PI
    if 0.0 < off < left - right:
        return _entry_time(cx, cy, wx, wy, f)
    return math.inf


@_jit
def detect_into(raw, own, horizon_s, margin, center, apex, forms, real, flags, v_own, blk):
    """Everything detection needs, per intruder, in one call, written into the given arrays
    (a compiled call is cheapest with no arrays to return).

    In: ``raw`` (N, 7): x_m, y_m, heading_rad, speed_m_s, a_m, b_m, inflation_m of each
    intruder; ``own`` (6,) the same first six values of the own-ship (domains along headings).
    Out: ``center`` (N, 2) = p_B - p_A; ``apex`` (N, 2) = v_B; ``forms`` (N, K, 3) the forms of
    A's domain, B's domain and, when K = 3, the inflation disc (``TINY_DISC`` where a row has
    none); ``real`` (5, N): right, left, entry_s (at A's current velocity), reach_s (a lower
    bound on the time until the domains can touch, whatever A's heading), range_m; ``flags``
    (4, N): inside, conflict (entry within ``horizon_s``), closing, active (conflict, inside
    or reach within the horizon); ``v_own`` (2,) A's velocity; ``blk`` (2 N + 1, 2) and the
    return value: the blocked heading offsets at A's heading and speed with ``margin`` a side
    (see :func:`blocked_into`).
    """
    inflate = forms.shape[1] == 3
    ox, oy, own_speed = own[0], own[1], own[3]
    c, s = math.cos(own[2]), math.sin(own[2])
    a2, b2 = own[4] * own[4], own[5] * own[5]
    fa0, fa1, fa2 = a2 * c * c + b2 * s * s, (a2 - b2) * c * s, a2 * s * s + b2 * c * c
    vax, vay = own_speed * c, own_speed * s
    v_own[0], v_own[1] = vax, vay
    for j in range(raw.shape[0]):
        cx, cy = raw[j, 0] - ox, raw[j, 1] - oy
        cb, sb = math.cos(raw[j, 2]), math.sin(raw[j, 2])
        bx, by = raw[j, 3] * cb, raw[j, 3] * sb
        center[j, 0], center[j, 1] = cx, cy
        apex[j, 0], apex[j, 1] = bx, by
        forms[j, 0, 0], forms[j, 0, 1], forms[j, 0, 2] = fa0, fa1, fa2
        a2, b2 = raw[j, 4] * raw[j, 4], raw[j, 5] * raw[j, 5]
        forms[j, 1, 0] = a2 * cb * cb + b2 * sb * sb
        forms[j, 1, 1] = (a2 - b2) * cb * sb
        forms[j, 1, 2] = a2 * sb * sb + b2 * cb * cb
        if inflate:
            r2 = max(raw[j, 6] * raw[j, 6], TINY_DISC)
            forms[j, 2, 0], forms[j, 2, 1], forms[j, 2, 2] = r2, 0.0, r2
        f = forms[j]
        r, lf = _edges(cx, cy, f)
        wx, wy = vax - bx, vay - by
        rng = math.hypot(cx, cy)
        entry = _entry_if_hit(cx, cy, wx, wy, r, lf, f)
        reach = max(rng - _radii(f)[1], 0.0) / (own_speed + math.hypot(bx, by))
        real[0, j] = r
        real[1, j] = lf
        real[2, j] = entry
        real[3, j] = reach
        real[4, j] = rng
        inside = r != r
        conflict = entry <= horizon_s and entry != math.inf
        flags[0, j] = inside
        flags[1, j] = conflict
        flags[2, j] = cx * wx + cy * wy > 0.0
        flags[3, j] = conflict or inside or reach <= horizon_s
    return _union_into(apex, real[0], real[1], flags[3], own_speed, own[2], margin, blk)


@_jit
def least_entry(center, apex, forms, right, left, rows, headings, speed, out):
    """``out[i]`` = least entry time over ``rows`` for A flying ``headings[i]`` at ``speed``."""
    for i in range(headings.shape[0]):
        vax, vay = speed * math.cos(headings[i]), speed * math.sin(headings[i])
        best = math.inf
        for r in rows:
            t = _entry_if_hit(center[r, 0], center[r, 1], vax - apex[r, 0], vay - apex[r, 1],
                              right[r], left[r], forms[r])
            if t < best:
                best = t
        out[i] = best


@_jit
def turned_clear(center, apex, forms, heading, speed, own_a, own_b, horizon_s):
    """After A turns to ``heading`` (its domain turning with it), is every row still clear:
    no domain overlap and no entry within ``horizon_s`` at A's new velocity? Row 0 of each
    row's forms is A's domain; the others (the intruder's, an inflation disc) do not turn."""
    c, s = math.cos(heading), math.sin(heading)
    a2, b2 = own_a * own_a, own_b * own_b
    vax, vay = speed * c, speed * s
    f = np.empty((forms.shape[1], 3))
    for j in range(center.shape[0]):
        f[:, :] = forms[j]
        f[0, 0], f[0, 1], f[0, 2] = a2 * c * c + b2 * s * s, (a2 - b2) * c * s, \
            a2 * s * s + b2 * c * c
        cx, cy = center[j, 0], center[j, 1]
        r, lf = _edges(cx, cy, f)
        if r != r:
            return False
        t = _entry_if_hit(cx, cy, vax - apex[j, 0], vay - apex[j, 1], r, lf, f)
        if t <= horizon_s and t != math.inf:
            return False
    return True


#: As :data:`evo.choose._JOIN`: arcs closer than this (rad) are joined.
_JOIN = 1e-9


@_jit
def _wrap(x):
    return (x + math.pi) % _TWO_PI - math.pi


@_jit
def blocked_into(apex, right, left, active, speed, heading, margin, out):
    """The union of the heading arcs blocked by the ``active`` cones at ``speed``, as offsets
    from ``heading``, each arc widened by ``margin`` a side (as :func:`evo.choose._arcs_py`
    then :func:`evo.choose._union_py`). Writes the sorted disjoint intervals into ``out``
    (>= 2 N + 1 rows, 2 columns) and returns their count, or -1 when every heading is blocked.
    NaN edges (inside) block the whole circle."""
    return _union_into(apex, right, left, active, speed, heading, margin, out)


@_jit
def _union_into(apex, right, left, active, speed, heading, margin, out):
    n = right.shape[0]
    lo = np.empty(4 * n + 1)
    hi = np.empty(4 * n + 1)
    m = 0
    for j in range(n):
        if not active[j]:
            continue
        r, lf = right[j], left[j]
        if r != r:
            return -1
        ax, ay = apex[j, 0], apex[j, 1]
        # {psi : sin(psi - r) > k_r} and {psi : sin(lf - psi) > k_l}: one arc each
        k = (math.cos(r) * ay - math.sin(r) * ax) / speed
        if k <= -1.0:
            st_a, w_a = r, _TWO_PI
        elif k >= 1.0:
            st_a, w_a = r, 0.0
        else:
            a = math.asin(k)
            st_a, w_a = r + a, math.pi - 2.0 * a
        k = (ax * math.sin(lf) - ay * math.cos(lf)) / speed
        if k <= -1.0:
            st_b, w_b = lf - math.pi, _TWO_PI
        elif k >= 1.0:
            st_b, w_b = lf - math.pi, 0.0
        else:
            a = math.asin(k)
            st_b, w_b = lf - math.pi + a, math.pi - 2.0 * a
        d = (st_b - st_a) % _TWO_PI
        for part in range(2):
            if part == 0:
                a0, a1 = d, min(w_a, d + w_b)
            else:
                a0, a1 = 0.0, min(w_a, d - _TWO_PI + w_b)
            if a1 > a0:
                w = a1 - a0 + 2.0 * margin
                if w >= _TWO_PI:
                    return -1
                x = (st_a + a0 - margin - heading + math.pi) % _TWO_PI - math.pi
                if x + w > math.pi:  # crosses the seam: split it
                    lo[m], hi[m] = x, math.pi
                    lo[m + 1], hi[m + 1] = -math.pi, x + w - _TWO_PI
                    m += 2
                else:
                    lo[m], hi[m] = x, x + w
                    m += 1
    if m == 0:
        return 0
    order = np.argsort(lo[:m], kind="mergesort")
    k = 0
    for i in order:
        if k > 0 and lo[i] <= out[k - 1, 1] + _JOIN:
            out[k - 1, 1] = max(out[k - 1, 1], hi[i])
        else:
            out[k, 0], out[k, 1] = lo[i], hi[i]
            k += 1
    if k > 1 and out[0, 0] <= -math.pi + _JOIN and out[k - 1, 1] >= math.pi - _JOIN:
        out[0, 0] = out[k - 1, 0] - _TWO_PI  # join the intervals touching -pi and +pi
        k -= 1
    if k == 1 and out[0, 1] - out[0, 0] >= _TWO_PI - 1e-9:  # rounding slivers
        return -1
    return k


def warm_up() -> None:
    """Compile (or load from the cache) every kernel now rather than at the first decision."""
    if not AVAILABLE:
        return
    c = np.array([[300.0, 20.0]])
    a = np.array([[-10.0, 0.0]])
    f = np.array([[[400.0, 0.0, 100.0], [400.0, 0.0, 100.0]]])
    raw = np.array([[300.0, 20.0, math.pi, 10.0, 20.0, 10.0, 0.0]])
    for k in (2, 3):
        detect_into(raw, raw[0, :6], math.inf, 0.01, np.empty((1, 2)), np.empty((1, 2)),
                    np.empty((1, k, 3)), np.empty((5, 1)), np.empty((4, 1), np.bool_),
                    np.empty(2), np.empty((3, 2)))
    r, lf = np.array([-0.1]), np.array([0.1])
    least_entry(c, a, f, r, lf, np.array([0], np.int64), np.array([0.0]), 20.0, np.empty(1))
    blocked_into(a, r, lf, np.array([True]), 20.0, 0.0, 0.01, np.empty((3, 2)))
    turned_clear(c, a, f, 0.1, 20.0, 20.0, 10.0, math.inf)
