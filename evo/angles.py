"""Angles and planar rotations in the paper frame.

Paper frame: x east-like, y north-like, angles measured from +x, counter-clockwise positive,
in radians. (MAVLink's NED yaw, clockwise from north, is converted at the daemon's boundary.)
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


def cw_distance(from_rad: float, to_rad: float) -> float:
    """Clockwise rotation (rad, in [0, 2*pi)) that takes heading ``from_rad`` to ``to_rad``."""
    return (from_rad - to_rad) % TWO_PI


def ccw_distance(from_rad: float, to_rad: float) -> float:
    """Counter-clockwise rotation (rad, in [0, 2*pi)) that takes ``from_rad`` to ``to_rad``."""
    return (to_rad - from_rad) % TWO_PI


def unit(angle_rad: float) -> np.ndarray:
    """Unit vector at ``angle_rad`` from +x (counter-clockwise)."""
    return np.array([math.cos(angle_rad), math.sin(angle_rad)])


def rotation(angle_rad: float) -> np.ndarray:
    """2x2 matrix rotating column vectors counter-clockwise by ``angle_rad``."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])
