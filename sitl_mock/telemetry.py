"""Telemetry messages built from the own-ship's state (the units MAVLink wants on the wire)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_mock.flavours import Behaviour
from sitl_mock.geo import Origin
from sitl_mock.vehicle import Vehicle
from sitl_mock.wire import M

#: Sensors present, enabled and healthy: gyro, accel, mag, abs pressure, GPS, pre-arm check.
SENSORS = 0x1000002F
GPS_BIT = 0x20
FIRMWARE = (1 << 24) | (15 << 16) | (0 << 8) | 255        # 1.15.0 official
AP_FIRMWARE = (4 << 24) | (5 << 16) | (7 << 8) | 255       # 4.5.7 official
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)


@dataclass
class Context:
    """What every builder needs besides the vehicle: times and the geodetic origin."""

    vehicle: Vehicle
    origin: Origin
    t_s: float
    boot_t_s: float
    step: int
    _geo: tuple[int, tuple[float, float, float]] | None = None

    @property
    def time_boot_ms(self) -> int:
        return int((self.t_s - self.boot_t_s) * 1000) & 0xFFFFFFFF

    @property
    def time_usec(self) -> int:
        return int((self.t_s - self.boot_t_s) * 1e6)

    def geodetic(self) -> tuple[float, float, float]:
        """(lat, lon, alt AMSL) of the own-ship, computed once per step (pymap3d is slow)."""
        if self._geo is None or self._geo[0] != self.step:
            k = self.vehicle.kin
            self._geo = (self.step, self.origin.to_geodetic(k.x_m, k.y_m, k.z_m))
        return self._geo[1]


def _cdeg(course_rad: float) -> int:
    return int(round(math.degrees(course_rad) * 100)) % 36000


def heartbeat(c: Context) -> M.MAVLink_heartbeat_message:
    v = c.vehicle
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0)
    state = M.MAV_STATE_ACTIVE if v.armed else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(v.flavour.mav_type, v.flavour.mav_autopilot, base,
                                       v.mode.custom_mode, state, 3)


def sys_status(c: Context) -> M.MAVLink_sys_status_message:
    health = SENSORS if c.vehicle.gps_ok else SENSORS & ~GPS_BIT
    remaining = max(0, 100 - int(c.t_s / 36))
    return M.MAVLink_sys_status_message(SENSORS, SENSORS, health, 300, 16000, 1000, remaining,
                                        0, 0, 0, 0, 0, 0)


def gps_raw_int(c: Context) -> M.MAVLink_gps_raw_int_message:
    v = c.vehicle
    if not v.gps_ok:
        return M.MAVLink_gps_raw_int_message(c.time_usec, M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0,
                                             65535, 65535, 65535, 65535, 0)
    lat, lon, alt = c.geodetic()
    vn, ve, _ = v.velocity_ned
    return M.MAVLink_gps_raw_int_message(
        c.time_usec, M.GPS_FIX_TYPE_3D_FIX, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
        80, 120, int(math.hypot(vn, ve) * 100), _cdeg(math.atan2(ve, vn)), 12)


def global_position_int(c: Context) -> M.MAVLink_global_position_int_message | None:
    v = c.vehicle
    if not v.gps_ok:
        return None
    lat, lon, alt = c.geodetic()
    vn, ve, vd = v.velocity_ned
    return M.MAVLink_global_position_int_message(
        c.time_boot_ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
        int(v.relative_alt_m * 1000), _i16(vn * 100), _i16(ve * 100), _i16(vd * 100),
        _cdeg(v.yaw_rad))


def _i16(x: float) -> int:
    return max(-32768, min(32767, int(round(x))))


def local_position_ned(c: Context) -> M.MAVLink_local_position_ned_message:
    v = c.vehicle
    vn, ve, vd = v.velocity_ned
    return M.MAVLink_local_position_ned_message(c.time_boot_ms, v.kin.y_m, v.kin.x_m, -v.kin.z_m,
                                                vn, ve, vd)


def attitude(c: Context) -> M.MAVLink_attitude_message:
    v = c.vehicle
    yaw = math.remainder(v.yaw_rad, 2 * math.pi)
    return M.MAVLink_attitude_message(c.time_boot_ms, v.roll_rad, 0.0, yaw, 0.0, 0.0,
                                      -v._turn_rad_s)


def vfr_hud(c: Context) -> M.MAVLink_vfr_hud_message:
    v = c.vehicle
    vn, ve, vd = v.velocity_ned
    alt = c.origin.alt_m + v.kin.z_m
    heading = int(round(math.degrees(v.yaw_rad))) % 360
    throttle = 0 if v.landed else 50
    return M.MAVLink_vfr_hud_message(v.kin.speed_m_s, math.hypot(vn, ve), heading, throttle,
                                     alt, -vd)


def extended_sys_state(c: Context) -> M.MAVLink_extended_sys_state_message:
    v = c.vehicle
    if v.landed:
        landed = M.MAV_LANDED_STATE_ON_GROUND
    elif v.behaviour is Behaviour.LAND or (v.behaviour is Behaviour.RTL and v.kin.climb_m_s < 0
                                           and v.kin.speed_m_s < 0.5):
        landed = M.MAV_LANDED_STATE_LANDING
    elif v.behaviour is Behaviour.TAKEOFF:
        landed = M.MAV_LANDED_STATE_TAKEOFF
    else:
        landed = M.MAV_LANDED_STATE_IN_AIR
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)


def home_position(c: Context) -> M.MAVLink_home_position_message:
    e, n, u = c.vehicle.home
    lat, lon, alt = c.origin.to_geodetic(e, n, u)
    return M.MAVLink_home_position_message(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                           n, e, -u, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                           c.time_usec)


def mission_current(c: Context) -> M.MAVLink_mission_current_message:
    v = c.vehicle
    return M.MAVLink_mission_current_message(v.mission_seq, len(v.mission))


def autopilot_version(c: Context) -> M.MAVLink_autopilot_version_message:
    px4 = c.vehicle.flavour.autopilot == "px4"
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FIRMWARE if px4 else AP_FIRMWARE, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
        0x26AC if px4 else 0x1209, 0x0011 if px4 else 0x5740, 0x5349544C4D4F434B)


#: message id -> builder; these are the messages a stream or REQUEST_MESSAGE can produce.
BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
