"""Which way a domain's major axis points (paper Section 5.4, "a domain that follows the geometry").

Frame: paper frame, radians CCW from +x. The paper fixes each domain's major axis along its own
velocity. Its Section 5.4 asks instead for "a major-axis protection field for the most
significant direction of the conflict". We read that direction as the one in which the pair
will be closest: perpendicular to the relative velocity, i.e. along the miss-distance vector at
the closest point of approach. Head-on this is across the track, the paper's swapped axes.
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np


class Orientation(str, Enum):
    """How domain major axes are oriented."""

    VELOCITY = "velocity"  # along each vehicle's heading (the paper)
    CONFLICT = "conflict"  # across the relative velocity of the conflict (Section 5.4)


def conflict_axes(rel_vel: np.ndarray, fallback_rad: np.ndarray) -> np.ndarray:
    """Major-axis angle per row: perpendicular to ``rel_vel = v_A - v_B`` (m/s).

    Where the relative velocity is (near) zero there is no conflict direction and
    ``fallback_rad`` (e.g. the vehicle's heading) is used.
    """
    w = np.asarray(rel_vel, float).reshape(-1, 2)
    ang = np.arctan2(w[:, 1], w[:, 0]) + 0.5 * math.pi
    still = np.hypot(w[:, 0], w[:, 1]) < 1e-9
    return np.where(still, np.asarray(fallback_rad, float), ang)


def most_significant(range_m: np.ndarray, closing: np.ndarray) -> int:
    """Index of the intruder that sets the own-ship's orientation: the nearest closing one,
    or the nearest of all when none is closing. Precondition: at least one row."""
    r = np.asarray(range_m, float)
    c = np.asarray(closing, bool)
    return int(np.argmin(np.where(c, r, np.inf))) if c.any() else int(np.argmin(r))
