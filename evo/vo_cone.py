"""Velocity obstacle cones as values: relative (VO/EVO) and absolute (AVO/EAVO).

A cone is an apex and two edge directions in the paper frame. ``right_rad`` is the clockwise
edge and ``left_rad`` the counter-clockwise one, ``left_rad - right_rad`` in (0, 2*pi]; the cone
holds every point ``apex + t*(cos psi, sin psi)``, ``t > 0``, with ``psi`` swept counter-clockwise
from ``right_rad`` to ``left_rad``.

- Relative cone ``EVO_{A|B}``: apex at the origin of relative-velocity space; the relative
  velocity ``v_A - v_B`` leads to collision iff it lies in the cone (unbounded horizon).
- Absolute cone ``EAVO_{A|B} = EVO_{A|B} (+) v_B``: apex at ``v_B``; A's own velocity leads to
  collision iff it lies in this cone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evo import _validate as v
from evo.angles import TWO_PI, ccw_distance, cw_distance


@dataclass(frozen=True, slots=True)
class Cone:
    """A velocity obstacle cone (see the module docstring for the conventions)."""

    apex_x: float
    apex_y: float
    right_rad: float
    left_rad: float
    #: The apex is inside the obstacle: every direction is blocked (already in conflict).
    inside: bool = False

    @classmethod
    def blocked_everywhere(cls, apex: Sequence[float] | np.ndarray) -> Cone:
        """The cone of an apex inside its obstacle: all directions."""
        return cls(float(apex[0]), float(apex[1]), 0.0, TWO_PI, inside=True)

    @property
    def apex(self) -> np.ndarray:
        return np.array([self.apex_x, self.apex_y])

    @property
    def apex_angle_rad(self) -> float:
        """Full opening angle of the cone (rad): ``left_rad - right_rad``, 2*pi when inside."""
        return TWO_PI if self.inside else self.left_rad - self.right_rad

    def shifted(self, offset: Sequence[float] | np.ndarray) -> Cone:
        """The same cone with its apex moved by ``offset`` (EVO -> EAVO with ``offset = v_B``)."""
        return Cone(self.apex_x + float(offset[0]), self.apex_y + float(offset[1]),
                    self.right_rad, self.left_rad, self.inside)

    def contains(self, point: Sequence[float] | np.ndarray) -> bool:
        """True if ``point`` lies strictly inside the cone (the apex itself is not inside)."""
        wx, wy = float(point[0]) - self.apex_x, float(point[1]) - self.apex_y
        if wx == 0.0 and wy == 0.0:
            return False
        if self.inside:
            return True
        psi = math.atan2(wy, wx)
        off = ccw_distance(self.right_rad, psi)
        return 0.0 < off < self.apex_angle_rad

    def edge_crossings(self, speed_m_s: float) -> list[float]:
        """Headings (rad) at which the speed circle ``|v| = speed_m_s`` meets an edge ray."""
        s = v.positive("speed_m_s", speed_m_s)
        if self.inside:
            return []
        out: list[float] = []
        ax, ay = self.apex_x, self.apex_y
        for psi in (self.right_rad, self.left_rad):
            ex, ey = math.cos(psi), math.sin(psi)
            proj = ax * ex + ay * ey
            disc = proj * proj - (ax * ax + ay * ay) + s * s
            if disc < 0.0:
                continue
            root = math.sqrt(disc)
            for t in (-proj - root, -proj + root):
                if t >= -1e-9 * s:
                    out.append(math.atan2(ay + t * ey, ax + t * ex))
        return out

    def exit_heading(self, speed_m_s: float, heading_rad: float, *, clockwise: bool = True):
        """First heading, turning from ``heading_rad``, where velocity of ``speed_m_s`` leaves
        the cone; None if turning that way never leaves it (the whole speed circle is blocked).

        With ``clockwise`` this is the paper's ``o_EAVO``: the heading on the near (clockwise)
        edge of EAVO at A's fixed speed.
        """
        dist = cw_distance if clockwise else ccw_distance
        turn = -1.0 if clockwise else 1.0
        for cand in sorted(self.edge_crossings(speed_m_s), key=lambda h: dist(heading_rad, h)):
            probe = cand + turn * 1e-7
            if not self.contains((speed_m_s * math.cos(probe), speed_m_s * math.sin(probe))):
                return cand
        return None


def cone_from_directions(
    apex: Sequence[float] | np.ndarray, right_rad: float, left_rad: float
) -> Cone:
    """A cone from two edge directions; ``left_rad`` is lifted to lie above ``right_rad``."""
    width = ccw_distance(right_rad, left_rad)
    return Cone(float(apex[0]), float(apex[1]), float(right_rad), float(right_rad + width))


def occupied_area_m2(apex: np.ndarray, obstacle: np.ndarray) -> float:
    """The "occupied area" of a cone (our definition; the paper gives none).

    Area of the convex hull of the apex and the obstacle polygon ``B_hat``: the triangle from
    the apex to the two tangent points plus the obstacle beyond the tangent chord, i.e. the part
    of the plane the cone forbids up to and including the obstacle. When the apex is inside the
    obstacle it is the obstacle's own area.
    """
    pts = np.vstack((np.asarray(obstacle, dtype=float), np.asarray(apex, dtype=float)[None, :]))
    from scipy.spatial import ConvexHull  # here, not at import: the daemon needs no scipy

    return float(ConvexHull(pts).volume)  # in 2-D, Qhull's "volume" is the area
