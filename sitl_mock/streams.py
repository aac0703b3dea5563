"""Message streams of one channel: default rates, SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM.

Rates are in simulated time, so at ``--speedup 20`` a 10 Hz stream arrives at 200 Hz of wall
time and still 10 per simulated second. Each endpoint has its own schedule, as each
autopilot channel (serial port, UDP instance) does.
"""

from __future__ import annotations

from sitl_mock.wire import M

#: message id -> rate (Hz) when nothing was asked: close to PX4's onboard / ArduPilot SITL's.
DEFAULT_RATES_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
}

#: ArduPilot's REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*) for the messages we stream.
DATA_STREAM_GROUPS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_MISSION_CURRENT),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                               M.MAVLINK_MSG_ID_HOME_POSITION),
}

#: HEARTBEAT is not a stream on ArduPilot: it goes at 1 Hz whatever is asked.
_FIXED = {M.MAVLINK_MSG_ID_HEARTBEAT}


class Schedule:
    """Which messages are due at a simulated time, and how often each one goes."""

    def __init__(self, autopilot: str) -> None:
        self.autopilot = autopilot
        self.reset(0.0)

    def reset(self, t_s: float) -> None:
        self.interval_s = {mid: 1.0 / hz for mid, hz in DEFAULT_RATES_HZ.items()}
        self._next_s = {mid: t_s for mid in self.interval_s}

    def due(self, t_s: float) -> list[int]:
        out = []
        for mid, interval in self.interval_s.items():
            nxt = self._next_s.get(mid, t_s)
            if interval > 0 and t_s + 1e-9 >= nxt:
                out.append(mid)
                # Hold the rate in simulated time; after a stall, restart rather than burst.
                self._next_s[mid] = nxt + interval if nxt + interval > t_s else t_s + interval
        return out

    def rate_hz(self, msg_id: int) -> float:
        interval = self.interval_s.get(msg_id, 0.0)
        return 1.0 / interval if interval > 0 else 0.0

    def set_interval_us(self, msg_id: int, interval_us: float, t_s: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 default, > 0 microseconds. False: can't."""
        if msg_id not in DEFAULT_RATES_HZ:
            return False
        if self.autopilot == "ardupilot" and msg_id in _FIXED:
            return False
        if interval_us < 0:
            self.interval_s[msg_id] = 0.0
        elif interval_us == 0:
            self.interval_s[msg_id] = 1.0 / DEFAULT_RATES_HZ[msg_id]
        else:
            self.interval_s[msg_id] = interval_us / 1e6
        self._next_s[msg_id] = t_s
        return True

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, t_s: float) -> None:
        """REQUEST_DATA_STREAM (ArduPilot only; PX4 ignores the message)."""
        if self.autopilot != "ardupilot":
            return
        groups = DATA_STREAM_GROUPS.keys() if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for mid in DATA_STREAM_GROUPS.get(g, ()):
                self.interval_s[mid] = 1.0 / rate_hz if start and rate_hz > 0 else 0.0
                self._next_s[mid] = t_s
