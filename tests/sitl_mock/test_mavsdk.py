"""MAVSDK (gRPC line, mavsdk_server bundled) accepts the mock as a vehicle and flies offboard.

The client runs in its own process group (mavsdk_server survives its parent otherwise), and the
mock's ground truth, not MAVSDK's telemetry, is the proof that the velocity was flown.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_mock import truth

pytest.importorskip("mavsdk_grpc")
CLIENT = Path(__file__).with_name("mavsdk_client.py")


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_client(port: int, autopilot: str) -> list[dict]:
    p = subprocess.Popen([sys.executable, str(CLIENT), str(port), str(free_tcp_port()),
                          autopilot], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, cwd=Path(__file__).parents[2])
    try:
        out, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)       # mavsdk_server, if still there
        except ProcessLookupError:
            pass
    steps = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert p.returncode == 0, f"{steps}\n{err[-2000:]}"
    return steps


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_connects_arms_and_flies_offboard_velocity(run_mock, tmp_path, autopilot):
    f = tmp_path / "truth.jsonl"
    rm = run_mock(autopilot=autopilot, start="ground", truth_path=str(f))
    steps = {s["step"]: s for s in run_client(rm.port(), autopilot)}
    assert {"connected", "position", "health", "armed", "offboard_started", "flight_mode",
            "velocity", "done"} <= set(steps)
    pos = steps["position"]
    assert pos["lat_deg"] == pytest.approx(47.397742, abs=1e-5)
    assert steps["health"]["armable"] is True
    info = steps["info"]                                      # AUTOPILOT_VERSION, params
    assert (info["flight_sw_major"], info["flight_sw_minor"]) == \
        ((1, 15) if autopilot == "px4" else (4, 5))
    assert info["param_value"] == 1                           # PX4 bytewise, ArduPilot cast
    assert steps["velocity"]["active"] is True                # MAVSDK kept streaming
    down = steps["offboard_started"]["down_m_s"]
    v = steps["velocity"]
    # The mock follows the setpoint as the autopilot's SITL does (issue 11): PX4 has ~85 % of
    # it after 5 s and creeps on, ArduCopter is there; the way it flies is the setpoint's.
    assert _share_along(v["north_m_s"], v["east_m_s"]) == pytest.approx(0.9, abs=0.12)
    rm.stop()
    rows = [r for r in truth.read(f) if r["id"] == "A" and r["mode"] in ("OFFBOARD", "GUIDED")]
    assert rows, "never in offboard"
    last = rows[-1]
    assert _share_along(last["vn_m_s"], last["ve_m_s"]) == pytest.approx(0.9, abs=0.12)
    assert last["vd_m_s"] == pytest.approx(down, abs=0.05)
    one_s_before = next(r for r in rows if r["t_s"] >= last["t_s"] - 1.0)
    dt = last["t_s"] - one_s_before["t_s"]
    second = [r for r in rows if r["t_s"] >= one_s_before["t_s"]]
    # Ground truth moves at the velocity it reports (the last second's mean).
    for axis, vel in (("y_north_m", "vn_m_s"), ("x_east_m", "ve_m_s")):
        mean = sum(r[vel] for r in second) / len(second)
        assert (last[axis] - one_s_before[axis]) / dt == pytest.approx(mean, abs=0.1)


def _share_along(north_m_s: float, east_m_s: float) -> float:
    """How much of the (3, -2) m/s setpoint a velocity is, and it points that way (2 deg)."""
    cmd = (3.0, -2.0)
    norm = math.hypot(*cmd)
    err = math.degrees(math.atan2(east_m_s, north_m_s) - math.atan2(cmd[1], cmd[0]))
    assert abs(math.remainder(err, 360.0)) < 2.0, (north_m_s, east_m_s)
    return math.hypot(north_m_s, east_m_s) / norm
