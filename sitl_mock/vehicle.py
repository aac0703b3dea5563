"""The own-ship: state, arming, modes and what each mode makes it do.

Motion goes through ``evo.kinematics.step`` (turn-rate, acceleration and climb limits, wind),
exactly as in the offline simulator. Each mode's controller picks a desired *ground* velocity;
the air-relative command handed to ``step`` subtracts the wind, as an autopilot's position
controller would.

A copter's velocity setpoints (GUIDED / OFFBOARD) are followed as its autopilot follows them:
through the response fitted to ArduCopter or PX4 SITL (``sitl_mock/response.py``, issue 11:
a small undershoot, lags, an acceleration limit), not exactly. ``Vehicle.calibrated = False``
brings back the exact model (a setpoint reached at the scenario's limits, no undershoot).

Frames: the local plane is x east, y north, z up (m) about the scenario origin; ground is z = 0.
Yaw is NED (radians clockwise from north), as MAVLink reports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from evo import kinematics
from sitl_mock.flavours import Behaviour, Flavour, Mode
from sitl_mock.params import ParamTable
from sitl_mock.response import Tracker
from sitl_mock.setpoints import StreamMonitor, Target
from sitl_mock.wire import M

GRAVITY_M_S2 = 9.81
HOLD_RADIUS_PLANE_M = 80.0
#: Altitude hold: climb rate = altitude error / this (s), then clipped to the climb limits.
ALT_TIME_CONSTANT_S = 1.0
#: A turn-rate limit that never binds: a tracked velocity already carries the autopilot's own
#: dynamics, and a copter's course can jump (a velocity through zero reverses it).
FREE_TURN_RAD_S = 1e6


@dataclass(frozen=True, slots=True)
class Intent:
    """What a mode asks for in one step: a ground velocity (m/s), an altitude to hold (m, up;
    None = the current one) or a climb rate (m/s, up; wins over up_m), and a NED yaw."""

    north_m_s: float = 0.0
    east_m_s: float = 0.0
    up_m: float | None = None
    climb_m_s: float | None = None
    yaw_rad: float | None = None


#: Straight down at the descent limit (land, and the end of RTL).
DESCEND = Intent(climb_m_s=-math.inf)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item in the local plane (command: MAV_CMD_NAV_*)."""

    command: int
    east_m: float
    north_m: float
    up_m: float


@dataclass(slots=True)
class PlaneGuided:
    """ArduPlane GUIDED slews (MAV_CMD_GUIDED_CHANGE_*); None = keep current."""

    course_rad: float | None = None     # NED
    speed_m_s: float | None = None
    up_m: float | None = None


@dataclass
class Vehicle:
    """Own-ship state. ``step`` advances it; commands and setpoints change its intent."""

    flavour: Flavour
    params: ParamTable
    kin: kinematics.State
    limits: kinematics.Limits
    mode: Mode
    armed: bool = False
    landed: bool = True
    yaw_rad: float = 0.0
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_east_m_s: float = 0.0
    wind_north_m_s: float = 0.0
    target: Target | None = None
    setpoints: StreamMonitor = field(default_factory=StreamMonitor)
    mission: list[MissionItem] = field(default_factory=list)
    mission_seq: int = 0
    takeoff_up_m: float = 0.0
    plane: PlaneGuided = field(default_factory=PlaneGuided)
    gps_ok: bool = True
    events: list[str] = field(default_factory=list)   # STATUSTEXT to send, drained by the mock
    #: Velocity setpoints through the autopilot's fitted response (False: exactly; issue 11).
    calibrated: bool = True
    _turn_rad_s: float = 0.0
    _tracker: Tracker | None = field(default=None, repr=False)

    # ---------------------------------------------------------------- state changes

    def set_mode(self, mode: Mode, why: str = "") -> None:
        if mode != self.mode:
            self.mode = mode
            if mode.behaviour is Behaviour.MISSION:
                self.mission_seq = min(self.mission_seq, max(len(self.mission) - 1, 0))
            if why:
                self.events.append(f"{mode.name}: {why}")

    def arm(self) -> None:
        self.armed = True
        self.home = (self.kin.x_m, self.kin.y_m, self.kin.z_m if self.landed else self.home[2])

    def disarm(self) -> None:
        self.armed = False
        self.target = None

    def start_takeoff(self, up_m: float) -> None:
        self.takeoff_up_m = up_m
        self.landed = False

    @property
    def cruise_m_s(self) -> float:
        """Horizontal cruise speed from the flavour's own parameter (m/s)."""
        px4 = self.flavour.autopilot == "px4"
        if self.plane_frame:
            return self.params["FW_AIRSPD_TRIM"] if px4 else self.params["TRIM_ARSPD_CM"] / 100
        return self.params["MPC_XY_CRUISE"] if px4 else self.params["WPNAV_SPEED"] / 100

    @property
    def behaviour(self) -> Behaviour:
        return self.mode.behaviour

    @property
    def plane_frame(self) -> bool:
        return self.flavour.frame == "plane"

    @property
    def velocity_ned(self) -> tuple[float, float, float]:
        k = self.kin
        if self.landed:
            return 0.0, 0.0, 0.0
        vn = k.speed_m_s * math.sin(k.heading_rad) + self.wind_north_m_s
        ve = k.speed_m_s * math.cos(k.heading_rad) + self.wind_east_m_s
        return vn, ve, -k.climb_m_s

    @property
    def relative_alt_m(self) -> float:
        return self.kin.z_m - self.home[2]

    @property
    def roll_rad(self) -> float:
        return math.atan2(self.kin.speed_m_s * self._turn_rad_s, GRAVITY_M_S2)

    # ---------------------------------------------------------------- one step

    def step(self, t_s: float, dt_s: float) -> None:
        """Advance by ``dt_s``: mode logic (timeouts, arrivals), then kinematics."""
        self._check_timeouts(t_s)
        if self.landed and self.armed and self._lifting_off():
            self.landed = False
        if self.landed or not self.armed:
            self.kin = replace(self.kin, speed_m_s=0.0, climb_m_s=0.0)
            self._turn_rad_s = 0.0
            return
        want = self._desired(t_s, dt_s)
        self._move(want, dt_s)
        self._steer_yaw(want.yaw_rad, dt_s)
        self._check_touchdown()

    def _lifting_off(self) -> bool:
        """PX4 OFFBOARD takes off on an upward setpoint; ArduPilot needs NAV_TAKEOFF first."""
        tgt = self.target
        if self.flavour.autopilot != "px4" or self.behaviour is not Behaviour.GUIDED or not tgt:
            return False
        if tgt.has_velocity:
            return (tgt.vd_m_s or 0.0) < -0.1
        return tgt.up_m is not None and tgt.up_m > self.kin.z_m + 0.2

    def _check_timeouts(self, t_s: float) -> None:
        tgt = self.target
        if self.flavour.autopilot == "px4":
            last = self.setpoints.last_s()
            if (self.behaviour is Behaviour.GUIDED and self.armed
                    and (last is None or t_s - last > self.params["COM_OF_LOSS_T"])):
                self.set_mode(self.flavour.mode_for(Behaviour.HOLD), "offboard setpoints lost")
        elif tgt is not None and not tgt.has_position:
            if t_s - tgt.t_s > self.params["GUID_TIMEOUT"]:
                self.target = None
                self.events.append("GUIDED: setpoint timeout, stopping")

    def _desired(self, t_s: float, dt_s: float) -> Intent:
        """What the current mode asks for this step."""
        b = self.behaviour
        if b is Behaviour.GUIDED:
            return self._guided()
        if b is Behaviour.MISSION:
            return self._mission()
        if b is Behaviour.RTL:
            return self._rtl()
        if b is Behaviour.LAND:
            return DESCEND
        if b is Behaviour.TAKEOFF:
            return self._takeoff()
        if b is Behaviour.MANUAL:        # no pilot: keep the current velocity
            vn, ve, _ = self.velocity_ned
            return Intent(vn, ve)
        return self._hold()

    def _hold(self) -> Intent:
        return self._plane_circle() if self.plane_frame else Intent()

    def _plane_circle(self) -> Intent:
        speed = max(self.cruise_m_s, 1.0)
        course = self._course_ned() + speed / HOLD_RADIUS_PLANE_M * 0.5
        return Intent(speed * math.cos(course), speed * math.sin(course))

    def _course_ned(self) -> float:
        return math.pi / 2 - self.kin.heading_rad

    def _guided(self) -> Intent:
        tgt = self.target
        if tgt is None:
            return self._plane_slew() if self.plane_frame else self._hold()
        if tgt.has_position:
            vn, ve = self._toward(tgt.east_m, tgt.north_m, self.cruise_m_s)
            if tgt.has_velocity:        # position + velocity: the velocity is a feed-forward
                vn, ve = vn + tgt.vn_m_s, ve + tgt.ve_m_s
            return Intent(vn, ve, up_m=tgt.up_m, yaw_rad=tgt.yaw_rad)
        return Intent(tgt.vn_m_s, tgt.ve_m_s, climb_m_s=-tgt.vd_m_s, yaw_rad=tgt.yaw_rad)

    def _plane_slew(self) -> Intent:
        p = self.plane
        if p.course_rad is None and p.speed_m_s is None and p.up_m is None:
            return self._plane_circle()
        course = self._course_ned() if p.course_rad is None else p.course_rad
        speed = self.kin.speed_m_s if p.speed_m_s is None else p.speed_m_s
        return Intent(speed * math.cos(course), speed * math.sin(course), up_m=p.up_m)

    def _toward(self, east_m: float, north_m: float, max_m_s: float) -> tuple[float, float]:
        """Ground velocity (north, east) toward a point: slowing within 2 * max (copter)."""
        de, dn = east_m - self.kin.x_m, north_m - self.kin.y_m
        dist = math.hypot(de, dn)
        if dist < 1e-6:
            return 0.0, 0.0
        speed = max_m_s if self.plane_frame else min(max_m_s, 0.5 * dist)
        return speed * dn / dist, speed * de / dist

    def _mission(self) -> Intent:
        while self.mission_seq < len(self.mission):
            item = self.mission[self.mission_seq]
            if item.command == M.MAV_CMD_NAV_LAND:
                return DESCEND
            if item.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                return self._rtl()
            if item.command == M.MAV_CMD_NAV_TAKEOFF:
                if self.kin.z_m < item.up_m - 0.5:
                    return Intent(up_m=item.up_m)
            elif math.hypot(item.east_m - self.kin.x_m, item.north_m - self.kin.y_m) > \
                    self._accept_radius_m():
                vn, ve = self._toward(item.east_m, item.north_m, self.cruise_m_s)
                return Intent(vn, ve, up_m=item.up_m)
            self.mission_seq += 1
            self.events.append(f"Reached item {self.mission_seq - 1}")
        if self.flavour.autopilot == "px4":      # ArduPilot stays in AUTO, loitering
            self.set_mode(self.flavour.mode_for(Behaviour.HOLD), "mission finished")
        return self._hold()

    def _accept_radius_m(self) -> float:
        if self.flavour.autopilot == "px4":
            return self.params["NAV_ACC_RAD"]
        return self.params["WPNAV_RADIUS"] / 100.0

    def _rtl(self) -> Intent:
        """Climb to the return altitude, fly home, land (a plane circles home)."""
        px4 = self.flavour.autopilot == "px4"
        rtl_up = self.home[2] + (self.params["RTL_RETURN_ALT"] if px4
                                 else self.params["RTL_ALT"] / 100.0)
        dist = math.hypot(self.home[0] - self.kin.x_m, self.home[1] - self.kin.y_m)
        if self.plane_frame and dist < HOLD_RADIUS_PLANE_M:
            return self._plane_circle()
        if dist > 2.0 or self.plane_frame:
            vn, ve = self._toward(self.home[0], self.home[1], self.cruise_m_s)
            return Intent(vn, ve, up_m=max(self.kin.z_m, rtl_up))
        return DESCEND

    def _takeoff(self) -> Intent:
        if self.kin.z_m >= self.takeoff_up_m - 0.2:
            if self.flavour.autopilot == "px4":
                self.set_mode(self.flavour.mode_for(Behaviour.HOLD), "takeoff complete")
            return self._hold()
        return Intent(up_m=self.takeoff_up_m)

    def _max_climb_m_s(self, up: bool) -> float:
        if self.flavour.autopilot == "px4":
            v = self.params["MPC_Z_V_AUTO_UP" if up else "MPC_Z_V_AUTO_DN"]
        else:
            v = self.params["WPNAV_SPEED_UP" if up else "WPNAV_SPEED_DN"] / 100.0
        return min(v, self.limits.climb_rate_m_s)

    def _move(self, want: Intent, dt_s: float) -> None:
        """One kinematics step toward ``want``: wind taken out, climb within the limits."""
        if want.climb_m_s is not None:
            climb = want.climb_m_s
        elif want.up_m is not None:
            climb = (want.up_m - self.kin.z_m) / max(dt_s, ALT_TIME_CONSTANT_S)
        else:
            climb = 0.0
        climb = max(-self._max_climb_m_s(False), min(self._max_climb_m_s(True), climb))
        ground_n, ground_e = want.north_m_s, want.east_m_s
        limits = self.limits
        tracker = self._tracking()
        if tracker is not None:     # the autopilot's own velocity response (issue 11)
            ground_n, ground_e = tracker.step(ground_n, ground_e, dt_s)
            limits = replace(limits, turn_rate_rad_s=FREE_TURN_RAD_S, accel_m_s2=math.inf)
        air_n, air_e = ground_n - self.wind_north_m_s, ground_e - self.wind_east_m_s
        speed = math.hypot(air_n, air_e)
        heading = math.atan2(air_n, air_e) if speed > 0.05 else self.kin.heading_rad
        if self.plane_frame:
            speed = max(speed, 0.6 * self.cruise_m_s)  # a plane cannot stop
        before = self.kin.heading_rad
        self.kin = kinematics.step(self.kin, heading, speed, limits, dt_s,
                                   climb_cmd_m_s=climb, wind_x_m_s=self.wind_east_m_s,
                                   wind_y_m_s=self.wind_north_m_s)
        self._turn_rad_s = math.remainder(self.kin.heading_rad - before, 2 * math.pi) / dt_s

    def _tracking(self) -> Tracker | None:
        """The response tracker while a copter follows a velocity setpoint, else None.

        No setpoint yet (GUIDED just entered) or none any more (GUID_TIMEOUT) is a setpoint of
        zero: the autopilot brakes at its own limits, it does not stop dead (issue 11). The
        tracker starts from the velocity flown when it takes over, as the controller does."""
        resp = self.flavour.response if self.calibrated else None
        tgt = self.target
        if (resp is None or self.behaviour is not Behaviour.GUIDED
                or (tgt is not None and tgt.has_position)):
            self._tracker = None
            return None
        if self._tracker is None:
            # The scenario's acceleration limit, where it has one, bounds the autopilot's too.
            resp = replace(resp, accel_max_m_s2=min(resp.accel_max_m_s2,
                                                    self.limits.accel_m_s2))
            vn, ve, _ = self.velocity_ned
            self._tracker = Tracker(resp, vn, ve)
        return self._tracker

    def _yaw_rate_rad_s(self) -> float:
        """The autopilot's own yaw rate while it tracks a velocity setpoint, else the
        scenario's turn rate."""
        if self._tracker is not None:
            return math.radians(self._tracker.response.yaw_rate_deg_s)
        return self.limits.turn_rate_rad_s

    def _steer_yaw(self, yaw: float | None, dt_s: float) -> None:
        if self.plane_frame or (yaw is None and self.kin.speed_m_s > 0.5):
            self.yaw_rad = self._course_ned() % (2 * math.pi)
            return
        tgt = self.target
        if yaw is None and tgt is not None and tgt.yaw_rate_rad_s is not None \
                and self.behaviour is Behaviour.GUIDED:
            yaw = self.yaw_rad + tgt.yaw_rate_rad_s * dt_s
        if yaw is None:
            return
        max_step = self._yaw_rate_rad_s() * dt_s
        d = math.remainder(yaw - self.yaw_rad, 2 * math.pi)
        self.yaw_rad = (self.yaw_rad + max(-max_step, min(max_step, d))) % (2 * math.pi)

    def _check_touchdown(self) -> None:
        if self.kin.z_m <= self.home[2] and self.kin.climb_m_s <= 0 and not self.plane_frame:
            self.kin = replace(self.kin, z_m=self.home[2], speed_m_s=0.0, climb_m_s=0.0)
            self.landed = True
            if self.behaviour in (Behaviour.LAND, Behaviour.RTL, Behaviour.MISSION):
                self.disarm()
                self.events.append("Landed, disarmed")
