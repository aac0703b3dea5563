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

from evo.angles import TWO_PI, wrap_pi
from evo.cones_batch import SCALAR_MAX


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
        x = wrap_pi(offset)
        return any(lo < y < hi for lo, hi in self.intervals for y in (x, x - TWO_PI, x + TWO_PI))

    def exits(self, offset: float = 0.0) -> tuple[float, float] | None:
        """``(cw_exit, ccw_exit)``: the free offsets nearest ``offset`` turning each way, i.e.
        the ends of the blocked interval that holds it; None if ``offset`` is free or all is
        blocked."""
        if self.full:
            return None
        x = wrap_pi(offset)
        for lo, hi in self.intervals:
            for y in (x, x - TWO_PI, x + TWO_PI):
                if lo < y < hi:  # report the ends on the same turn as ``offset`` itself
                    return lo + (offset - y), hi + (offset - y)
        return None


def speed_circle_arcs(apex: np.ndarray, right: np.ndarray, left: np.ndarray,
                      inside: np.ndarray, speed_m_s: float) -> list[tuple[float, float, int]]:
    """Arcs ``(start_rad, width_rad, row)`` of headings blocked by each absolute cone.

    ``apex`` (N, 2) are the apexes ``v_Bj`` (m/s); ``right``/``left`` the edge directions;
    ``inside`` rows block the whole circle (width 2 pi). ``speed_m_s`` > 0.
    """
    a = np.asarray(apex, float).reshape(-1, 2)
    if a.shape[0] <= SCALAR_MAX:
        out: list[tuple[float, float, int]] = []
        for j in range(a.shape[0]):
            out.extend(_arcs_row(float(a[j, 0]), float(a[j, 1]), float(right[j]), float(left[j]),
                                 bool(inside[j]), speed_m_s, j))
        return out
    return _arcs_np(a, right, left, inside, speed_m_s)


def _in_cone(px: float, py: float, right: float, width: float) -> bool:
    if px == 0.0 and py == 0.0:
        return False
    off = (math.atan2(py, px) - right) % TWO_PI
    return 0.0 < off < width


def _ray_hits(ax: float, ay: float, psi: float, s: float) -> list[float]:
    """Headings where the ray ``apex + t (cos psi, sin psi)``, t >= 0, meets ``|v| = s``."""
    ex, ey = math.cos(psi), math.sin(psi)
    proj = ax * ex + ay * ey
    disc = proj * proj - (ax * ax + ay * ay) + s * s
    if disc < 0.0:
        return []
    root = math.sqrt(disc)
    return [math.atan2(ay + t * ey, ax + t * ex) for t in (-proj - root, -proj + root) if t >= 0.0]


def _arcs_row(ax, ay, right, left, inside, s, j):
    if inside:
        return [(0.0, TWO_PI, j)]
    width = left - right
    cross = sorted(_ray_hits(ax, ay, right, s) + _ray_hits(ax, ay, left, s))
    if not cross:
        blocked = _in_cone(s - ax, -ay, right, width)
        return [(0.0, TWO_PI, j)] if blocked else []
    out = []
    for k, start in enumerate(cross):
        w = (cross[(k + 1) % len(cross)] - start) % TWO_PI
        mid = start + 0.5 * w
        if w > 0.0 and _in_cone(s * math.cos(mid) - ax, s * math.sin(mid) - ay, right, width):
            out.append((start, w, j))
    return out


def _arcs_np(a, right, left, inside, s):
    n = a.shape[0]
    hits = np.full((n, 4), np.nan)
    for k, psi in enumerate((right, left)):
        ex, ey = np.cos(psi), np.sin(psi)
        proj = a[:, 0] * ex + a[:, 1] * ey
        disc = proj * proj - (a * a).sum(1) + s * s
        root = np.sqrt(np.maximum(disc, 0.0))
        for m, t in enumerate((-proj - root, -proj + root)):
            ok = (disc >= 0.0) & (t >= 0.0) & ~inside
            hx, hy = a[:, 0] + t * ex, a[:, 1] + t * ey
            hits[:, 2 * k + m] = np.where(ok, np.arctan2(hy, hx), np.nan)
    hits = np.sort(hits, axis=1)
    cnt = np.sum(~np.isnan(hits), axis=1)
    width_c = left - right
    out: list[tuple[float, float, int]] = []
    for k in range(4):
        nxt = np.take_along_axis(hits, ((k + 1) % np.maximum(cnt, 1))[:, None], 1)[:, 0]
        start = hits[:, k]
        w = np.mod(nxt - start, TWO_PI)
        mid = start + 0.5 * w
        off = np.mod(np.arctan2(s * np.sin(mid) - a[:, 1], s * np.cos(mid) - a[:, 0]) - right,
                     TWO_PI)
        blk = (k < cnt) & (w > 0.0) & (off > 0.0) & (off < width_c)
        out.extend(zip(start[blk].tolist(), w[blk].tolist(), np.flatnonzero(blk).tolist(),
                       strict=True))
    none = (cnt == 0) & ~inside
    off0 = np.mod(np.arctan2(-a[:, 1], s - a[:, 0]) - right, TWO_PI)
    full = inside | (none & (off0 > 0.0) & (off0 < width_c))
    out.extend((0.0, TWO_PI, int(j)) for j in np.flatnonzero(full))
    return out


def blocked_union(arcs: list[tuple[float, float, int]], heading_rad: float,
                  margin_rad: float) -> Blocked:
    """Union of the arcs as offsets from ``heading_rad``, each widened by ``margin_rad`` a side."""
    spans = []
    for start, width, _ in arcs:
        w = width + 2.0 * margin_rad
        if w >= TWO_PI:
            return Blocked((), full=True)
        lo = wrap_pi(start - margin_rad - heading_rad)
        if lo + w > math.pi:  # crosses the seam: split it
            spans += [(lo, math.pi), (-math.pi, lo + w - TWO_PI)]
        else:
            spans.append((lo, lo + w))
    spans.sort()
    merged: list[list[float]] = []
    for lo, hi in spans:
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    if len(merged) > 1 and merged[0][0] <= -math.pi and merged[-1][1] >= math.pi:
        last = merged.pop()
        merged[0][0] = last[0] - TWO_PI
    if len(merged) == 1 and merged[0][1] - merged[0][0] >= TWO_PI:
        return Blocked((), full=True)
    return Blocked(tuple((lo, hi) for lo, hi in merged))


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
