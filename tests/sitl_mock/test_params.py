"""Parameter protocol: list, read, set, per-flavour encoding, and params that change behaviour."""

from __future__ import annotations

import struct

import pytest

from tests.sitl_mock.helpers import M, wait_until


def _name(p) -> str:
    return p.param_id if isinstance(p.param_id, str) else p.param_id.decode()


def test_param_request_list_sends_every_param_with_count_and_index(run_mock, client):
    c = client(run_mock(autopilot="ardupilot").port())
    c.mav.param_request_list_send(1, 1)
    first = c.recv("PARAM_VALUE")
    got = {first.param_index: first}
    while len(got) < first.param_count:
        p = c.recv("PARAM_VALUE", 2.0)
        assert p is not None
        got[p.param_index] = p
    names = {_name(p) for p in got.values()}
    assert {"SYSID_THISMAV", "GUID_TIMEOUT", "WPNAV_SPEED"} <= names
    assert sorted(got) == list(range(first.param_count))


def test_px4_integer_params_are_bytewise_and_ardupilot_cast(run_mock, client):
    c = client(run_mock(autopilot="px4").port())
    c.mav.param_request_read_send(1, 1, b"NAV_TRAFF_AVOID", -1)
    p = c.recv("PARAM_VALUE")
    assert p.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", p.param_value))[0] == 1
    c2 = client(run_mock(autopilot="ardupilot").port())
    c2.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
    p2 = c2.recv("PARAM_VALUE")
    assert p2.param_value == 1500.0


def test_read_by_index_and_unknown_name_gets_no_reply(run_mock, client):
    c = client(run_mock(autopilot="px4").port())
    c.mav.param_request_read_send(1, 1, b"", 0)
    assert _name(c.recv("PARAM_VALUE")) == "MAV_SYS_ID"
    c.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    assert c.recv("PARAM_VALUE", 0.5) is None


def test_param_set_echoes_and_changes_the_cruise_speed(run_mock, client):
    rm = run_mock(autopilot="px4", speedup=5.0)       # flying its mission at 20 m/s
    c = client(rm.port())
    c.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 8.0, M.MAV_PARAM_TYPE_REAL32)
    echo = c.recv("PARAM_VALUE", cond=lambda p: _name(p) == "MPC_XY_CRUISE")
    assert echo.param_value == pytest.approx(8.0)
    assert wait_until(lambda: abs(rm.call(lambda: rm.mock.vehicle.kin.speed_m_s) - 8) < 0.1, 3)


def test_px4_int_param_set_bytewise(run_mock, client):
    rm = run_mock(autopilot="px4")
    c = client(rm.port())
    raw = struct.unpack("<f", struct.pack("<i", 3))[0]
    c.mav.param_set_send(1, 1, b"NAV_TRAFF_AVOID", raw, M.MAV_PARAM_TYPE_INT32)
    c.recv("PARAM_VALUE", cond=lambda p: _name(p) == "NAV_TRAFF_AVOID")
    assert rm.call(lambda: rm.mock.vehicle.params["NAV_TRAFF_AVOID"]) == 3
