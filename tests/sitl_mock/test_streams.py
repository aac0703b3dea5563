"""Telemetry streams: heartbeat identity per flavour, rates in simulated time, rate control."""

from __future__ import annotations

from collections import Counter

import pytest

from tests.sitl_mock.helpers import M

STREAMED = ["HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED",
            "ATTITUDE", "VFR_HUD", "EXTENDED_SYS_STATE", "HOME_POSITION"]


@pytest.mark.parametrize(("autopilot", "mav_autopilot", "custom_mode"), [
    ("px4", M.MAV_AUTOPILOT_PX4, (4 << 16) | (4 << 24)),      # AUTO.MISSION
    ("ardupilot", M.MAV_AUTOPILOT_ARDUPILOTMEGA, 3),           # AUTO
])
def test_heartbeat_says_flavour_mode_and_armed(run_mock, client, autopilot, mav_autopilot,
                                               custom_mode):
    """An airborne start flies the scenario mission: armed, custom mode of the flavour, 1/1."""
    c = client(run_mock(autopilot=autopilot).port())
    hb = c.recv("HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == mav_autopilot
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == custom_mode
    assert hb.system_status == M.MAV_STATE_ACTIVE


def test_all_streams_arrive_at_their_rates_in_simulated_time(run_mock, client):
    """At 10x, 3 wall seconds hold ~30 simulated seconds: count per simulated second."""
    rm = run_mock(speedup=10.0)
    c = client(rm.port())
    t0 = rm.call(lambda: rm.mock.t_s)
    msgs = c.collect(3.0, STREAMED)
    t1 = rm.call(lambda: rm.mock.t_s)
    n = Counter(m.get_type() for m in msgs)
    sim_s = t1 - t0
    assert sim_s > 20
    for name, hz in [("HEARTBEAT", 1), ("SYS_STATUS", 1), ("GPS_RAW_INT", 5),
                     ("GLOBAL_POSITION_INT", 10), ("LOCAL_POSITION_NED", 10), ("ATTITUDE", 10),
                     ("VFR_HUD", 4), ("EXTENDED_SYS_STATE", 1)]:
        assert n[name] / sim_s == pytest.approx(hz, rel=0.15), name
    assert n["HOME_POSITION"] >= 3


def test_global_position_matches_ground_truth(run_mock, client):
    """GLOBAL_POSITION_INT is the truth converted through the origin (pymap3d)."""
    rm = run_mock()
    c = client(rm.port())
    gpi = c.recv("GLOBAL_POSITION_INT")
    e, n, u = rm.mock.origin.to_local(gpi.lat / 1e7, gpi.lon / 1e7, gpi.alt / 1000)
    truth = rm.call(lambda: (rm.mock.vehicle.kin.x_m, rm.mock.vehicle.kin.y_m))
    assert abs(e - truth[0]) < 3.0 and abs(n - truth[1]) < 0.5   # 20 m/s east, <= 0.1 s old
    assert u == pytest.approx(50.0, abs=0.5)
    assert gpi.relative_alt == pytest.approx(50000, abs=500)
    assert gpi.vy == pytest.approx(2000, abs=50) and abs(gpi.vx) < 50   # east at 20 m/s


def test_set_message_interval_changes_only_that_channel_rate(run_mock, client):
    rm = run_mock(speedup=5.0, endpoints=("udpin:127.0.0.1:0", "udpin:127.0.0.1:0"))
    c, other = client(rm.port(0)), client(rm.port(1))
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 20_000)  # 50 Hz
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, -1)      # off
    assert ack.result == M.MAV_RESULT_ACCEPTED
    t0 = rm.call(lambda: rm.mock.t_s)
    mine = c.collect(2.0, ["ATTITUDE", "VFR_HUD"])
    sim_s = rm.call(lambda: rm.mock.t_s) - t0
    c.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                            M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    mi = c.recv("MESSAGE_INTERVAL")
    assert mi.message_id == M.MAVLINK_MSG_ID_ATTITUDE and mi.interval_us == 20_000
    other.collect(0.3)                      # drain what the kernel buffered meanwhile
    theirs = other.collect(0.5, ["ATTITUDE"])
    n = Counter(m.get_type() for m in mine)
    assert n["ATTITUDE"] / sim_s == pytest.approx(50, rel=0.2)
    assert n["VFR_HUD"] <= 1
    span_s = (theirs[-1].time_boot_ms - theirs[0].time_boot_ms) / 1000
    assert (len(theirs) - 1) / span_s == pytest.approx(10, rel=0.15)  # the other: still 10 Hz


def test_set_message_interval_for_a_message_we_cannot_stream_is_denied(run_mock, client):
    c = client(run_mock().port())
    ack = c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SCALED_IMU, 100_000)
    assert ack.result == M.MAV_RESULT_DENIED


@pytest.mark.parametrize(("autopilot", "expect_hz"), [("ardupilot", 2.0), ("px4", 10.0)])
def test_request_data_stream_sets_ardupilot_rates_and_px4_ignores_it(run_mock, client,
                                                                     autopilot, expect_hz):
    rm = run_mock(autopilot=autopilot, speedup=10.0)
    c = client(rm.port())
    c.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 2, 1)
    c.collect(0.2)
    t0 = rm.call(lambda: rm.mock.t_s)
    n = len(c.collect(1.5, "GLOBAL_POSITION_INT"))
    sim_s = rm.call(lambda: rm.mock.t_s) - t0
    assert n / sim_s == pytest.approx(expect_hz, rel=0.25)


def test_home_position_and_extended_sys_state(run_mock, client):
    rm = run_mock(start="ground", speedup=5.0)
    c = client(rm.port())
    ess = c.recv("EXTENDED_SYS_STATE")
    assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    home = c.recv("HOME_POSITION", 6.0)
    e, n, u = rm.mock.origin.to_local(home.latitude / 1e7, home.longitude / 1e7,
                                      home.altitude / 1000)
    assert (round(e, 1), round(n, 1), round(u, 1)) == (0.0, 0.0, 0.0)
