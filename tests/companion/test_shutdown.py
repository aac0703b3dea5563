"""Issue 11, stopping: `evoguard run` as a subprocess, SIGTERM over TCP and over UDP, judged on
the vehicle's own HEARTBEAT after the daemon has exited. The vehicle: the mock (tcpin / udpout
endpoints, plus a udpout to this test so it can read the mock's HEARTBEAT), or the scripted
FakeAutopilot that refuses the first mode change. And SIGKILL then restart with the hand-back
record (log.state_dir). Rules: docs/daemon.md, "Lifecycle rules (issue 11)".
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from evoguard.demo import free_udp_port
from tests.companion.fake_autopilot import AUTO, GUIDED, LOITER, FakeAutopilot, free_tcp_port
from tests.companion.test_faults import check_log, modes_of, stop, wait_for_control, write_config

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]
ROOT = Path(__file__).resolve().parents[2]
PX4_HOLD = (4 << 16) | (3 << 24)


def _popen(log: Path, argv: list[str]) -> subprocess.Popen:
    with log.open("w") as out:
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)


def daemon(url: str, cfg: Path, decisions: Path, log: Path, *extra: str) -> subprocess.Popen:
    return _popen(log, [sys.executable, "-m", "evoguard", "run", "--connect", url, "--config",
                        str(cfg), "--decisions", str(decisions), *extra])


def mock(endpoints: list[str], truth: Path, duration_s: float, log: Path,
         *extra: str) -> subprocess.Popen:
    argv = [sys.executable, "-m", "sitl_mock", "--scenario", "paper-s1", "--speedup", "1",
            "--duration", str(duration_s), "--truth", str(truth), *extra]
    for e in endpoints:
        argv += ["--endpoint", e]
    return _popen(log, argv)


def links(kind: str) -> tuple[str, str]:
    """(the mock's endpoint, the daemon's --connect) for one transport."""
    if kind == "tcp":
        port = free_tcp_port()
        return f"tcpin:127.0.0.1:{port}", f"tcp:127.0.0.1:{port}"
    port = free_udp_port()
    return f"udpout:127.0.0.1:{port}", f"udpin:127.0.0.1:{port}"


def drain(sock: socket.socket) -> None:
    sock.setblocking(False)
    for _ in range(100_000):  # bounded
        try:
            sock.recv(65536)
        except BlockingIOError:
            break
    sock.setblocking(True)


def heartbeat_modes(sock: socket.socket, seconds: float) -> list[int]:
    """custom_mode of every vehicle HEARTBEAT (sysid 1) read for ``seconds`` (bounded)."""
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    out: list[int] = []
    end = time.monotonic() + seconds
    sock.settimeout(0.1)
    while time.monotonic() < end:
        try:
            data = sock.recv(65536)
        except TimeoutError:
            continue
        out += [m.custom_mode for m in parser.parse_buffer(data) or []
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
                and m.type != M.MAV_TYPE_ADSB]
    return out


@pytest.mark.parametrize("kind", ["tcp", "udp"])
def test_sigterm_in_conflict_hands_over_to_hold_confirmed_by_heartbeat(tmp_path, kind):
    """SIGTERM 1 s into a head-on avoidance (PX4 mock, paper-s1): handing back to MISSION would
    fly into the intruder (SITL: 4.6 m), so the daemon requests HOLD, waits until the
    vehicle's HEARTBEAT shows it, says so (log), exits 0; after the exit the vehicle's own
    HEARTBEAT still shows HOLD. Over TCP the old daemon sent MISSION once and closed at once."""
    ep, url = links(kind)
    obs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    obs.bind(("127.0.0.1", 0))
    obs_url = f"udpout:127.0.0.1:{obs.getsockname()[1]}"
    port = int(url.rsplit(":", 1)[1])
    cfg = write_config(tmp_path / "evoguard.toml", "paper-s1", port)
    decisions, truth = tmp_path / "decisions.jsonl", tmp_path / "truth.jsonl"
    procs: list[subprocess.Popen] = []
    try:
        if kind == "tcp":  # the server first (the old daemon did not wait for it)
            procs.append(mock([ep, obs_url], truth, 30.0, tmp_path / "mock.log"))
            time.sleep(1.0)
            procs.append(daemon(url, cfg, decisions, tmp_path / "daemon.log"))
        else:
            procs.append(daemon(url, cfg, decisions, tmp_path / "daemon.log"))
            time.sleep(1.0)
            procs.append(mock([ep, obs_url], truth, 30.0, tmp_path / "mock.log"))
        d = procs[0] if kind == "udp" else procs[1]
        wait_for_control(decisions, d, timeout_s=30.0)
        time.sleep(1.0)
        d.send_signal(signal.SIGTERM)
        assert d.wait(timeout=15) == 0, (tmp_path / "daemon.log").read_text()[-3000:]
        drain(obs)  # what the vehicle said before the exit
        after = heartbeat_modes(obs, 2.5)
    finally:
        stop(*procs)
        obs.close()
    text = (tmp_path / "daemon.log").read_text()
    assert "conflict still active: handing over to HOLD" in text, text[-3000:]
    assert "HOLD confirmed by the autopilot" in text, text[-3000:]
    assert after and set(after) == {PX4_HOLD}, after
    names = [m for _, m, _ in modes_of(truth)]
    assert names[:3] == ["MISSION", "OFFBOARD", "HOLD"], names
    check_log(decisions)


@pytest.mark.parametrize("kind", ["tcp", "udp"])
def test_sigterm_retries_a_refused_handback_until_the_heartbeat_shows_it(tmp_path, kind):
    """An autopilot that refuses the first mode change away from GUIDED (COMMAND_ACK
    TEMPORARILY_REJECTED): the stopping daemon retries within command.handback_timeout_s,
    keeps reading until the HEARTBEAT shows the mode, then exits 0. The old one sent one
    DO_SET_MODE and closed, leaving the vehicle in GUIDED."""
    if kind == "tcp":
        port = free_tcp_port()
        url = f"tcp:127.0.0.1:{port}"
    else:
        port = free_udp_port()
        url = f"udpin:127.0.0.1:{port}"
    cfg = write_config(tmp_path / "evoguard.toml", "paper-s1", port)
    decisions = tmp_path / "decisions.jsonl"
    fake = FakeAutopilot(kind, port, AUTO)
    fake.refuse = 1
    d = None
    try:
        if kind == "tcp":
            fake.start()
            d = daemon(url, cfg, decisions, tmp_path / "daemon.log")
        else:
            d = daemon(url, cfg, decisions, tmp_path / "daemon.log")
            time.sleep(1.0)
            fake.start()
        end = time.monotonic() + 30.0
        while fake.last_heartbeat_mode() != GUIDED and time.monotonic() < end:
            assert d.poll() is None, (tmp_path / "daemon.log").read_text()[-3000:]
            time.sleep(0.05)
        assert fake.last_heartbeat_mode() == GUIDED, "the daemon never took control"
        time.sleep(2.0)
        d.send_signal(signal.SIGTERM)
        assert d.wait(timeout=15) == 0, (tmp_path / "daemon.log").read_text()[-3000:]
        time.sleep(0.6)  # one more heartbeat period of the vehicle
    finally:
        if d is not None:
            stop(d)
        fake.stop()
    reqs = [(mode, result) for _, mode, result in fake.mode_requests if mode != GUIDED]
    assert reqs[0] == (LOITER, M.MAV_RESULT_TEMPORARILY_REJECTED), reqs
    assert (LOITER, M.MAV_RESULT_ACCEPTED) in reqs[1:], reqs
    assert fake.last_heartbeat_mode() == LOITER  # the conflict is still active: hold
    text = (tmp_path / "daemon.log").read_text()
    assert "LOITER confirmed by the autopilot" in text, text[-3000:]


def test_sigkill_then_restart_hands_back_to_the_persisted_mission_mode(tmp_path):
    """kill -9 mid-avoidance (ArduCopter mock: GUIDED stays after the setpoints stop), then a
    restart with the same log.state_dir: the new process finds GUIDED and a fresh hand-back
    record (AUTO), so it hands back to AUTO, not "GUIDED as found" (the old one left the
    vehicle hovering in GUIDED for good)."""
    state = tmp_path / "state"
    state.mkdir()
    ep, url = links("udp")
    port = int(url.rsplit(":", 1)[1])
    cfg = write_config(tmp_path / "evoguard.toml", "paper-s1", port)
    dec1, dec2, truth = tmp_path / "d1.jsonl", tmp_path / "d2.jsonl", tmp_path / "truth.jsonl"
    first = daemon(url, cfg, dec1, tmp_path / "daemon1.log", "--state-dir", str(state))
    procs = [first]
    try:
        time.sleep(1.0)
        procs.append(mock([ep], truth, 40.0, tmp_path / "mock.log", "--autopilot", "ardupilot"))
        wait_for_control(dec1, first, timeout_s=30.0)
        time.sleep(1.0)
        assert (state / "handback.json").exists()
        os.kill(first.pid, signal.SIGKILL)
        assert first.wait(timeout=10) == -signal.SIGKILL
        second = daemon(url, cfg, dec2, tmp_path / "daemon2.log", "--state-dir", str(state))
        procs.append(second)
        end = time.monotonic() + 60.0
        while time.monotonic() < end and procs[1].poll() is None:
            names = [m for _, m, _ in modes_of(truth)] if truth.exists() else []
            if names[:3] == ["AUTO", "GUIDED", "AUTO"]:
                break
            time.sleep(0.2)
        second.send_signal(signal.SIGTERM)
        assert second.wait(timeout=15) == 0
    finally:
        stop(*procs)
    names = [m for _, m, _ in modes_of(truth)]
    assert names[:3] == ["AUTO", "GUIDED", "AUTO"], names
    text = (tmp_path / "daemon2.log").read_text()
    assert "handing back to AUTO (persisted record)" in text, text[-3000:]
    assert "AUTO" in text and "confirmed" in text
