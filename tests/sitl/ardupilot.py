"""ArduPilot flows for the SITL tests: mode numbers, get airborne, fly an AUTO leg (issue 11).

The harness (``tests/sitl/harness.py``) is autopilot-agnostic; this is what is ArduPilot's:
Copter and Plane custom mode numbers, take-off in GUIDED (Copter) or an AUTO take-off (Plane),
and the mission leg each encounter is flown on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from pymavlink import mavutil

from tests.sitl.harness import Mavlink, Origin, mission_item

MAV = mavutil.mavlink

COPTER = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9,
          "POSHOLD": 16, "BRAKE": 17}
PLANE = {"MANUAL": 0, "CIRCLE": 1, "FBWA": 5, "AUTO": 10, "RTL": 11, "LOITER": 12,
         "TAKEOFF": 13, "GUIDED": 15}
#: The modes an autopilot holds in (a hand-back while a conflict is on may go to one: issue 11).
COPTER_HOLDS = {COPTER["LOITER"], COPTER["BRAKE"], COPTER["POSHOLD"]}
PLANE_HOLDS = {PLANE["LOITER"], PLANE["CIRCLE"]}

ALT_M = 30.0  # copter cruise altitude above home
CRUISE_M_S = 8.0  # WPNAV_SPEED 800 (tests/sitl/launch.py)
PLANE_ALT_M = 80.0
PLANE_CRUISE_M_S = 22.0  # AIRSPEED_CRUISE of plane.parm; no wind in SITL: ground speed too


@dataclass(frozen=True)
class Leg:
    """A straight AUTO leg: from (north, east) on ``course_deg`` for ``length_m``."""

    north_m: float
    east_m: float
    course_deg: float
    length_m: float

    def point(self, along_m: float, right_m: float = 0.0) -> tuple[float, float]:
        c, s = math.cos(math.radians(self.course_deg)), math.sin(math.radians(self.course_deg))
        return (self.north_m + along_m * c - right_m * s, self.east_m + along_m * s + right_m * c)

    def frame(self, along_m_s: float, right_m_s: float) -> tuple[float, float]:
        """A velocity given along/right of the leg, as (north, east) m/s."""
        c, s = math.cos(math.radians(self.course_deg)), math.sin(math.radians(self.course_deg))
        return along_m_s * c - right_m_s * s, along_m_s * s + right_m_s * c


def copter_take_off(gcs: Mavlink, alt_m: float = ALT_M, timeout_wall_s: float = 60.0) -> None:
    """GUIDED, arm, NAV_TAKEOFF to ``alt_m``; returns when within 2 m of it."""
    gcs.wait_until(lambda: gcs.statustext_seen("using GPS"), timeout_wall_s, "EKF using GPS")
    gcs.set_mode(COPTER["GUIDED"])
    deadline = time.monotonic() + timeout_wall_s
    while True:
        gcs.arm(timeout_wall_s=max(1.0, deadline - time.monotonic()))
        gcs.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
        try:
            gcs.wait_until(lambda: (f := gcs.last_fix()) is not None and f.rel_alt_m > 1.0, 5.0,
                           "climbing")
            break
        except TimeoutError:  # disarmed itself (take-off refused or too late): again
            if time.monotonic() > deadline:
                raise
    gcs.wait_until(lambda: (f := gcs.last_fix()) is not None and f.rel_alt_m > alt_m - 2.0,
                   timeout_wall_s, "take-off altitude")


def fly_leg(gcs: Mavlink, origin: Origin, leg: Leg, alt_m: float = ALT_M,
            auto_mode: int = COPTER["AUTO"], speed_m_s: float | None = CRUISE_M_S) -> None:
    """Upload a two-waypoint mission (the leg's start, its end) and switch to AUTO.

    ``speed_m_s`` adds DO_CHANGE_SPEED first (None: the vehicle's cruise parameter). Through
    GUIDED: an AUTO that has finished its mission does not start a new one by itself.
    """
    guided = COPTER["GUIDED"] if auto_mode == COPTER["AUTO"] else PLANE["GUIDED"]
    mode = gcs.mode
    if mode is not None and mode.custom_mode == auto_mode:
        gcs.set_mode(guided)
    items = [mission_item(gcs.mav, origin, MAV.MAV_CMD_NAV_WAYPOINT, *leg.point(0), alt_m)]
    if speed_m_s is not None:
        items.append(mission_item(gcs.mav, origin, MAV.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0,
                                  params=(1, speed_m_s, -1, 0), frame=MAV.MAV_FRAME_MISSION))
    items.append(mission_item(gcs.mav, origin, MAV.MAV_CMD_NAV_WAYPOINT,
                              *leg.point(leg.length_m), alt_m))
    # seq 0 is the home position on ArduPilot: a placeholder the autopilot overwrites
    home = mission_item(gcs.mav, origin, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0)
    gcs.upload_mission([home, *items])
    gcs.send(lambda m: m.mission_set_current_encode(gcs.target_sysid, 1, 1))
    gcs.set_mode(auto_mode)


def plane_take_off(gcs: Mavlink, origin: Origin, alt_m: float = PLANE_ALT_M,
                   timeout_wall_s: float = 90.0) -> None:
    """An AUTO mission: NAV_TAKEOFF to ``alt_m``, then north; armed in AUTO. Returns once
    above ``alt_m`` - 10 m and past the take-off item."""
    gcs.wait_until(lambda: gcs.statustext_seen("using GPS"), timeout_wall_s, "EKF using GPS")
    home = mission_item(gcs.mav, origin, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0)
    takeoff = mission_item(gcs.mav, origin, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, alt_m,
                           params=(15.0,))
    north = mission_item(gcs.mav, origin, MAV.MAV_CMD_NAV_WAYPOINT, 3000.0, 0.0, alt_m)
    gcs.upload_mission([home, takeoff, north])
    gcs.send(lambda m: m.mission_set_current_encode(gcs.target_sysid, 1, 1))
    gcs.set_mode(PLANE["AUTO"])
    gcs.arm(timeout_wall_s)
    gcs.wait_until(lambda: (f := gcs.last_fix()) is not None and f.rel_alt_m > alt_m - 10.0,
                   timeout_wall_s, "take-off altitude")
