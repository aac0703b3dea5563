"""The take-over / hand-back state machine, per autopilot flavour, without sockets."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.command import Commander, Control, Target
from companion.flavours import Kind, identify

CFG = {"prestream_s": 1.0, "mode_timeout_s": 2.0, "mode_retries": 2, "clear_hold_s": 2.0}
T = Target(heading_rad=0.0, speed_m_s=10.0)  # east


def _cmd(kind):
    fl = {"arducopter": identify(M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR),
          "px4": identify(M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR),
          "arduplane": identify(M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_FIXED_WING)}[kind]
    return Commander(fl, 1, 1, CFG)


def test_identify():
    """HEARTBEAT (autopilot, type) maps to the flavour; a GCS or camera is never steered."""
    assert identify(M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR).kind is Kind.PX4
    assert identify(M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_HEXAROTOR).kind is Kind.ARDUCOPTER
    assert identify(M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_FIXED_WING).kind is Kind.ARDUPLANE
    assert identify(M.MAV_AUTOPILOT_INVALID, M.MAV_TYPE_GCS) is None


def test_ardupilot_takeover_stream_and_handback_to_auto():
    """ArduCopter in AUTO: DO_SET_MODE GUIDED, velocity+yaw setpoints while active, and back to
    AUTO once clear for clear_hold_s."""
    c = _cmd("arducopter")
    c.on_heartbeat(3, 0.0)  # AUTO
    out = c.update(True, T, 0.0)
    assert c.state is Control.TAKING_OVER
    assert out[0].command == M.MAV_CMD_DO_SET_MODE and out[0].param2 == 4
    c.on_heartbeat(4, 0.3)
    assert c.state is Control.ACTIVE
    sp = c.setpoint(1000)
    assert sp.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and sp.type_mask == 2503
    assert (sp.vx, sp.vy) == (pytest.approx(0.0, abs=1e-9), pytest.approx(10.0))
    assert sp.yaw == pytest.approx(math.pi / 2)
    assert c.update(False, None, 1.0) == []  # not yet clear long enough
    out = c.update(False, None, 3.5)
    assert c.state is Control.HANDING_BACK and out[0].param2 == 3
    c.on_heartbeat(3, 3.6)
    assert c.state is Control.IDLE and c.setpoint(2000) is None
    assert any("handed back" in e.text for e in c.events)


def test_px4_prestreams_before_offboard():
    """PX4: setpoints flow for prestream_s before the OFFBOARD request (main mode 6)."""
    c = _cmd("px4")
    c.on_heartbeat((4 << 16) | (4 << 24), 0.0)  # MISSION
    assert c.update(True, T, 0.0) == [] and c.state is Control.PRESTREAM
    assert c.setpoint(0) is not None
    assert c.update(True, T, 0.5) == []
    out = c.update(True, T, 1.0)
    assert out[0].param2 == 6 and out[0].param3 == 0
    c.on_heartbeat(6 << 16, 1.2)
    assert c.state is Control.ACTIVE
    c.update(False, None, 1.3)
    out = c.update(False, None, 3.4)
    assert (out[0].param2, out[0].param3) == (4, 4)  # back to MISSION


def test_pilot_mode_change_stops_commanding():
    """Someone else changes the mode while we are active: stop at once, say so, stay out
    until the conflict clears."""
    c = _cmd("arducopter")
    c.on_heartbeat(3, 0.0)
    c.update(True, T, 0.0)
    c.on_heartbeat(4, 0.2)
    c.on_heartbeat(5, 0.4)  # LOITER, by the pilot
    assert c.state is Control.OVERRIDDEN and c.setpoint(0) is None
    assert c.update(True, T, 0.6) == [] and c.state is Control.OVERRIDDEN
    assert any("someone else" in e.text for e in c.events)
    c.update(False, None, 5.0)
    assert c.state is Control.IDLE


def test_refused_mode_gives_up_after_retries():
    """An autopilot that never confirms GUIDED: retried mode_retries times, then FAILED."""
    c = _cmd("arducopter")
    c.on_heartbeat(3, 0.0)
    sent = len(c.update(True, T, 0.0))
    for t in (2.0, 4.0, 6.0):
        sent += len(c.update(True, T, t))
    assert sent == 3 and c.state is Control.FAILED
    assert any("refused" in e.text for e in c.events)


def test_arduplane_gets_heading_commands():
    """ArduPlane: MAV_CMD_GUIDED_CHANGE_HEADING (COMMAND_INT) with the course in degrees."""
    c = _cmd("arduplane")
    c.on_heartbeat(10, 0.0)  # AUTO
    out = c.update(True, Target(heading_rad=math.pi / 2, speed_m_s=20.0), 0.0)
    assert out[0].param2 == 15  # GUIDED
    c.on_heartbeat(15, 0.1)
    sp = c.setpoint(0)
    assert sp.get_type() == "COMMAND_INT" and sp.command == M.MAV_CMD_GUIDED_CHANGE_HEADING
    assert sp.param2 == pytest.approx(0.0)  # north
    # Issue 11: param3, the turn's centripetal acceleration, is speed x turn rate (ArduPlane
    # raised 0 to 0.05 m/s^2 and the plane did not turn): 20 m/s x 30 deg/s, capped at 45 deg.
    assert sp.param3 == pytest.approx(min(20.0 * math.radians(30.0), 9.80665))
    assert sp.param3 > 1.0


def test_link_loss_while_active():
    """Link lost while in control: stop streaming and report; ready again once clear."""
    c = _cmd("arducopter")
    c.on_heartbeat(3, 0.0)
    c.update(True, T, 0.0)
    c.on_heartbeat(4, 0.2)
    c.link_lost(1.0)
    assert c.state is Control.FAILED and c.setpoint(0) is None
    assert any("link lost" in e.text for e in c.events)
