"""ESCAPE: A's domain already overlaps some intruder's; choose the heading that gets out best.

Frame: paper frame (x east-like, y north-like, headings CCW from +x, radians, metres, m/s).
Pure numpy, no I/O; one vectorised pass over (candidate heading, time, intruder).

Why not simply "straight away from the deepest overlap's centre" (the ``-n*`` rule): a faster
intruder overtaking from behind follows A along that direction, and other intruders may lie
there. Instead every candidate heading is *flown out*: A turns at ``cfg.turn_rate_rad_s`` (the
per-decision limit ``phi*tau`` repeated) onto the candidate, then flies straight at its speed;
every active intruder flies straight at its velocity, over a look-ahead of
``min(cfg.horizon_s, LOOKAHEAD_S)``. A's domain turns with A in the default
``Orientation.VELOCITY`` (its form is rebuilt along the path); otherwise the detection's forms
are kept.

Per candidate k, time t and intruder j the *normalised gap* is
``g = |c| / h(c/|c|) - 1``, ``c`` = centre offset, ``h`` = support of the Minkowski sum of the
domains (+ inflation) in the centre direction: ``g = 0`` when the domains touch along the line
of centres, ``g = -1`` when the centres coincide. It is a lower bound on the exact gap divided
by the sum's reach (exact for circles), so never optimistic, and it puts a 2000 ft manned
volume and a small UAS volume on one scale: the fraction of that domain penetrated. The depth
is ``d = max(0, MARGIN - g)``: counted from 5 % outside each domain sum, so that a heading that
clears another domain is preferred to one that merely grazes it.

The cost of a candidate is ``P + DEPTH_TIME_WEIGHT * I``:

- **peak depth** ``P = max_{t,j} d`` over every active intruder: how deep any overlap gets in
  the look-ahead, the current one (which cannot be undone at once) or a new one. Against a
  faster overtaker the peak is its closest passing, so this is the heading across its track
  that makes it pass widest (about 60 degrees off its track from behind, not 90: keeping some
  speed along it buys time to move across); for an intruder A can outrun, every heading that
  stops it getting deeper ties at the current depth. It is the safety term, hence the max:
  the worst fraction of any required separation lost, whichever intruder it is.
- **depth over time** ``I = mean_t sum_j d`` (trapezoid over the look-ahead): how long and how
  deep all overlaps last, summed over intruders: getting out soonest, and not creating a new
  overlap (or only a short, late one). Weighted ``0.1``: a whole look-ahead spent at depth
  ``d`` counts as a tenth of reaching ``d``, so it breaks ties of ``P`` and trades only a
  little peak for a much shorter or rarer overlap.

Candidates within ``SIDE_TOL`` of the least cost are near-ties: among them the committed side
(``memory.side``; holding the heading counts as either side) is kept, so the decision does not
flip side between ticks; then the least cost, the smaller turn, clockwise. The cost is one
number re-evaluated each tick from the new state (no tolerance bands chained lexicographically,
which would let each tick drift a band further). The command is the first ``phi*tau`` of the
turn toward the chosen heading. Cost: ~0.5 ms for 5 intruders (46 headings x 41 times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from evo.angles import TWO_PI
from evo.orientation import Orientation

#: Look-ahead cap (s) when the cones are unbounded or longer.
LOOKAHEAD_S = 60.0
#: Candidate headings: an absolute grid (stable between ticks as A turns) of this many.
N_HEADINGS = 36
#: Headings further than this from A's heading are also tried turning the long way round.
BOTH_WAYS_RAD = 0.75 * math.pi
#: Depths are counted from this fraction of each domain sum outside it (module docstring).
MARGIN = 0.05
#: Weight of the depth over time against the peak depth in the cost.
DEPTH_TIME_WEIGHT = 0.1
#: Costs within this of the best count as near-ties: the committed side is kept.
SIDE_TOL = 0.02


@dataclass(frozen=True, slots=True)
class EscapeChoice:
    """``offset_rad``: this tick's turn (within ``+-phi*tau``); ``target_rad``: the whole turn
    toward the chosen heading; ``peak``/``depth_time``: its scores (see the module docstring)."""

    offset_rad: float
    target_rad: float
    peak: float
    depth_time: float


@lru_cache(maxsize=8)
def _time_grid(lookahead_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample times (fine while A turns, coarser later) and trapezoid weights summing to 1."""
    t = np.concatenate((np.arange(0.0, 4.0, 0.5), np.arange(4.0, 20.0, 1.0),
                        np.arange(20.0, LOOKAHEAD_S + 1e-9, 2.5)))
    t = np.unique(np.append(t[t < lookahead_s], lookahead_s))
    w = np.ones(1)
    if t.size > 1:
        dt = np.diff(t)
        w = np.zeros_like(t)
        w[:-1] += 0.5 * dt
        w[1:] += 0.5 * dt
        w = w / w.sum()
    t.setflags(write=False)
    w.setflags(write=False)
    return t, w


def _candidates(heading: float) -> np.ndarray:
    """Signed turn offsets: 0 (hold the heading), the absolute grid by the shorter turn, and
    the far ones also the long way round."""
    grid = np.arange(N_HEADINGS) * (TWO_PI / N_HEADINGS)
    x = np.mod(grid - heading + math.pi, TWO_PI) - math.pi
    x = x[np.abs(x) > 1e-9]
    far = x[np.abs(x) > BOTH_WAYS_RAD]
    return np.concatenate(([0.0], x, far - np.copysign(TWO_PI, far)))


def depths(snap, det, cfg, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Peak depth ``P`` and depth over time ``I`` (module docstring) for each turn offset."""
    own = snap.own
    h0, speed, rate = own.heading_rad, own.speed_m_s, cfg.turn_rate_rad_s
    rows = np.flatnonzero(det.active | det.inside)
    x = np.asarray(offsets, float)
    if rows.size == 0:
        return np.zeros(x.size), np.zeros(x.size)
    horizon = cfg.horizon_s if math.isfinite(cfg.horizon_s) else LOOKAHEAD_S
    t, wt = _time_grid(float(min(horizon, LOOKAHEAD_S)))
    # A's path, (K, T): turning at ``rate`` toward h0 + x, then straight. Its heading is
    # h0 + sig*rate*t while turning, else h0 + x: sines and cosines from those few values.
    sig = np.sign(x)[:, None]
    turning = t[None, :] * rate < np.abs(x)[:, None]
    tau = np.where(turning, t[None, :], (np.abs(x) / rate)[:, None])   # time spent turning
    fin = h0 + x
    swing = h0 + rate * np.concatenate((-t, t))
    c_sw, s_sw, c_fin, s_fin = np.cos(swing), np.sin(swing), np.cos(fin), np.sin(fin)
    i_sw = np.arange(t.size)[None, :] + np.where(sig > 0, t.size, 0)
    co = np.where(turning, c_sw[i_sw], c_fin[:, None])
    si = np.where(turning, s_sw[i_sw], s_fin[:, None])
    straight = speed * (t[None, :] - tau)
    r = speed / rate
    ax = r * sig * (si - math.sin(h0)) + straight * c_fin[:, None]
    ay = r * sig * (math.cos(h0) - co) + straight * s_fin[:, None]
    # Centre offsets, (J, K, T): intruders first so numpy's inner loops run over K*T.
    c0, vb = det.center[rows], det.apex[rows]
    cx = (c0[:, 0:1] + vb[:, 0:1] * t[None, :])[:, None, :] - ax[None]
    cy = (c0[:, 1:2] + vb[:, 1:2] * t[None, :])[:, None, :] - ay[None]
    # |c| / h(c/|c|) = |c|^2 / sum_k sqrt(c^T Q_k c): no normalising, no hypot.
    xx, yy = cx * cx, cy * cy
    d2 = xx + yy
    forms = det.forms[rows]
    den = np.zeros(cx.shape)
    if cfg.orientation is Orientation.VELOCITY:
        # c^T Q_A c = b^2 |c|^2 + (a^2 - b^2) (c.e)^2, e = A's heading along the path
        a2, b2 = own.domain.a_m ** 2, own.domain.b_m ** 2
        along = cx * co[None] + cy * si[None]
        den += np.sqrt(b2 * d2 + (a2 - b2) * (along * along))
        forms = forms[:, 1:]  # A's own form is the first of each row's sum
    disc = (forms[..., 1] == 0.0) & (forms[..., 0] == forms[..., 2])   # (J, K): circles
    r_disc = np.where(disc, np.sqrt(np.abs(forms[..., 0])), 0.0).sum(axis=1)
    if r_disc.any():  # a circle's support is r |c|: one sqrt for all of them
        den += np.sqrt(d2) * r_disc[:, None, None]
    for k in range(forms.shape[1]):
        if disc[:, k].all():
            continue
        q = np.where(disc[:, k:k + 1], 0.0, forms[:, k])[:, :, None, None]
        den += np.sqrt(np.maximum(q[:, 0] * xx + (2.0 * q[:, 1]) * (cx * cy) + q[:, 2] * yy,
                                  0.0))
    depth = np.maximum(0.0, 1.0 + MARGIN - d2 / np.maximum(den, 1e-12))   # max(0, m - g)
    return depth.max(axis=(0, 2)), depth.sum(axis=0) @ wt


def choose_escape(snap, det, cfg, side: int) -> EscapeChoice:
    """The escape heading (module docstring): the first ``phi*tau`` of the turn toward it."""
    x = _candidates(snap.own.heading_rad)
    peak, integ = depths(snap, det, cfg, x)
    cost = peak + DEPTH_TIME_WEIGHT * integ
    near = cost <= cost.min() + SIDE_TOL
    if side:
        same = near & ((np.sign(x) == side) | (x == 0.0))
        if same.any():
            near = same
    # Rounded: mirror-image headings must tie exactly, whatever the last bits say.
    k = min(np.flatnonzero(near).tolist(),
            key=lambda i: (round(float(cost[i]), 9), round(abs(float(x[i])), 9), x[i] > 0.0))
    reach = cfg.max_turn_rad
    step = max(-reach, min(reach, float(x[k])))
    return EscapeChoice(step, float(x[k]), float(peak[k]), float(integ[k]))
