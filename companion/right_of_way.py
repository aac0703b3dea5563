"""Who yields in a conflict: rules of the air (ICAO Annex 2 3.2.2, 14 CFR 91.113) for a drone.

:func:`right_of_way` is a pure function of the two vehicles' geometry, the other's identity and a
:class:`RightOfWayConfig`; no clock, no state. The daemon calls it per conflict and keeps any
history (e.g. whether the other has been seen to manoeuvre) itself.

Rules, first match wins:

1. **Emergency** (squawk 7500/7600/7700, or ``emergency`` set on the other): own-ship yields.
2. **Manned**: an emitter type that is not UAV (unknown counts as manned, configurable):
   own-ship yields. The own-ship is always the drone.
3. **Priority classes**: a higher integer priority (by callsign prefix, sysid or ICAO, e.g. a
   delivery flight over a returning one) has the right of way; the lower yields.
4. **Geometry** (between drones of equal priority):

   - *stationary* other (speed below ``min_speed_m_s``, or unknown velocity): own yields; it is
     an obstacle and cannot give way by rule.
   - *head-on*: headings opposite within ``head_on_deg`` and each ahead of the other: both
     turn right (own yields, rule ``head-on``; :attr:`RightOfWay.turn_right`).
   - *overtaking*: the overtaker, approaching within ``overtaking_deg`` (70 deg) of the other's
     tail, yields; the overtaken holds.
   - *converging*: the one that has the other on its right yields. When each has the other on
     its left (one closing from just abaft the other's beam, outside the overtaking sector),
     the one that sees the other nearer its nose yields, so two closing drones never both
     stand on.

When own-ship has the right of way it holds course but keeps watching: it yields anyway
(``last_resort = True``) once the time to intrusion is below ``last_resort_time_s`` or the range
below ``last_resort_range_m`` and the other is not manoeuvring, and below ``hard_floor_time_s``
whatever the other does.

Frame: paper frame (x east, y north, headings rad CCW from east). *Relative bearing* of B from A
is the direction to B minus A's heading, in ``(-pi, pi]``: positive when B is on A's left,
negative on A's right.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

from companion.errors import ConfigError


class Rule(str, Enum):
    """Why the outcome is what it is (``RightOfWay.rule`` holds the value)."""

    EMERGENCY = "emergency"
    MANNED = "manned"
    PRIORITY_YIELD = "priority-yield"          # the other outranks us
    PRIORITY_STAND_ON = "priority-stand-on"    # we outrank the other
    STATIONARY = "stationary"
    HEAD_ON = "head-on"
    OVERTAKING = "overtaking"                  # we overtake: we yield
    OVERTAKEN = "overtaken"                    # the other overtakes: we hold
    CONVERGING_GIVE_WAY = "converging-give-way"  # the other is on our right
    CONVERGING_STAND_ON = "converging-stand-on"  # we are on its right


class Mover(Protocol):
    """What the rules read of a vehicle (``OwnState``/``TrackState`` qualify)."""

    @property
    def x_m(self) -> float: ...
    @property
    def y_m(self) -> float: ...
    @property
    def heading_rad(self) -> float: ...
    @property
    def speed_m_s(self) -> float: ...


@dataclass(frozen=True, slots=True)
class Party:
    """A vehicle for :func:`right_of_way`: kinematics (paper frame) plus identity. ``emitter_type``
    is ADSB_EMITTER_TYPE (None: unknown); ``squawk`` its digits as a decimal number."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_m_s: float
    id: str = ""
    callsign: str = ""
    icao: int | None = None
    sysid: int | None = None
    emitter_type: int | None = None
    squawk: int | None = None
    emergency: bool = False
    velocity_known: bool = True


@dataclass(frozen=True, slots=True)
class PriorityClass:
    """``kind`` is ``"callsign"`` (prefix match, case-insensitive), ``"sysid"`` or ``"icao"``."""

    kind: str
    value: str | int
    priority: int

    def matches(self, other: Any) -> bool:
        if self.kind == "callsign":
            cs = getattr(other, "callsign", "") or ""
            return cs.upper().startswith(str(self.value).upper())
        return getattr(other, self.kind, None) == self.value


def parse_priorities(table: Mapping[str, int],
                     key: str = "right_of_way.priority") -> tuple[PriorityClass, ...]:
    """``{"callsign:DLV": 2, "sysid:12": 1, "icao:A1B2C3": 3}`` -> priority classes.
    Raises :class:`ConfigError` naming ``key.<entry>`` for a bad entry."""
    out = []
    for name, prio in table.items():
        where = f"{key}.{name}"
        kind, sep, value = str(name).partition(":")
        if not sep or not value or kind not in ("callsign", "sysid", "icao"):
            raise ConfigError(where, "expected callsign:<prefix>, sysid:<n> or icao:<hex>")
        if not isinstance(prio, int) or isinstance(prio, bool):
            raise ConfigError(where, f"priority must be an integer, got {prio!r}")
        try:
            parsed: str | int = {"callsign": str, "sysid": int,
                                 "icao": lambda s: int(s, 16)}[kind](value)
        except ValueError as exc:
            raise ConfigError(where, f"bad {kind} {value!r}") from exc
        out.append(PriorityClass(kind, parsed, prio))
    return tuple(out)


@dataclass(frozen=True, slots=True)
class RightOfWayConfig:
    """Angles in degrees, times in seconds, ranges in metres (checked when built)."""

    head_on_deg: float = 15.0
    overtaking_deg: float = 70.0
    min_speed_m_s: float = 0.5
    last_resort_time_s: float = 8.0
    last_resort_range_m: float = 60.0
    hard_floor_time_s: float = 3.0
    unknown_is_manned: bool = True
    uav_emitter_types: frozenset[int] = frozenset({14})
    emergency_squawks: frozenset[int] = frozenset({7500, 7600, 7700})
    priorities: tuple[PriorityClass, ...] = ()
    default_priority: int = 0
    own_priority: int | None = None   # None: from the own-ship's identity via ``priorities``

    def __post_init__(self) -> None:
        checks = (("head_on_deg", 0.0, 90.0), ("overtaking_deg", 0.0, 90.0),
                  ("min_speed_m_s", 0.0, math.inf), ("last_resort_time_s", 0.0, math.inf),
                  ("last_resort_range_m", 0.0, math.inf), ("hard_floor_time_s", 0.0, math.inf))
        for name, lo, hi in checks:
            x = getattr(self, name)
            if not isinstance(x, (int, float)) or isinstance(x, bool) or not lo <= x <= hi \
                    or math.isnan(x):
                raise ConfigError(f"right_of_way.{name}", f"must be in [{lo}, {hi}], got {x!r}")
        if self.hard_floor_time_s > self.last_resort_time_s:
            raise ConfigError("right_of_way.hard_floor_time_s",
                              "must not exceed last_resort_time_s")
        object.__setattr__(self, "uav_emitter_types", frozenset(self.uav_emitter_types))
        object.__setattr__(self, "emergency_squawks", frozenset(self.emergency_squawks))
        object.__setattr__(self, "priorities", tuple(self.priorities))


@dataclass(frozen=True, slots=True)
class RightOfWay:
    """The outcome for own-ship: ``own_yields`` (manoeuvre) or hold course; ``rule`` a
    :class:`Rule` value; ``reason`` one human sentence; ``last_resort`` True when own-ship
    had the right of way but yields because the other has not given way in time."""

    own_yields: bool
    rule: str
    reason: str
    last_resort: bool

    @property
    def turn_right(self) -> bool:
        """Head-on: the rules say both turn right."""
        return self.rule == Rule.HEAD_ON.value


def relative_bearing_rad(a: Mover, b: Mover) -> float:
    """Direction from ``a`` to ``b`` minus ``a``'s heading, in (-pi, pi] (+: b on a's left)."""
    bearing = math.atan2(b.y_m - a.y_m, b.x_m - a.x_m)
    return _wrap(bearing - a.heading_rad)


def _wrap(angle: float) -> float:
    w = math.remainder(angle, math.tau)
    return math.pi if w == -math.pi else w


def _closing(a: Mover, b: Mover) -> bool:
    """Range decreasing (relative velocity points against relative position)."""
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    dvx = b.speed_m_s * math.cos(b.heading_rad) - a.speed_m_s * math.cos(a.heading_rad)
    dvy = b.speed_m_s * math.sin(b.heading_rad) - a.speed_m_s * math.sin(a.heading_rad)
    return dx * dvx + dy * dvy < 0.0


def priority_of(party: Any, cfg: RightOfWayConfig) -> int:
    """Highest matching class priority, else ``default_priority``."""
    found = [c.priority for c in cfg.priorities if c.matches(party)]
    return max(found) if found else cfg.default_priority


def _identity_rule(own: Any, other: Any, cfg: RightOfWayConfig) -> RightOfWay | None:
    """Rules 1-3 (emergency, manned, priority), or None to go on to geometry."""
    squawk = getattr(other, "squawk", None)
    if getattr(other, "emergency", False) or squawk in cfg.emergency_squawks:
        return _yield(Rule.EMERGENCY, f"emergency traffic (squawk {squawk}) has right of way")
    emitter = getattr(other, "emitter_type", None)
    manned = cfg.unknown_is_manned if emitter is None or emitter == 0 else (
        emitter not in cfg.uav_emitter_types)
    if manned:
        return _yield(Rule.MANNED, f"manned or unknown traffic (emitter {emitter}) has right "
                                   "of way over the drone")
    own_p = cfg.own_priority if cfg.own_priority is not None else priority_of(own, cfg)
    other_p = priority_of(other, cfg)
    if other_p > own_p:
        return _yield(Rule.PRIORITY_YIELD, f"other priority {other_p} > own {own_p}")
    if own_p > other_p:
        return _hold(Rule.PRIORITY_STAND_ON, f"own priority {own_p} > other {other_p}")
    return None


def classify(own: Mover, other: Mover, cfg: RightOfWayConfig) -> tuple[Rule, str]:
    """The geometric rule between two drones of equal priority, and why."""
    if other.speed_m_s < cfg.min_speed_m_s or not getattr(other, "velocity_known", True):
        return Rule.STATIONARY, "other is stationary or its velocity is unknown"
    rb_own, rb_other = relative_bearing_rad(own, other), relative_bearing_rad(other, own)
    opposite = abs(_wrap(other.heading_rad - own.heading_rad - math.pi))
    ahead = math.pi / 2
    if opposite <= math.radians(cfg.head_on_deg) and abs(rb_own) < ahead and abs(rb_other) < ahead:
        return Rule.HEAD_ON, f"head-on within {math.degrees(opposite):.0f} deg: both turn right"
    tail = math.pi - math.radians(cfg.overtaking_deg)
    if abs(rb_other) >= tail and _closing(own, other):
        return Rule.OVERTAKING, "own-ship overtakes from the other's tail sector"
    if abs(rb_own) >= tail and _closing(own, other):
        return Rule.OVERTAKEN, "the other overtakes from own-ship's tail sector"
    if rb_own < 0:
        return Rule.CONVERGING_GIVE_WAY, "converging with the other on own-ship's right"
    if rb_other < 0:
        return Rule.CONVERGING_STAND_ON, "converging with own-ship on the other's right"
    # Each sees the other on its left (e.g. one closing from just abaft the other's beam): the
    # rule alone would leave both standing on, so the one with the other nearer its nose yields.
    if rb_own <= rb_other:
        return Rule.CONVERGING_GIVE_WAY, "converging, each on the other's left; the other is " \
                                         "nearer own-ship's nose"
    return Rule.CONVERGING_STAND_ON, "converging, each on the other's left; own-ship is " \
                                     "nearer the other's nose"


_YIELDING = frozenset({Rule.STATIONARY, Rule.HEAD_ON, Rule.OVERTAKING, Rule.CONVERGING_GIVE_WAY})


def right_of_way(own: Mover, other: Mover, cfg: RightOfWayConfig, *,
                 time_to_intrusion_s: float = math.inf,
                 other_manoeuvring: bool = False) -> RightOfWay:
    """Who yields between own-ship and ``other`` (see the module docstring for the rules).

    ``time_to_intrusion_s``: time until the domains would touch at current velocities (evo's
    ``Conflict.entry_time_s``; ``inf``: no intrusion predicted). ``other_manoeuvring``: the
    daemon has seen the other change course/speed to give way (it keeps that history).
    """
    outcome = _identity_rule(own, other, cfg)
    if outcome is None:
        rule, why = classify(own, other, cfg)
        outcome = _yield(rule, why) if rule in _YIELDING else _hold(rule, why)
    if outcome.own_yields:
        return outcome
    return _last_resort(outcome, own, other, cfg, time_to_intrusion_s, other_manoeuvring)


def _last_resort(stand_on: RightOfWay, own: Mover, other: Mover, cfg: RightOfWayConfig,
                 tti_s: float, other_manoeuvring: bool) -> RightOfWay:
    """Stand-on, unless the other leaves it too late: then yield with ``last_resort``."""
    range_m = math.hypot(other.x_m - own.x_m, other.y_m - own.y_m)
    if tti_s <= cfg.hard_floor_time_s:
        why = f"{tti_s:.1f} s to intrusion, below the hard floor {cfg.hard_floor_time_s:.1f} s"
    elif other_manoeuvring:
        return stand_on
    elif tti_s <= cfg.last_resort_time_s:
        why = f"other not giving way, {tti_s:.1f} s to intrusion"
    elif range_m <= cfg.last_resort_range_m:
        why = f"other not giving way, range {range_m:.0f} m"
    else:
        return stand_on
    return RightOfWay(True, stand_on.rule, f"{stand_on.reason}; last resort: {why}", True)


def _yield(rule: Rule, reason: str) -> RightOfWay:
    return RightOfWay(True, rule.value, reason, False)


def _hold(rule: Rule, reason: str) -> RightOfWay:
    return RightOfWay(False, rule.value, f"{reason}; holding course, watching", False)
