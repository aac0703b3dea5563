"""Setpoints as ArduPilot GUIDED and PX4 OFFBOARD treat them (type masks, frames, timeouts)."""

from __future__ import annotations

import math
import threading
import time

import pytest

from tests.sitl_mock.helpers import M, wait_until

VEL_YAW = 0x09C7          # 2503: velocity + yaw
VEL_YAW_RATE = 0x05C7     # 1479: velocity + yaw rate
POS_YAW = 0x09F8          # 2552: position + yaw
YAW_ONLY = 0x0BFF & ~0x400


def send_local(c, vx=0.0, vy=0.0, vz=0.0, x=0.0, y=0.0, z=0.0, mask=VEL_YAW,
               frame=M.MAV_FRAME_LOCAL_NED, yaw=0.0, yaw_rate=0.0):
    c.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, x, y, z, vx, vy, vz,
                                             0, 0, 0, yaw, yaw_rate)


class Streamer:
    """Sends a setpoint at ``rate_hz`` from a thread until stopped (like MAVSDK offboard)."""

    def __init__(self, c, rate_hz: float, **kw) -> None:
        self.c, self.period, self.kw = c, 1.0 / rate_hz, kw
        self._stop = threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            send_local(self.c, **self.kw)

    def stop(self) -> None:
        self._stop.set()
        self.t.join(2)


def velocity(rm):
    return rm.call(lambda: rm.mock.vehicle.velocity_ned)


def test_ardupilot_ignores_setpoints_outside_guided(run_mock, client):
    rm = run_mock(autopilot="ardupilot")        # flying AUTO
    c = client(rm.port())
    send_local(c, vx=5.0)
    assert wait_until(lambda: rm.call(lambda: rm.mock.rejected_setpoints) == 1, 2)
    assert rm.call(lambda: rm.mock.vehicle.target) is None


def exact(rm):
    """The exact vehicle model (issue 11): these tests time the protocol (timeouts, mode
    entry), which the fitted response's seconds-long slow-down from 20 m/s would blur."""
    rm.call(lambda: setattr(rm.mock.vehicle, "calibrated", False))


def test_ardupilot_guided_velocity_moves_then_stops_after_guid_timeout(run_mock, client):
    rm = run_mock(autopilot="ardupilot", speedup=4.0)
    exact(rm)
    c = client(rm.port())
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    t_sent = rm.call(lambda: rm.mock.t_s)
    send_local(c, vx=6.0, vy=0.0)              # north 6 m/s, once
    assert wait_until(lambda: abs(velocity(rm)[0] - 6.0) < 0.2, 2)
    assert wait_until(lambda: math.hypot(*velocity(rm)[:2]) < 0.1, 3)
    stopped_at = rm.call(lambda: rm.mock.t_s)
    assert 3.0 <= stopped_at - t_sent <= 3.5              # GUID_TIMEOUT = 3 s


def test_ardupilot_velocity_yaw_rate_mask_is_accepted(run_mock, client):
    rm = run_mock(autopilot="ardupilot")
    c = client(rm.port())
    c.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    send_local(c, vx=0.0, vy=3.0, mask=VEL_YAW_RATE, yaw_rate=0.5)
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.target) is not None, 2)
    tgt = rm.call(lambda: rm.mock.vehicle.target)
    assert tgt.ve_m_s == 3.0 and tgt.yaw_rad is None and tgt.yaw_rate_rad_s == 0.5


def test_yaw_only_setpoint_is_rejected_and_ardupilot_holds(run_mock, client):
    rm = run_mock(autopilot="ardupilot")
    c = client(rm.port())
    c.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    send_local(c, vx=5.0)
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.target) is not None, 2)
    send_local(c, mask=0x0DFF & ~0x400 | 0x800, yaw=1.0)     # everything ignored but yaw
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.target) is None, 2)
    assert rm.call(lambda: rm.mock.bad.counts["setpoint rejected"]) == 1


@pytest.mark.parametrize(("autopilot", "rejected"), [("px4", 1), ("ardupilot", 0)])
def test_px4_rejects_offset_frames_that_ardupilot_accepts(run_mock, client, autopilot, rejected):
    rm = run_mock(autopilot=autopilot)
    c = client(rm.port())
    if autopilot == "ardupilot":
        c.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    send_local(c, x=10, y=0, z=0, mask=POS_YAW, frame=M.MAV_FRAME_LOCAL_OFFSET_NED)
    assert wait_until(lambda: rm.call(lambda: rm.mock.rejected_setpoints) == rejected and
                      (rejected or rm.call(lambda: rm.mock.vehicle.target) is not None), 2)


def test_px4_offboard_needs_a_2hz_stream_first(run_mock, client):
    rm = run_mock(autopilot="px4")
    exact(rm)
    c = client(rm.port())
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    send_local(c, vx=2.0)                                  # one setpoint is not a stream
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    slow = Streamer(c, 1.0, vx=2.0)                        # 1 Hz is too slow
    time.sleep(2.2)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    slow.stop()
    fast = Streamer(c, 10.0, vx=2.0, vy=-1.0)
    try:
        time.sleep(0.4)
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_ACCEPTED
        assert wait_until(lambda: abs(velocity(rm)[0] - 2.0) < 0.2
                          and abs(velocity(rm)[1] + 1.0) < 0.2, 4)
    finally:
        fast.stop()


def test_px4_offboard_loss_for_1s_fails_safe_to_hold(run_mock, client):
    rm = run_mock(autopilot="px4")
    c = client(rm.port())
    s = Streamer(c, 20.0, vx=3.0)
    time.sleep(0.3)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6).result == M.MAV_RESULT_ACCEPTED
    time.sleep(0.5)
    assert rm.call(lambda: rm.mock.vehicle.mode.name) == "OFFBOARD"
    s.stop()
    last = rm.call(lambda: rm.mock.vehicle.setpoints.last_s())
    hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1 and
                m.custom_mode == (4 << 16) | (3 << 24))
    assert hb is not None
    held_at = rm.call(lambda: rm.mock.t_s)
    assert 1.0 <= held_at - last <= 1.3                   # COM_OF_LOSS_T = 1 s
    texts = [m.text for m in c.log if m.get_type() == "STATUSTEXT"]
    assert any("setpoints lost" in t for t in texts)


def test_global_int_position_target_is_flown_to(run_mock, client):
    rm = run_mock(autopilot="ardupilot", speedup=10.0)
    c = client(rm.port())
    c.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    lat, lon, _ = rm.mock.origin.to_geodetic(100.0, 200.0, 0.0)
    c.mav.set_position_target_global_int_send(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                              POS_YAW, int(lat * 1e7), int(lon * 1e7), 30.0,
                                              0, 0, 0, 0, 0, 0, 0, 0)

    def there() -> bool:
        k = rm.call(lambda: rm.mock.vehicle.kin)
        return math.hypot(k.x_m - 100, k.y_m - 200) < 2.0 and abs(k.z_m - 30) < 1.0

    assert wait_until(there, 6)
