"""Argument checks shared by the public ``evo`` functions.

Every check raises ``ValueError`` whose message starts with the argument's name, so a caller bug
(NaN, a negative axis, a zero speed) is reported where it was made and not three calls later.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is NaN or infinite."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(x):
        raise ValueError(f"{name}: must be finite, got {x}")
    return x


def positive(name: str, value: float) -> float:
    """Return ``value`` as float, or raise unless it is finite and > 0."""
    x = finite(name, value)
    if x <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {x}")
    return x


def non_negative(name: str, value: float) -> float:
    """Return ``value`` as float, or raise unless it is finite and >= 0."""
    x = finite(name, value)
    if x < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {x}")
    return x


def point(name: str, value: Sequence[float] | np.ndarray) -> np.ndarray:
    """Return a finite 2-vector as a float array of shape (2,)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"{name}: expected a 2-vector (x, y), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    return arr


def polygon(name: str, value: np.ndarray) -> np.ndarray:
    """Return a finite (n, 2) vertex array with n >= 3."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3:
        raise ValueError(f"{name}: expected an (n>=3, 2) vertex array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: vertices must be finite")
    return arr


def angular_step(name: str, value: float, min_points: int = 8, max_points: int = 1_000_000) -> int:
    """Check that ``value`` (rad) divides a full turn into a whole number of steps.

    Returns that number of steps. A step that leaves a remainder, or gives fewer than
    ``min_points`` or more than ``max_points`` boundary points, is refused.
    """
    step = positive(name, value)
    n_float = 2.0 * math.pi / step
    n = round(n_float)
    if abs(n_float - n) > 1e-6 * max(1.0, n_float):
        raise ValueError(f"{name}: 2*pi/{name} = {n_float:.6f} is not a whole number of steps")
    if not min_points <= n <= max_points:
        raise ValueError(
            f"{name}: gives {n} boundary points; expected {min_points}..{max_points}"
        )
    return n
