"""Detection: which intruders are conflicts, with their exact cones and times to intrusion.

Frame: paper frame (radians CCW from +x, metres, m/s). Pure; one numpy pass over intruders
(:mod:`evo.cones_batch`), with a pure-Python path for few of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evo.cones_batch import ellipse_form, ellipse_forms, entry_times, exact_cones, radii, sum_forms
from evo.decision import Config, Snapshot
from evo.orientation import Orientation, conflict_axes, most_significant
from evo.vertical import vertical_gate


@dataclass(frozen=True, slots=True)
class Detection:
    """Per gated intruder (rows), arrays; ``index`` maps rows back to ``snapshot.intruders``.

    ``center`` = p_B - p_A; ``apex`` = v_B; ``right``/``left`` relative-cone edges (NaN inside);
    ``entry_s`` exact time until the domains touch at current velocities; ``conflict`` entry
    within the horizon; ``active``: could touch within the horizon at some heading of A (a
    conservative screen: circumscribed-circle gap over the largest closing speed).
    """

    index: np.ndarray
    center: np.ndarray
    apex: np.ndarray
    forms: np.ndarray
    right: np.ndarray
    left: np.ndarray
    inside: np.ndarray
    entry_s: np.ndarray
    conflict: np.ndarray
    closing: np.ndarray
    active: np.ndarray
    range_m: np.ndarray
    own_velocity: np.ndarray
    gated_out: tuple[str, ...]

    @property
    def count(self) -> int:
        return int(self.index.size)


def _arrays(snap: Snapshot):
    intr = snap.intruders
    pos = np.array([(a.x_m, a.y_m) for a in intr], float).reshape(-1, 2)
    hdg = np.array([a.heading_rad for a in intr], float)
    spd = np.array([a.speed_m_s for a in intr], float)
    vel = np.column_stack((spd * np.cos(hdg), spd * np.sin(hdg)))
    return pos, hdg, vel


def _gate(snap: Snapshot, cfg: Config) -> np.ndarray:
    if not math.isfinite(cfg.vertical_band_m) or not snap.intruders:
        return np.arange(len(snap.intruders))
    own = snap.own
    dz = np.array([a.z_m - own.z_m for a in snap.intruders])
    dvz = np.array([a.climb_m_s - own.climb_m_s for a in snap.intruders])
    look = min(cfg.horizon_s, cfg.vertical_lookahead_s)
    return np.flatnonzero(vertical_gate(dz, dvz, cfg.vertical_band_m, look))


def _forms(snap: Snapshot, cfg: Config, idx, center, hdg, w, closing) -> np.ndarray:
    own, intr = snap.own, [snap.intruders[i] for i in idx]
    a = np.array([x.domain.a_m for x in intr])
    b = np.array([x.domain.b_m for x in intr])
    if cfg.orientation is Orientation.CONFLICT and len(intr):
        theta = conflict_axes(w, hdg)
        k = most_significant(np.hypot(center[:, 0], center[:, 1]), closing)
        own_theta = float(theta[k])
    else:
        theta, own_theta = hdg, own.heading_rad
    own_f = ellipse_form(own.domain.a_m, own.domain.b_m, own_theta)
    infl = np.array([x.inflation_m for x in intr])
    return sum_forms(own_f, ellipse_forms(a, b, theta), infl if np.any(infl > 0) else None)


def detect(snap: Snapshot, cfg: Config) -> Detection:
    """Cones, entry times and conflict flags of every intruder that passes the vertical gate."""
    own = snap.own
    v_own = own.speed_m_s * np.array([math.cos(own.heading_rad), math.sin(own.heading_rad)])
    idx = _gate(snap, cfg)
    pos, hdg, vel = _arrays(snap)
    pos, hdg, vel = pos[idx], hdg[idx], vel[idx]
    center = pos - np.array([own.x_m, own.y_m])
    w = v_own - vel
    closing = (center * w).sum(1) > 0.0
    forms = _forms(snap, cfg, idx, center, hdg, w, closing)
    right, left, inside = exact_cones(center, forms)
    entry = entry_times(center, forms, w, right, left, inside)
    rng = np.hypot(center[:, 0], center[:, 1])
    _, r_max = radii(forms)
    reach = np.maximum(rng - r_max, 0.0) / (own.speed_m_s + np.hypot(vel[:, 0], vel[:, 1]))
    conflict = np.isfinite(entry) & (entry <= cfg.horizon_s)
    active = conflict | inside | (reach <= cfg.horizon_s)
    kept = set(idx.tolist())
    gated_out = tuple(a.id for i, a in enumerate(snap.intruders) if i not in kept)
    return Detection(idx, center, vel, forms, right, left, inside, entry, conflict, closing,
                     active, rng, v_own, gated_out)
