"""MAVProxy, headless, takes the mock as its vehicle: it routes the stream to a second port,
a pymavlink client there sees ADSB_VEHICLE and commands the vehicle through it, and the tlog
MAVProxy wrote reads back with pymavlink.

MAVProxy is installed lean (``pip install --no-deps MAVProxy``; its light dependencies are in the
``test`` extra): the full install pulls vtk, opencv and wx that a headless run never imports.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.sitl_mock.helpers import Client, M, mavutil, wait_until

MAVPROXY_VERSION = "1.8.75"


@pytest.fixture(scope="session")
def mavproxy() -> str:
    # The Makefile installs it lean: pip install --no-deps MAVProxy==MAVPROXY_VERSION.
    exe = Path(sys.executable).with_name("mavproxy.py")
    if not exe.exists():
        found = shutil.which("mavproxy.py")
        if not found:
            pytest.fail(f"mavproxy.py not installed: run `make install` (MAVProxy=="
                        f"{MAVPROXY_VERSION} --no-deps)")
        return found
    return str(exe)


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_mavproxy_routes_traffic_and_commands_and_writes_a_readable_tlog(run_mock, mavproxy,
                                                                         tmp_path):
    rm = run_mock(start="ground", autopilot="ardupilot")
    out = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=250,
                                     source_component=191, dialect="ardupilotmega")
    out_port = out.port.getsockname()[1]
    tlog = tmp_path / "flight.tlog"
    p = subprocess.Popen([mavproxy, f"--master=udpout:127.0.0.1:{rm.port()}",
                          f"--out=udp:127.0.0.1:{out_port}", "--daemon", f"--logfile={tlog}",
                          f"--state-basedir={tmp_path}"], stdin=subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True, cwd=tmp_path)
    try:
        c = Client(out)
        hb = c.recv("HEARTBEAT", 15.0, lambda m: m.get_srcSystem() == 1)
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        adsb = c.recv("ADSB_VEHICLE", 5.0)
        assert adsb is not None and adsb.ICAO_address == 0xA00000
        ack = c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=5.0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert ack.target_system == 250                # ours, not one meant for MAVProxy
        assert rm.call(lambda: rm.mock.vehicle.armed)
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, timeout_s=5.0).result == \
            M.MAV_RESULT_ACCEPTED
        assert rm.call(lambda: rm.mock.vehicle.mode.name) == "GUIDED"
        # MAVProxy's own start-up requests were answered: FTP NAK -> param list -> mav.parm
        assert wait_until(lambda: (tmp_path / "mav.parm").exists(), 15.0)
    finally:
        out.close()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
        try:
            log, _ = p.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            log, _ = p.communicate()
    assert "Detected vehicle 1:1" in log, log[-2000:]
    mlog = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    seen = set()
    try:
        while (m := mlog.recv_match()) is not None:
            seen.add((m.get_type(), m.get_srcSystem()))
    finally:
        mlog.close()
    assert {("HEARTBEAT", 1), ("ADSB_VEHICLE", 1), ("COMMAND_ACK", 1),
            ("COMMAND_LONG", 250)} <= seen
    # pymavlink's own tool over the same log: no bad CRCs, no sequence gaps from anyone
    loss = subprocess.run([sys.executable, str(Path(sys.executable).with_name("mavloss.py")),
                           str(tlog)], capture_output=True, text=True, timeout=30)
    assert loss.returncode == 0, loss.stderr
    assert re.search(r"\d+ packets, 0 lost 0\.0%", loss.stdout), loss.stdout
