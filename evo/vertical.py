"""Altitude: a vertical gate for conflicts, and a vertical-rate resolution (metres, m/s, up).

The cones in :mod:`evo.cones_batch` are horizontal. An intruder whose vertical separation stays
outside a band ``|dz| > band_m`` for the whole look-ahead is not a conflict (DAIDALUS and the
autopilots' "vertical gate"); when no horizontal resolution exists a climb or descent at the
vehicle's limit may still open the band before the horizontal intrusion.
"""

from __future__ import annotations

import math

import numpy as np

from evo import _validate as v


def vertical_gate(dz_m: np.ndarray, dvz_m_s: np.ndarray, band_m: float,
                  lookahead_s: float) -> np.ndarray:
    """True where intruder j is (or will be, at constant vertical speeds) within the band.

    ``dz_m = z_B - z_A`` and ``dvz_m_s = vz_B - vz_A`` per intruder; ``band_m`` is the vertical
    half-separation that counts as co-altitude (``inf`` turns the gate off); ``lookahead_s`` the
    window ``[0, T]`` checked. The gap ``dz + dvz t`` is linear, so the check is its least
    absolute value on the window.
    """
    band = v.positive("band_m", band_m) if math.isfinite(band_m) else math.inf
    t = v.non_negative("lookahead_s", lookahead_s)
    dz = np.asarray(dz_m, float)
    dvz = np.asarray(dvz_m_s, float)
    if not math.isfinite(band):
        return np.ones(dz.shape, bool)
    end = dz + dvz * t
    crosses = np.sign(dz) != np.sign(end)
    least = np.where(crosses, 0.0, np.minimum(np.abs(dz), np.abs(end)))
    return least <= band


def vertical_escape(dz_m: np.ndarray, vz_b_m_s: np.ndarray, t_conflict_s: np.ndarray,
                    climb_limit_m_s: float, band_m: float) -> tuple[float, bool]:
    """Climb rate (m/s, up) for A that best opens the band by each conflict's entry time.

    Tries climbing and descending at ``climb_limit_m_s``; the vertical gap with intruder j at its
    horizontal entry time ``t_j`` is ``|dz_j + (vz_Bj - vz_A) t_j|``. Returns the rate with the
    larger least gap and whether that gap reaches ``band_m`` for every conflict.
    """
    lim = v.positive("climb_limit_m_s", climb_limit_m_s)
    dz = np.asarray(dz_m, float)
    vzb = np.asarray(vz_b_m_s, float)
    t = np.minimum(np.asarray(t_conflict_s, float), 1e6)
    best, best_gap = 0.0, -math.inf
    for rate in (lim, -lim):
        gap = float(np.min(np.abs(dz + (vzb - rate) * t))) if dz.size else math.inf
        if gap > best_gap:
            best, best_gap = rate, gap
    return best, best_gap >= band_m
