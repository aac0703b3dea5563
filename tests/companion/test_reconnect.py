"""Issue 11, the link: `evoguard run` as a subprocess against a tcp: peer that closes and comes
back (a SITL or router restart), never comes back, or is not there yet at start; and an
ArduPilot vehicle replaced by a PX4 one on the same port. Real TCP/UDP on 127.0.0.1. Rules:
docs/daemon.md, "Lifecycle rules (issue 11)".
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from tests.companion.fake_autopilot import FakeAutopilot, free_tcp_port
from tests.companion.test_faults import modes_of, stop, write_config
from tests.companion.test_shutdown import daemon, links, mock

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]
ADSB, POS = M.MAVLINK_MSG_ID_ADSB_VEHICLE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


def until(cond, timeout_s: float, proc: subprocess.Popen | None = None, log: Path | None = None):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return
        if proc is not None:
            assert proc.poll() is None, log.read_text()[-3000:] if log else "daemon died"
        time.sleep(0.05)
    raise AssertionError(f"not within {timeout_s} s" + (
        f"\n{log.read_text()[-3000:]}" if log else ""))


def config(tmp_path: Path, port: int, extra: str = "") -> Path:
    cfg = write_config(tmp_path / "evoguard.toml", "paper-s1", port)
    cfg.write_text(cfg.read_text().replace("[avoid]", extra + "[avoid]") if extra else
                   cfg.read_text())
    return cfg


def test_tcp_peer_restart_reconnects_and_requests_streams_again(tmp_path):
    """The peer closes (SITL restart) and listens again 2 s later: the daemon reconnects with
    one clear line each way (no `<MavlinkLink ...>` repr, no asyncio "socket.send() raised
    exception."), and asks for GLOBAL_POSITION_INT and ADSB_VEHICLE at explicit rates on each
    connection (ADSB_VEHICLE at 5 Hz = 200000 us, not interval 0)."""
    port = free_tcp_port()
    log = tmp_path / "daemon.log"
    fake = FakeAutopilot("tcp", port, intruder_north_m=50_000.0).start()
    d = daemon(f"tcp:127.0.0.1:{port}", config(tmp_path, port), tmp_path / "d.jsonl", log)
    try:
        until(lambda: ADSB in (fake.intervals or [{}])[0], 30.0, d, log)
        time.sleep(1.0)
        fake.drop()
        time.sleep(2.0)
        fake.start()
        until(lambda: fake.connections == 2 and ADSB in fake.intervals[1], 30.0, d, log)
        time.sleep(1.0)
        d.send_signal(signal.SIGTERM)
        assert d.wait(timeout=15) == 0
    finally:
        stop(d)
        fake.stop()
    for got in fake.intervals:
        assert got[ADSB] == 200_000.0 and got[POS] == 100_000.0, fake.intervals
    text = log.read_text()
    assert "closed by the peer; reconnecting" in text and "reconnected after" in text, text
    assert "socket.send() raised" not in text and "<MavlinkLink" not in text, text


def test_tcp_peer_gone_for_good_exits_1_for_systemd(tmp_path):
    """The peer closes and never returns: after link.reconnect_timeout_s (3 s here) the daemon
    exits 1 (systemd's Restart=on-failure starts it again); it used to log every second
    forever."""
    port = free_tcp_port()
    log = tmp_path / "daemon.log"
    fake = FakeAutopilot("tcp", port, intruder_north_m=50_000.0).start()
    cfg = config(tmp_path, port, "reconnect_timeout_s = 3.0\n")
    d = daemon(f"tcp:127.0.0.1:{port}", cfg, tmp_path / "d.jsonl", log)
    try:
        until(lambda: ADSB in (fake.intervals or [{}])[0], 30.0, d, log)
        fake.drop()
        rc = d.wait(timeout=30)
    finally:
        stop(d)
        fake.stop()
    text = log.read_text()
    assert rc == 1, text
    assert "not up within 3 s" in text and "exiting (exit code 1)" in text, text
    assert text.count("not up yet") <= 2, text  # one line per 10 s of attempts, not per try


def test_unreachable_peer_at_start_is_waited_for_then_gives_up(tmp_path):
    """Nothing listening at start: "connecting to tcp:..." (not "listening on"); a peer that
    appears 2 s later is connected to; one that never does ends in exit 1 after
    link.reconnect_timeout_s (it used to be exit 2, "cannot open", at once)."""
    port = free_tcp_port()
    log = tmp_path / "daemon.log"
    cfg = config(tmp_path, port, "reconnect_timeout_s = 20.0\n")
    d = daemon(f"tcp:127.0.0.1:{port}", cfg, tmp_path / "d.jsonl", log)
    fake = FakeAutopilot("tcp", port, intruder_north_m=50_000.0)
    try:
        until(lambda: log.exists() and "connecting to tcp:127.0.0.1" in log.read_text(),
              30.0, d, log)
        time.sleep(2.0)
        fake.start()
        until(lambda: fake.connections == 1 and ADSB in fake.intervals[0], 30.0, d, log)
        d.send_signal(signal.SIGTERM)
        assert d.wait(timeout=15) == 0
    finally:
        stop(d)
        fake.stop()
    text = log.read_text()
    assert "listening on" not in text and "connected after" in text, text

    port = free_tcp_port()
    log2 = tmp_path / "daemon2.log"
    cfg = config(tmp_path, port, "reconnect_timeout_s = 2.0\n")
    d = daemon(f"tcp:127.0.0.1:{port}", cfg, tmp_path / "d2.jsonl", log2)
    try:
        rc = d.wait(timeout=60)
    finally:
        stop(d)
    assert rc == 1 and "not up within 2 s" in log2.read_text(), log2.read_text()


@pytest.mark.parametrize("kind", ["tcp", "udp"])
def test_ardupilot_then_px4_on_the_same_port(tmp_path, kind):
    """One `evoguard run`: an ArduCopter mock, then (stopped; a PX4 mock on the same port) the
    daemon identifies PX4 afresh and takes it in OFFBOARD. It used to ask the PX4 vehicle
    for GUIDED: "autopilot refused GUIDED; not in control" forever."""
    ep, url = links(kind)
    port = int(url.rsplit(":", 1)[1])
    cfg = write_config(tmp_path / "evoguard.toml", "paper-s1", port)
    log = tmp_path / "daemon.log"
    truth1, truth2 = tmp_path / "truth1.jsonl", tmp_path / "truth2.jsonl"
    procs: list[subprocess.Popen] = []
    try:
        if kind == "tcp":
            procs.append(mock([ep], truth1, 60.0, tmp_path / "mock1.log",
                              "--autopilot", "ardupilot"))
            time.sleep(1.0)
            d = daemon(url, cfg, tmp_path / "d.jsonl", log)
        else:
            d = daemon(url, cfg, tmp_path / "d.jsonl", log)
            time.sleep(1.0)
            procs.append(mock([ep], truth1, 60.0, tmp_path / "mock1.log",
                              "--autopilot", "ardupilot"))
        procs.append(d)
        until(lambda: truth1.exists() and "GUIDED" in [m for _, m, _ in modes_of(truth1)],
              30.0, d, log)
        stop(procs[0])
        time.sleep(1.0)
        procs.append(mock([ep], truth2, 60.0, tmp_path / "mock2.log", "--autopilot", "px4"))
        until(lambda: truth2.exists() and "OFFBOARD" in [m for _, m, _ in modes_of(truth2)],
              40.0, d, log)
        d.send_signal(signal.SIGTERM)
        assert d.wait(timeout=15) == 0
    finally:
        stop(*procs)
    text = log.read_text()
    assert "is px4 (was 1/1 arducopter): identified again" in text, text[-3000:]
    assert "refused GUIDED" not in text
