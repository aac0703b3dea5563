"""One avoidance decision for the paper's pair: own-ship A yields, intruder B holds course.

This is the function the offline simulator calls every tau, and the one the daemon will call;
it is pure: a snapshot and the previous memory in, a decision (with the next memory) out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from evo import _validate as v
from evo.domain import Ellipse
from evo.ellipse import boundary_points, quad_form
from evo.minkowski import minkowski_hull, minkowski_merge
from evo.rules import Rule, heading_update, is_closing, reback
from evo.tangents import (
    EPS_AGREE_DEFAULT,
    exact_tangent_angles_forms,
    polygon_tangents_extreme,
    polygon_tangents_paper,
)
from evo.vo_cone import Cone, cone_from_directions


class ConeMethod(str, Enum):
    """How the relative cone is found."""

    EXACT = "exact"      # support functions of the ellipse sum, no polygon (default)
    PAPER = "paper"      # discretised ellipses, Minkowski polygon, slope agreement (Section 4.2)
    POLYGON = "polygon"  # discretised ellipses, Minkowski polygon, extreme-bearing vertices


class MinkowskiMethod(str, Enum):
    """Which of the paper's Minkowski-sum methods the polygon pipelines use."""

    MERGE = "merge"  # Method 2: edge merge, O(m+n)
    HULL = "hull"    # Method 1: convex hull of all m*n sums


class Phase(str, Enum):
    """Where A is in its avoid / hold / reback cycle."""

    CLEAR = "clear"
    AVOIDING = "avoiding"
    HOLDING = "holding"
    REBACK = "reback"


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A vehicle in the paper frame: position (m), heading (rad, CCW from +x), speed (m/s)."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_m_s: float
    domain: Ellipse

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "heading_rad"):
            object.__setattr__(self, name, v.finite(name, getattr(self, name)))
        object.__setattr__(self, "speed_m_s", v.non_negative("speed_m_s", self.speed_m_s))

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])

    @property
    def velocity(self) -> np.ndarray:
        return np.array(self.velocity_xy)

    @property
    def velocity_xy(self) -> tuple[float, float]:
        """Velocity (m/s) as plain floats, for the per-tick hot path."""
        return (self.speed_m_s * math.cos(self.heading_rad),
                self.speed_m_s * math.sin(self.heading_rad))


@dataclass(frozen=True, slots=True)
class PairConfig:
    """Parameters of the pair decision. Angles in radians, times in seconds."""

    turn_rate_rad_s: float
    tau_s: float = 0.2
    cone: ConeMethod = ConeMethod.EXACT
    minkowski: MinkowskiMethod = MinkowskiMethod.MERGE
    theta_m_rad: float = math.pi / 360.0
    eps_agree: float = EPS_AGREE_DEFAULT

    def __post_init__(self) -> None:
        v.positive("turn_rate_rad_s", self.turn_rate_rad_s)
        v.positive("tau_s", self.tau_s)
        v.angular_step("theta_m_rad", self.theta_m_rad)
        v.positive("eps_agree", self.eps_agree)
        object.__setattr__(self, "cone", ConeMethod(self.cone))
        object.__setattr__(self, "minkowski", MinkowskiMethod(self.minkowski))

    @property
    def max_turn_rad(self) -> float:
        """``phi * tau``: the most A can turn in one control period."""
        return self.turn_rate_rad_s * self.tau_s


@dataclass(frozen=True, slots=True)
class PairSnapshot:
    """Everything one decision looks at: both vehicles and A's goal (m, paper frame)."""

    own: Vehicle
    intruder: Vehicle
    goal_x_m: float
    goal_y_m: float

    def __post_init__(self) -> None:
        v.finite("goal_x_m", self.goal_x_m)
        v.finite("goal_y_m", self.goal_y_m)


@dataclass(frozen=True, slots=True)
class PairMemory:
    """State carried from one decision to the next (passed in and returned, never hidden)."""

    avoided: bool = False
    phase: Phase = Phase.CLEAR


@dataclass(frozen=True, slots=True)
class PairDecision:
    """A decision that explains itself: the cones, the rule, and the commanded heading."""

    heading_rad: float
    speed_m_s: float
    rule: Rule
    phase: Phase
    in_conflict: bool               # v_A lies in EAVO at decision time
    closing: bool                   # the pair's gap shrinks over the next tau
    range_m: float
    relative_cone: Cone             # EVO_{A|B}, apex at the origin of relative velocity
    absolute_cone: Cone             # EAVO_{A|B} = EVO (+) v_B
    edge_heading_rad: float | None  # o_EAVO (None when not in conflict, or no clockwise exit)
    tangent_fallback: bool          # the paper method found no vertex within eps_agree
    memory: PairMemory
    obstacle: np.ndarray | None = field(default=None, repr=False)  # B_hat polygon, if built


def relative_cone(snap: PairSnapshot, cfg: PairConfig) -> tuple[Cone, bool, np.ndarray | None]:
    """``EVO_{A|B}`` for the snapshot: (cone, tangent fallback used, B_hat polygon or None)."""
    a, b = snap.own, snap.intruder
    rx, ry = b.x_m - a.x_m, b.y_m - a.y_m
    origin = (0.0, 0.0)
    if a.domain.a_m == a.domain.b_m and b.domain.a_m == b.domain.b_m:
        # Circle baseline, the paper's "existing method": half-angle asin((r_A + r_B) / d).
        radius, dist = a.domain.a_m + b.domain.a_m, math.hypot(rx, ry)
        if dist <= radius:
            return Cone.blocked_everywhere(origin), False, None
        beta, half = math.atan2(ry, rx), math.asin(radius / dist)
        return cone_from_directions(origin, beta - half, beta + half), False, None
    if cfg.cone is ConeMethod.EXACT:
        forms = [quad_form(d.domain.a_m, d.domain.b_m, d.heading_rad) for d in (a, b)]
        edges = exact_tangent_angles_forms(rx, ry, forms)
        if edges is None:
            return Cone.blocked_everywhere(origin), False, None
        return cone_from_directions(origin, *edges), False, None
    poly_a = boundary_points(a.domain.a_m, a.domain.b_m, cfg.theta_m_rad,
                             orientation_rad=a.heading_rad)
    poly_b = boundary_points(b.domain.a_m, b.domain.b_m, cfg.theta_m_rad,
                             orientation_rad=b.heading_rad, center=b.position)
    summer = minkowski_merge if cfg.minkowski is MinkowskiMethod.MERGE else minkowski_hull
    hull = summer(poly_a, poly_b)
    if cfg.cone is ConeMethod.PAPER:
        tang = polygon_tangents_paper(hull, a.position, cfg.eps_agree)
    else:
        tang = polygon_tangents_extreme(hull, a.position)
    if tang is None:
        return Cone.blocked_everywhere(origin), False, hull
    return cone_from_directions(origin, tang.right_rad, tang.left_rad), tang.fallback, hull


def decide_pair(snap: PairSnapshot, memory: PairMemory, cfg: PairConfig) -> PairDecision:
    """Sections 4.3 and 4.4 for one control period.

    In order: if A's velocity is in EAVO, apply the three-case heading update (clockwise);
    otherwise, if A has avoided and the pair is still closing, hold the avoidance heading;
    otherwise, if A has avoided and the pair separates, reback toward the goal; otherwise keep
    the heading. Speed is never changed (the paper adjusts heading only).
    """
    a, b = snap.own, snap.intruder
    evo_cone, fallback, hull = relative_cone(snap, cfg)
    (vax, vay), (vbx, vby) = a.velocity_xy, b.velocity_xy
    eavo = evo_cone.shifted((vbx, vby))
    in_conflict = eavo.contains((vax, vay))
    rel_pos = (b.x_m - a.x_m, b.y_m - a.y_m)
    closing = is_closing(rel_pos, (vbx - vax, vby - vay), cfg.tau_s)
    edge = None
    if in_conflict:
        edge = eavo.exit_heading(a.speed_m_s, a.heading_rad) if a.speed_m_s > 0 else None
        heading, rule = heading_update(a.heading_rad, True, edge, cfg.max_turn_rad)
        memory = PairMemory(avoided=True, phase=Phase.AVOIDING)
    elif memory.avoided and closing:
        heading, rule = a.heading_rad, Rule.HOLD_CLOSING
        memory = PairMemory(avoided=True, phase=Phase.HOLDING)
    elif memory.avoided:
        goal = math.atan2(snap.goal_y_m - a.y_m, snap.goal_x_m - a.x_m)
        heading, rule = reback(a.heading_rad, goal, cfg.max_turn_rad)
        memory = PairMemory(avoided=True, phase=Phase.REBACK)
    else:
        heading, rule = a.heading_rad, Rule.CLEAR
        memory = PairMemory(avoided=False, phase=Phase.CLEAR)
    return PairDecision(
        heading_rad=heading,
        speed_m_s=a.speed_m_s,
        rule=rule,
        phase=memory.phase,
        in_conflict=in_conflict,
        closing=closing,
        range_m=math.hypot(*rel_pos),
        relative_cone=evo_cone,
        absolute_cone=eavo,
        edge_heading_rad=edge,
        tangent_fallback=fallback,
        memory=memory,
        obstacle=hull,
    )
