"""The paper's decision rules: heading update (Section 4.3) and reback (Section 4.4).

Headings in radians, CCW from +x (paper frame). The own-ship A turns clockwise (to the right)
by default; ``max_turn_rad`` is ``phi * tau``, the most it can turn in one control period.
"""

from __future__ import annotations

import math
from enum import Enum

from evo import _validate as v
from evo.angles import cw_distance, wrap_pi


class Rule(str, Enum):
    """Which branch of the rules produced a heading (logged in every decision)."""

    CLEAR = "clear"                  # v_A not in EAVO and nothing to undo: keep heading
    NUDGE = "4.3-nudge"              # o_EAVO within phi*tau/2: turn phi*tau/2 for margin
    TO_EDGE = "4.3-to-edge"          # o_EAVO within phi*tau: turn onto the cone edge
    MAX_TURN = "4.3-max-turn"        # o_EAVO further than phi*tau: turn at the limit
    HOLD_CLOSING = "4.4-hold"        # avoided, still closing: hold the avoidance heading
    REBACK = "4.4-reback"            # separating: turn toward the goal, at most phi*tau
    ON_COURSE = "4.4-on-course"      # separating and already pointing at the goal


def heading_update(
    heading_rad: float,
    in_cone: bool,
    edge_heading_rad: float | None,
    max_turn_rad: float,
) -> tuple[float, Rule]:
    """Section 4.3: A's next heading from its EAVO.

    ``edge_heading_rad`` is ``o_EAVO``, the heading on the clockwise edge of EAVO at A's speed
    (None if no clockwise exit exists). With ``delta`` the clockwise turn from ``o_A`` to
    ``o_EAVO``::

        v_A not in EAVO:            keep o_A                       (Rule.CLEAR)
        0 <= delta <= phi*tau/2:    o_A - phi*tau/2                (Rule.NUDGE, margin)
        phi*tau/2 < delta <= phi*tau: o_EAVO                       (Rule.TO_EDGE)
        otherwise:                  o_A - phi*tau                  (Rule.MAX_TURN)
    """
    h = v.finite("heading_rad", heading_rad)
    lim = v.positive("max_turn_rad", max_turn_rad)
    if not in_cone:
        return h, Rule.CLEAR
    if edge_heading_rad is None:
        return wrap_pi(h - lim), Rule.MAX_TURN
    delta = cw_distance(h, edge_heading_rad)
    if delta <= lim / 2.0:
        return wrap_pi(h - lim / 2.0), Rule.NUDGE
    if delta <= lim:
        return wrap_pi(edge_heading_rad), Rule.TO_EDGE
    return wrap_pi(h - lim), Rule.MAX_TURN


def reback(heading_rad: float, goal_heading_rad: float, max_turn_rad: float) -> tuple[float, Rule]:
    """Section 4.4, Solution 2, once the pair separates: steer toward the goal.

    ``o_A := o_goal`` if it is within ``phi*tau``, else ``o_A +- phi*tau`` toward it (the paper
    writes ``+``, since A turned clockwise to avoid; here the shorter way round is taken).
    """
    h = v.finite("heading_rad", heading_rad)
    goal = v.finite("goal_heading_rad", goal_heading_rad)
    lim = v.positive("max_turn_rad", max_turn_rad)
    diff = wrap_pi(goal - h)
    if abs(diff) < 1e-9:  # on course up to rounding of atan2 along a straight leg
        return h, Rule.ON_COURSE
    if abs(diff) <= lim:
        return wrap_pi(goal), Rule.REBACK
    return wrap_pi(h + math.copysign(lim, diff)), Rule.REBACK


def is_closing(rel_pos: tuple[float, float], rel_vel: tuple[float, float], tau_s: float) -> bool:
    """The paper's ``d_v(i) > d_v(i+1)``: the gap shrinks over the next step at current velocities.

    ``rel_pos = p_B - p_A`` (m), ``rel_vel = v_B - v_A`` (m/s).
    """
    px, py = rel_pos
    nx, ny = px + rel_vel[0] * tau_s, py + rel_vel[1] * tau_s
    return nx * nx + ny * ny < px * px + py * py
