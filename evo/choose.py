"""Choosing a heading outside the union of absolute cones (EAVOs), on A's speed circle.

Frame: paper frame, radians CCW from +x. A flies at a fixed speed ``s``; a heading ``psi`` is
blocked by intruder j when the velocity ``s (cos psi, sin psi)`` lies in ``EAVO_j`` (apex
``v_Bj``, edges ``right_j``/``left_j``). Each cone blocks at most two arcs of the speed circle
(two when its apex lies outside the circle). Everything below works in *offsets* from A's
current heading, so the turn-rate reach is the plain interval ``[-phi*tau, +phi*tau]``:
negative offsets are clockwise (right) turns, positive ones counter-clockwise (left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evo import kernels
from evo.angles import TWO_PI, wrap_pi

#: Up to this many rows plain Python beats numpy's per-call overhead (~3 us a call here).
SMALL = 12
#: Arcs closer than this (rad) are joined: split arcs meet again only up to rounding.
_JOIN = 1e-9


@dataclass(frozen=True, slots=True)
class Blocked:
    """Disjoint blocked offset intervals ``[lo, hi]`` (rad), sorted; ``full``: no free heading.

    After the seam at +-pi is merged an interval may reach below -pi; offsets are angles, so an
    interval ``[lo, hi]`` also blocks ``[lo + 2k pi, hi + 2k pi]``.
    """

    intervals: tuple[tuple[float, float], ...]
    full: bool = False

    def contains(self, offset: float) -> bool:
        """True if heading offset ``offset`` (rad) is blocked."""
        if self.full:
            return True
        x = offset if -math.pi <= offset < math.pi else wrap_pi(offset)  # no rounding if wrapped
        return any(lo < y < hi for lo, hi in self.intervals for y in (x, x - TWO_PI, x + TWO_PI))

    def exits(self, offset: float = 0.0) -> tuple[float, float] | None:
        """``(cw_exit, ccw_exit)``: the free offsets nearest ``offset`` turning each way, i.e.
        the ends of the blocked interval that holds it; None if ``offset`` is free or all is
        blocked."""
        if self.full:
            return None
        x = offset if -math.pi <= offset < math.pi else wrap_pi(offset)
        for lo, hi in self.intervals:
            for y in (x, x - TWO_PI, x + TWO_PI):
                if lo < y < hi:  # report the ends on the same turn as ``offset`` itself
                    return lo + (offset - y), hi + (offset - y)
        return None


def speed_circle_arcs(apex: np.ndarray, right: np.ndarray, left: np.ndarray,
                      inside: np.ndarray, speed_m_s: float):
    """Arcs of headings blocked by each absolute cone: arrays ``(start_rad, width_rad, row)``.

    ``apex`` (N, 2) are the apexes ``v_Bj`` (m/s); ``right``/``left`` the edge directions;
    ``inside`` rows block the whole circle (width 2 pi). ``speed_m_s`` > 0.

    Closed form: for a cone narrower than pi, ``s u(psi) - a`` lies in it iff
    ``sin(psi - right) > cross(e_r, a)/s`` and ``sin(left - psi) > cross(a, e_l)/s``; each is one
    arc of the circle (or all, or none), and the blocked set is their intersection (<= 2 arcs).
    """
    if len(right) <= SMALL:
        return _arcs_py(apex, right, left, inside, float(speed_m_s))
    a = np.asarray(apex, float).reshape(-1, 2)
    right = np.asarray(right, float)
    left = np.asarray(left, float)
    inside = np.asarray(inside, bool)
    s = float(speed_m_s)
    ins = inside | np.isnan(right)
    r0, l0 = np.where(ins, 0.0, right), np.where(ins, 0.0, left)
    k_r = (np.cos(r0) * a[:, 1] - np.sin(r0) * a[:, 0]) / s
    k_l = (a[:, 0] * np.sin(l0) - a[:, 1] * np.cos(l0)) / s
    as_r, as_l = np.arcsin(np.clip(k_r, -1.0, 1.0)), np.arcsin(np.clip(k_l, -1.0, 1.0))
    st_a, w_a = r0 + as_r, np.where(k_r <= -1.0, TWO_PI, math.pi - 2.0 * as_r)
    st_b, w_b = l0 - math.pi + as_l, np.where(k_l <= -1.0, TWO_PI, math.pi - 2.0 * as_l)
    d = np.mod(st_b - st_a, TWO_PI)
    hi1 = np.minimum(w_a, d + w_b)            # [0, w_a] with [d, d + w_b]
    hi2 = np.minimum(w_a, d - TWO_PI + w_b)   # [0, w_a] with [d - 2 pi, d - 2 pi + w_b]
    rows = np.arange(a.shape[0])
    ok1 = (hi1 > d) & ~ins
    ok2 = (hi2 > 0.0) & ~ins
    starts = np.concatenate((st_a[ok1] + d[ok1], st_a[ok2], np.zeros(int(ins.sum()))))
    widths = np.concatenate((hi1[ok1] - d[ok1], hi2[ok2], np.full(int(ins.sum()), TWO_PI)))
    owner = np.concatenate((rows[ok1], rows[ok2], rows[ins]))
    return starts, widths, owner


def _arc_of(k: float, start: float) -> tuple[float, float]:
    """``{x : sin(x - start) > k}`` as (start, width); width 2 pi for all, 0 for none."""
    if k <= -1.0:
        return start, TWO_PI
    if k >= 1.0:
        return start, 0.0
    a = math.asin(k)
    return start + a, math.pi - 2.0 * a


def _arcs_py(apex, right, left, inside, s: float):
    """:func:`speed_circle_arcs` in plain Python for a few rows (same closed form)."""
    starts, widths, owner = [], [], []
    cols = [x if isinstance(x, list) else np.asarray(x).tolist()
            for x in (apex, right, left, inside)]
    for j, ((ax, ay), r, lf, ins) in enumerate(zip(*cols, strict=True)):
        if ins or r != r:  # inside (NaN edges): the whole circle
            starts.append(0.0), widths.append(TWO_PI), owner.append(j)
            continue
        st_a, w_a = _arc_of((math.cos(r) * ay - math.sin(r) * ax) / s, r)
        st_b, w_b = _arc_of((ax * math.sin(lf) - ay * math.cos(lf)) / s, lf - math.pi)
        d = (st_b - st_a) % TWO_PI
        for lo, hi in ((d, min(w_a, d + w_b)), (0.0, min(w_a, d - TWO_PI + w_b))):
            if hi > lo:
                starts.append(st_a + lo), widths.append(hi - lo), owner.append(j)
    return starts, widths, owner


def blocked_union(arcs, heading_rad: float, margin_rad: float) -> Blocked:
    """Union of the arcs ``(starts, widths, rows)`` as offsets from ``heading_rad``, each widened
    by ``margin_rad`` a side."""
    if len(arcs[0]) <= 4 * SMALL:
        return _union_py(arcs[0], arcs[1], heading_rad, margin_rad)
    starts, widths = np.asarray(arcs[0], float), np.asarray(arcs[1], float)
    w = widths + 2.0 * margin_rad
    if w.size == 0:
        return Blocked(())
    if np.any(w >= TWO_PI):
        return Blocked((), full=True)
    lo = np.mod(starts - margin_rad - heading_rad + math.pi, TWO_PI) - math.pi
    hi = lo + w
    seam = hi > math.pi  # split at the seam
    lo = np.concatenate((lo, np.full(int(seam.sum()), -math.pi)))
    hi = np.concatenate((np.minimum(hi, math.pi), hi[seam] - TWO_PI))
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    start = np.concatenate(([True], lo[1:] > reach[:-1] + _JOIN))
    g_lo = lo[start]
    g_hi = np.maximum.reduceat(hi, np.flatnonzero(start))
    return _closed([[x, y] for x, y in zip(g_lo.tolist(), g_hi.tolist(), strict=True)])


def blocked_compiled(apex: np.ndarray, right: np.ndarray, left: np.ndarray,
                     active: np.ndarray, speed_m_s: float, heading_rad: float,
                     margin_rad: float) -> Blocked:
    """:func:`speed_circle_arcs` of the ``active`` rows then :func:`blocked_union`, in one
    compiled call (:func:`evo.kernels.blocked_into`); the same intervals (tests check it)."""
    out = np.empty((2 * len(right) + 1, 2))
    k = kernels.blocked_into(apex, right, left, active, float(speed_m_s), float(heading_rad),
                             float(margin_rad), out)
    if k < 0:
        return Blocked((), full=True)
    return Blocked(tuple(map(tuple, out[:k].tolist())))


def _union_py(starts, widths, heading: float, margin: float) -> Blocked:
    spans = []
    for start, width in zip(starts, widths, strict=True):
        w = width + 2.0 * margin
        if w >= TWO_PI:
            return Blocked((), full=True)
        lo = (start - margin - heading + math.pi) % TWO_PI - math.pi
        if lo + w > math.pi:  # crosses the seam: split it
            spans += [(lo, math.pi), (-math.pi, lo + w - TWO_PI)]
        else:
            spans.append((lo, lo + w))
    spans.sort()
    merged: list[list[float]] = []
    for lo, hi in spans:
        if merged and lo <= merged[-1][1] + _JOIN:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return _closed(merged)


def _closed(merged: list[list[float]]) -> Blocked:
    """Join the intervals touching -pi and +pi into one; a full turn is ``full``."""
    if len(merged) > 1 and merged[0][0] <= -math.pi + _JOIN and merged[-1][1] >= math.pi - _JOIN:
        last = merged.pop()
        merged[0][0] = last[0] - TWO_PI
    if len(merged) == 1 and merged[0][1] - merged[0][0] >= TWO_PI - 1e-9:  # rounding slivers
        return Blocked((), full=True)
    return Blocked(tuple((x, y) for x, y in merged))


def free_parts(blocked: Blocked, lo: float, hi: float) -> list[tuple[float, float]]:
    """The free sub-intervals of offsets ``[lo, hi]`` (``hi - lo < 2 pi``)."""
    if blocked.full:
        return []
    cuts = sorted((b_lo + k * TWO_PI, b_hi + k * TWO_PI) for b_lo, b_hi in blocked.intervals
                  for k in (-1, 0, 1) if b_hi + k * TWO_PI > lo and b_lo + k * TWO_PI < hi)
    out, x = [], lo
    for b_lo, b_hi in cuts:
        if b_lo > x:
            out.append((x, b_lo))
        x = max(x, b_hi)
    if x < hi:
        out.append((x, hi))
    return out


def nearest_free(blocked: Blocked, target: float, lo: float, hi: float) -> float | None:
    """The free offset in ``[lo, hi]`` nearest ``target``; None if none is free."""
    best = None
    for f_lo, f_hi in free_parts(blocked, lo, hi):
        x = min(max(target, f_lo), f_hi)
        if best is None or abs(x - target) < abs(best - target):
            best = x
    return best


def pick_side(blocked: Blocked, committed: int, reach_rad: float, target: float,
              hysteresis_rad: float) -> int:
    """Side to leave the cone union by: -1 clockwise (right), +1 counter-clockwise (left).

    A committed side is kept while it has an exit (no chatter between sides). Otherwise the side
    with the free heading nearest the target offset wins, clockwise (the rules of the air and the
    paper's Section 4.3 default) unless the other side is better by more than ``hysteresis_rad``.
    """
    ex = blocked.exits(0.0)
    if ex is None:
        return committed or -1
    if committed:
        return committed
    cost_cw = _side_cost(blocked, ex[0], -1, reach_rad, target)
    cost_ccw = _side_cost(blocked, ex[1], +1, reach_rad, target)
    return +1 if cost_ccw + hysteresis_rad < cost_cw else -1


def _side_cost(blocked: Blocked, exit_off: float, side: int, reach: float, target: float) -> float:
    """Deviation from ``target`` of the best heading reachable now on ``side``; an exit out of
    reach costs more than any reachable one (pi plus the turn still needed)."""
    if abs(exit_off) > reach:
        return math.pi + abs(exit_off)
    lo, hi = (-reach, exit_off) if side < 0 else (exit_off, reach)
    x = nearest_free(blocked, target, lo, hi)
    return abs(exit_off - target) if x is None else abs(x - target)
