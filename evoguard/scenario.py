"""Scenario files: encounters described in TOML, units in the key names.

Frame of the files: a local tangent plane, ``x_east_m`` / ``y_north_m`` (metres) and
``course_deg`` clockwise from north, as pilots and MAVLink say it. ``to_paper_heading``
converts to the paper frame (CCW from +x = east) at this boundary and nowhere else.

Built-in scenarios live in ``evoguard/scenarios/*.toml``; ``evoguard scenarios`` lists them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from evoguard.tomlspec import (
    REQUIRED,
    Field,
    SpecError,
    finite,
    load_toml,
    non_negative,
    one_of,
    positive,
    read_table,
)

TOP_SPEC = {
    "name": Field(str),
    "description": Field(str, ""),
    "source": Field(str, ""),
    "sim": Field(dict, {}),
    "domain": Field(dict, {}),
    "vehicles": Field(list),
}

SIM_SPEC = {
    "tau_s": Field(float, 0.2, positive, "control period"),
    "theta_m_deg": Field(float, 0.5, positive, "ellipse discretisation step"),
    "max_time_s": Field(float, 120.0, positive, "give up after this long"),
}

DOMAIN_SPEC = {
    "sizing": Field(str, "head-on", one_of("head-on", "fixed"),
                    "head-on: paper Section 3.4 from the initial state; fixed: a_m, b_m"),
    "a_m": Field(float, 0.0, non_negative, "fixed semi-axis along the heading"),
    "b_m": Field(float, 0.0, non_negative, "fixed semi-axis across the heading"),
    "floor_a_m": Field(float, 0.0, non_negative, "physical minimum of a"),
    "floor_b_m": Field(float, 0.0, non_negative, "physical minimum of b"),
    "swap_axes": Field(bool, False, None, "major axis across the velocity (paper Section 5.3)"),
    "include_de": Field(bool, False, None, "add the paper's 2*d_e term to d_b"),
}

VEHICLE_SPEC = {
    "id": Field(str),
    "role": Field(str, "intruder", one_of("ownship", "intruder")),
    "x_east_m": Field(float, REQUIRED, finite),
    "y_north_m": Field(float, REQUIRED, finite),
    "course_deg": Field(float, REQUIRED, finite, "clockwise from north"),
    "speed_m_s": Field(float, REQUIRED, positive),
    "turn_rate_deg_s": Field(float, 60.0, positive),
    "goal_x_east_m": Field((float, type(None)), None, None, "own-ship goal (default: none)"),
    "goal_y_north_m": Field((float, type(None)), None, None),
    "alt_m": Field(float, 50.0, finite, "altitude above the scenario origin, up"),
    "climb_m_s": Field(float, 0.0, finite, "vertical speed, up"),
    "legs": Field(list, [], None, "scripted motion for intruders, see LEG_SPEC"),
    "waypoints": Field(list, [], None, "scripted waypoints for intruders, see WAYPOINT_SPEC"),
}

#: One leg of a scripted intruder: for ``duration_s``, turn at ``turn_rate_deg_s`` (positive is
#: clockwise, i.e. to the right, as a compass course increases), move speed toward
#: ``speed_m_s`` (default: keep) and climb at ``climb_m_s``. After the last leg: straight.
LEG_SPEC = {
    "duration_s": Field(float, REQUIRED, positive),
    "turn_rate_deg_s": Field(float, 0.0, finite),
    "speed_m_s": Field((float, type(None)), None, None),
    "climb_m_s": Field(float, 0.0, finite),
}

#: A waypoint of a scripted intruder; the vehicle flies them in order, then holds course.
WAYPOINT_SPEC = {
    "x_east_m": Field(float, REQUIRED, finite),
    "y_north_m": Field(float, REQUIRED, finite),
    "alt_m": Field((float, type(None)), None, None),
    "speed_m_s": Field((float, type(None)), None, None),
}


@dataclass(frozen=True)
class VehicleSpec:
    id: str
    role: str
    x_east_m: float
    y_north_m: float
    course_deg: float
    speed_m_s: float
    turn_rate_deg_s: float
    goal_x_east_m: float | None
    goal_y_north_m: float | None
    alt_m: float = 50.0
    climb_m_s: float = 0.0
    legs: tuple[dict[str, Any], ...] = ()
    waypoints: tuple[dict[str, Any], ...] = ()

    @property
    def heading_rad(self) -> float:
        """Paper-frame heading (CCW from east) of this vehicle's course."""
        return to_paper_heading(self.course_deg)

    @property
    def turn_rate_rad_s(self) -> float:
        return math.radians(self.turn_rate_deg_s)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    source: str
    path: str
    sim: dict[str, Any]
    domain: dict[str, Any]
    vehicles: tuple[VehicleSpec, ...]

    @property
    def ownship(self) -> VehicleSpec:
        return next(v for v in self.vehicles if v.role == "ownship")

    @property
    def intruders(self) -> tuple[VehicleSpec, ...]:
        return tuple(v for v in self.vehicles if v.role == "intruder")

    @property
    def tau_s(self) -> float:
        return float(self.sim["tau_s"])

    @property
    def theta_m_rad(self) -> float:
        return math.radians(self.sim["theta_m_deg"])


def to_paper_heading(course_deg: float) -> float:
    """Compass course (deg, clockwise from north) to paper heading (rad, CCW from east)."""
    return math.remainder(math.radians(90.0 - course_deg), 2.0 * math.pi)


def to_course_deg(heading_rad: float) -> float:
    """Paper heading (rad, CCW from east) to compass course (deg in [0, 360))."""
    return (90.0 - math.degrees(heading_rad)) % 360.0


def builtin_dir() -> Path:
    return Path(str(resources.files("evoguard") / "scenarios"))


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def resolve(name_or_path: str) -> Path:
    """A built-in scenario name, or a path to a TOML file."""
    p = builtin_dir() / f"{name_or_path}.toml"
    if p.is_file():
        return p
    q = Path(name_or_path)
    if q.suffix == ".toml" or q.exists():
        return q
    raise SpecError(name_or_path, "", f"no such scenario (built-in: {', '.join(builtin_names())})")


def load(name_or_path: str) -> Scenario:
    """Load and validate a scenario; :class:`SpecError` names the file and key on any problem."""
    path = resolve(name_or_path)
    where = str(path)
    raw = load_toml(path)
    top = read_table(raw, TOP_SPEC, where)
    sim = read_table(top["sim"], SIM_SPEC, where, "sim.")
    domain = read_table(top["domain"], DOMAIN_SPEC, where, "domain.")
    if domain["sizing"] == "fixed" and (domain["a_m"] <= 0 or domain["b_m"] <= 0):
        raise SpecError(where, "domain.a_m", "sizing = 'fixed' needs a_m > 0 and b_m > 0")
    vehicles = []
    for k, item in enumerate(top["vehicles"]):
        pre = f"vehicles[{k}]."
        vals = read_table(item, VEHICLE_SPEC, where, pre)
        vals["legs"] = tuple(read_table(leg, LEG_SPEC, where, f"{pre}legs[{j}].")
                             for j, leg in enumerate(vals["legs"]))
        vals["waypoints"] = tuple(read_table(w, WAYPOINT_SPEC, where, f"{pre}waypoints[{j}].")
                                  for j, w in enumerate(vals["waypoints"]))
        if vals["legs"] and vals["waypoints"]:
            raise SpecError(where, pre + "legs", "give legs or waypoints, not both")
        vehicles.append(VehicleSpec(**vals))
    owns = [v for v in vehicles if v.role == "ownship"]
    if len(owns) != 1:
        raise SpecError(where, "vehicles", f"need exactly one role = 'ownship', found {len(owns)}")
    if not any(v.role == "intruder" for v in vehicles):
        raise SpecError(where, "vehicles", "need at least one role = 'intruder'")
    own = owns[0]
    if (own.goal_x_east_m is None) != (own.goal_y_north_m is None):
        raise SpecError(where, "vehicles.goal_y_north_m", "give both goal coordinates or neither")
    ids = [v.id for v in vehicles]
    if len(set(ids)) != len(ids):
        raise SpecError(where, "vehicles.id", "ids must be unique")
    return Scenario(top["name"], top["description"], top["source"], where, sim, domain,
                    tuple(vehicles))
