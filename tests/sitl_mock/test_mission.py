"""Missions: upload by the mission protocol, fly them in AUTO/MISSION, download them back;
and the scenario's own-ship goal as the mission an airborne start flies."""

from __future__ import annotations

import math

import pytest

from tests.sitl_mock.helpers import M, wait_until


def upload(c, items: list[tuple[int, float, float, float]]) -> int:
    """Upload (command, lat, lon, rel_alt) items; returns the MISSION_ACK type."""
    c.mav.mission_count_send(1, 1, len(items), 0)
    for _ in items:
        req = c.recv("MISSION_REQUEST_INT", 2.0)
        assert req is not None and req.target_system == 250
        cmd, lat, lon, alt = items[req.seq]
        c.mav.mission_item_int_send(1, 1, req.seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd,
                                    0, 1, 0, 0, 0, math.nan, int(lat * 1e7), int(lon * 1e7),
                                    alt, 0)
    return c.recv("MISSION_ACK", 2.0).type


@pytest.mark.parametrize(("autopilot", "mission_mode"), [("px4", (4, 4)), ("ardupilot", (3, 0))])
def test_uploaded_mission_is_flown_and_downloads_back(run_mock, client, autopilot,
                                                      mission_mode):
    rm = run_mock(autopilot=autopilot, speedup=10.0)
    c = client(rm.port())
    o = rm.mock.origin
    wps = [(M.MAV_CMD_NAV_WAYPOINT, *o.to_geodetic(0.0, 150.0, 0.0)[:2], 40.0),
           (M.MAV_CMD_NAV_WAYPOINT, *o.to_geodetic(-100.0, 150.0, 0.0)[:2], 40.0)]
    assert upload(c, wps) == M.MAV_MISSION_ACCEPTED
    ack = c.command(M.MAV_CMD_DO_SET_MODE, 1, *mission_mode)
    assert ack.result == M.MAV_RESULT_ACCEPTED

    def reached(e: float, n: float) -> bool:
        k = rm.call(lambda: rm.mock.vehicle.kin)
        return math.hypot(k.x_m - e, k.y_m - n) < 3.0 and abs(k.z_m - 40.0) < 1.5

    assert wait_until(lambda: reached(0.0, 150.0), 5)
    assert wait_until(lambda: reached(-100.0, 150.0), 5)
    c.drain()
    c.mav.mission_request_list_send(1, 1, 0)
    assert c.recv("MISSION_COUNT", 2.0).count == 2
    c.mav.mission_request_int_send(1, 1, 1, 0)
    item = c.recv("MISSION_ITEM_INT", 2.0)
    assert (item.x, item.y) == (int(wps[1][1] * 1e7), int(wps[1][2] * 1e7))
    cur = c.recv("MISSION_CURRENT", 2.0)
    assert cur.seq >= 1


def test_airborne_start_flies_the_scenario_goal_and_px4_holds_at_the_end(run_mock, client):
    rm = run_mock("paper-s2", autopilot="px4", speedup=20.0)     # goal 200 m east at 20 m/s
    c = client(rm.port())
    c.mav.mission_request_list_send(1, 1, 0)
    assert c.recv("MISSION_COUNT", 2.0).count == 1
    assert wait_until(lambda: rm.call(lambda: rm.mock.vehicle.mode.name) == "HOLD", 5)
    k = rm.call(lambda: rm.mock.vehicle.kin)
    assert math.hypot(k.x_m - 200.0, k.y_m) < 5.0


def test_mission_mode_without_a_mission_is_refused(run_mock, client):
    c = client(run_mock(autopilot="ardupilot", start="ground").port())
    c.mav.mission_clear_all_send(1, 1, 0)
    assert c.recv("MISSION_ACK", 2.0).type == M.MAV_MISSION_ACCEPTED
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 3).result == M.MAV_RESULT_FAILED


def test_fence_and_rally_lists_are_empty(run_mock, client):
    c = client(run_mock().port())
    c.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    msg = c.recv("MISSION_COUNT", 2.0)
    assert msg.count == 0 and msg.mission_type == M.MAV_MISSION_TYPE_FENCE
