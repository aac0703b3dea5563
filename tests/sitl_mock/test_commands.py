"""COMMAND_LONG / COMMAND_INT: ACKs addressed to the sender, arming, modes of both flavours."""

from __future__ import annotations

import math

import pytest

from tests.sitl_mock.helpers import M, wait_until

PX4_OFFBOARD, PX4_HOLD, PX4_RTL, PX4_MISSION = 6 << 16, (4 << 16) | (3 << 24), \
    (4 << 16) | (5 << 24), (4 << 16) | (4 << 24)


def test_ack_goes_from_1_1_to_the_sender(run_mock, client):
    c = client(run_mock(start="ground").port(), sysid=77, compid=42)
    ack = c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    assert (ack.target_system, ack.target_component) == (77, 42)
    assert ack.result == M.MAV_RESULT_ACCEPTED


def test_unknown_command_is_unsupported_by_long_and_int(run_mock, client):
    c = client(run_mock().port())
    assert c.command(31337, 1).result == M.MAV_RESULT_UNSUPPORTED
    assert c.command(31337, 1, use_int=True).result == M.MAV_RESULT_UNSUPPORTED


def test_command_for_another_system_is_ignored(run_mock, client):
    c = client(run_mock().port())
    c.mav.command_long_send(9, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert c.recv("COMMAND_ACK", 0.5) is None


def test_arm_shows_in_next_heartbeat_and_disarm_in_air_is_denied(run_mock, client):
    rm = run_mock(start="ground")
    c = client(rm.port())
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    hb = c.recv("HEARTBEAT", 0.5, lambda m: m.get_srcSystem() == 1)   # sent at once
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
    rm2 = run_mock()                                        # flying
    c2 = client(rm2.port())
    assert c2.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_DENIED
    assert c2.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196).result == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize(("p2", "p3", "custom"), [(4, 3, PX4_HOLD), (4, 5, PX4_RTL),
                                                  (4, 4, PX4_MISSION)])
def test_px4_do_set_mode_encodes_main_and_sub_mode(run_mock, client, p2, p3, custom):
    c = client(run_mock().port())
    ack = c.command(M.MAV_CMD_DO_SET_MODE, 129, p2, p3)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = c.recv("HEARTBEAT", 0.5, lambda m: m.get_srcSystem() == 1)
    assert hb.custom_mode == custom


@pytest.mark.parametrize(("number", "name"), [(4, "GUIDED"), (3, "AUTO"), (5, "LOITER"),
                                              (6, "RTL"), (9, "LAND"), (17, "BRAKE")])
def test_ardupilot_copter_modes_by_number(run_mock, client, number, name):
    rm = run_mock(autopilot="ardupilot")
    c = client(rm.port())
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, number).result == M.MAV_RESULT_ACCEPTED
    hb = c.recv("HEARTBEAT", 0.5, lambda m: m.get_srcSystem() == 1)
    assert hb.custom_mode == number
    assert rm.call(lambda: rm.mock.vehicle.mode.name) == name


def test_set_mode_message_changes_mode_without_ack(run_mock, client):
    rm = run_mock(autopilot="ardupilot")
    c = client(rm.port())
    c.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)     # RTL
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.mode.name) == "RTL", 2)


def test_unknown_mode_number_is_refused(run_mock, client):
    c = client(run_mock(autopilot="ardupilot").port())
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 99).result == M.MAV_RESULT_UNSUPPORTED
    c2 = client(run_mock(autopilot="px4").port())
    assert c2.command(M.MAV_CMD_DO_SET_MODE, 1, 9, 9).result == M.MAV_RESULT_DENIED


def test_px4_takeoff_climbs_to_mis_takeoff_alt_then_holds(run_mock, client):
    rm = run_mock(start="ground", speedup=5.0)
    c = client(rm.port())
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7).result == M.MAV_RESULT_DENIED
    c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7).result == M.MAV_RESULT_ACCEPTED
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.mode.name) == "HOLD", 5)
    assert rm.call(lambda: rm.mock.vehicle.kin.z_m) == pytest.approx(2.5, abs=0.3)


def test_ardupilot_takeoff_needs_guided_and_goes_to_param7(run_mock, client):
    rm = run_mock(autopilot="ardupilot", start="ground", speedup=5.0)
    c = client(rm.port())
    c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == M.MAV_RESULT_FAILED
    c.command(M.MAV_CMD_DO_SET_MODE, 1, 4)
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == \
        M.MAV_RESULT_ACCEPTED
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.kin.z_m) > 9.5, 5)
    ess = c.recv("EXTENDED_SYS_STATE", 2)
    assert ess.landed_state == M.MAV_LANDED_STATE_IN_AIR


def test_land_descends_touches_down_and_disarms(run_mock, client):
    rm = run_mock(speedup=20.0)
    c = client(rm.port())
    assert c.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    assert wait_until(lambda: not rm.call(lambda: rm.mock.vehicle.armed), 5)
    assert rm.call(lambda: (rm.mock.vehicle.landed, rm.mock.vehicle.kin.z_m)) == (True, 0.0)


def test_request_message_autopilot_version_and_home(run_mock, client):
    c = client(run_mock().port())
    c.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    av = c.recv("AUTOPILOT_VERSION")
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert c.command(M.MAV_CMD_GET_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 242).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_UNSUPPORTED


def test_plane_guided_change_heading_turns_the_track(run_mock, client):
    rm = run_mock(autopilot="ardupilot", frame="plane", speedup=10.0)
    c = client(rm.port())
    assert c.command(M.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 180, 5,
                     use_int=True).result == M.MAV_RESULT_FAILED          # not in GUIDED
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 15).result == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 180, 5,
                     use_int=True).result == M.MAV_RESULT_ACCEPTED

    def southbound() -> bool:
        vn, ve, _ = rm.call(lambda: rm.mock.vehicle.velocity_ned)
        return vn < -19 and abs(ve) < 0.3

    assert wait_until(southbound, 5)                                       # due south
    assert c.command(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 25).result == M.MAV_RESULT_ACCEPTED
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.kin.speed_m_s) > 24.5, 5)
    rm3 = run_mock(autopilot="ardupilot")
    c3 = client(rm3.port())
    assert c3.command(M.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 180,
                      use_int=True).result == M.MAV_RESULT_UNSUPPORTED     # copter


def test_reboot_command_when_disarmed(run_mock, client):
    rm = run_mock(start="ground", speedup=4.0)
    c = client(rm.port())
    assert c.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.recv("HEARTBEAT", 0.3, lambda m: m.get_srcSystem() == 1) is None   # silent
    hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1)
    assert hb is not None
    gpi = c.recv("GLOBAL_POSITION_INT", 2.0)
    assert gpi.time_boot_ms < 3000                                        # booted anew


def test_ping_and_timesync_are_answered(run_mock, client):
    c = client(run_mock().port())
    c.mav.ping_send(123456, 7, 0, 0)
    pong = c.recv("PING", 2.0, lambda m: m.get_srcSystem() == 1)
    assert (pong.time_usec, pong.seq, pong.target_system) == (123456, 7, 250)
    c.mav.timesync_send(0, 987654321)
    ts = c.recv("TIMESYNC", 2.0, lambda m: m.get_srcSystem() == 1)
    assert ts.ts1 == 987654321 and ts.tc1 > 0


def test_mavftp_request_gets_a_nak(run_mock, client):
    c = client(run_mock().port())
    payload = bytearray(251)
    payload[0:2] = (5).to_bytes(2, "little")
    payload[3] = 4                                    # OpenFileRO
    c.mav.file_transfer_protocol_send(0, 1, 1, payload)
    r = c.recv("FILE_TRANSFER_PROTOCOL", 2.0)
    data = bytes(r.payload)
    assert int.from_bytes(data[0:2], "little") == 6 and data[3] == 129 and data[5] == 4
    assert data[12] == 10                             # FileNotFound
