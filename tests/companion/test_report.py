"""COLLISION reports (closest point of approach) and STATUSTEXT throttling."""

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.report import Throttle, closest_approach, collision_message, statustext


def test_head_on_cpa():
    """Head-on 400 m apart closing at 40 m/s with a 30 m offset: CPA in 10 s, 30 m abeam."""
    cpa = closest_approach((400.0, 30.0), (-40.0, 0.0), 20.0, -1.0)
    assert cpa.time_s == pytest.approx(10.0)
    assert cpa.horizontal_m == pytest.approx(30.0)
    assert cpa.vertical_m == pytest.approx(10.0)


def test_receding_cpa_is_now():
    """A receding intruder has its closest approach now."""
    cpa = closest_approach((-100.0, 0.0), (-10.0, 0.0), 0.0, 0.0)
    assert cpa.time_s == 0.0 and cpa.horizontal_m == pytest.approx(100.0)


def test_collision_message_sources():
    """ICAO tracks report src ADSB with the ICAO id; MAVLink vehicles src MAVLINK with sysid."""
    cpa = closest_approach((400.0, 0.0), (-40.0, 0.0), 0.0, 0.0)
    a = collision_message("abc123", cpa, M.MAV_COLLISION_ACTION_MOVE_HORIZONTALLY,
                          M.MAV_COLLISION_THREAT_LEVEL_HIGH)
    assert (a.src, a.id) == (M.MAV_COLLISION_SRC_ADSB, 0xABC123)
    b = collision_message("mav:42", cpa, M.MAV_COLLISION_ACTION_REPORT,
                          M.MAV_COLLISION_THREAT_LEVEL_LOW)
    assert (b.src, b.id) == (M.MAV_COLLISION_SRC_MAVLINK_GPS_GLOBAL_INT, 42)
    packed = a.pack(M.MAVLink(None, 1, 191))
    assert M.MAVLink(None).parse_buffer(packed)[0].time_to_minimum_delta == pytest.approx(10.0)


def test_throttle():
    """The same key passes once per interval; other keys are independent; suppressions counted."""
    th = Throttle(5.0)
    assert th.allow("a", 0.0) and not th.allow("a", 4.9) and th.allow("b", 4.9)
    assert th.allow("a", 5.0)
    assert th.suppressed == 1


def test_statustext_is_cut_to_50_bytes():
    """MAVLink STATUSTEXT holds 50 bytes of text."""
    msg = statustext(M.MAV_SEVERITY_INFO, "x" * 80)
    assert len(msg.text) == 50
