"""Issue 14: the operator's console. One readable line per event that matters, at INFO (or
WARNING), and the same events in the decision log; journald-friendly priorities; a line for
SIGTERM and a periodic summary of what was rejected.

The encounters are flown by `run_demo` (the mock over real UDP, the daemon in this process),
so the lines are the daemon's own."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from evoguard.demo import free_udp_port, run_demo

pytestmark = [pytest.mark.realtime, pytest.mark.slow]
EVOGUARD = Path(sys.executable).with_name("evoguard")


def _fly(tmp_path: Path, caplog: pytest.LogCaptureFixture, **kw) -> tuple[list[str], list[dict]]:
    caplog.set_level(logging.INFO, logger="evoguard")
    keep: dict = {}
    run_demo("paper-s1", 10.0, workdir=str(tmp_path), keep=keep, sim_s=45.0, **kw)
    lines = [r.getMessage() for r in caplog.records if r.name == "evoguard"]
    events = [r for r in map(json.loads, keep["decisions"].read_text().splitlines())
              if "event" in r]
    return lines, events


def _index(lines: list[str], needle: str) -> int:
    hits = [i for i, ln in enumerate(lines) if needle in ln]
    assert hits, f"no line with {needle!r} in:\n" + "\n".join(lines)
    return hits[0]


def test_a_head_on_tells_the_whole_story_in_order(tmp_path, caplog) -> None:
    lines, events = _fly(tmp_path, caplog)
    order = [_index(lines, "autopilot adopted: px4"),
             _index(lines, "traffic source seen: ADSB_VEHICLE"),
             _index(lines, "track A00000: new, ADS-B unmanned at"),
             _index(lines, "conflict: A00000 at"),
             _index(lines, "avoiding traffic in OFFBOARD, from MISSION: yielding to A00000"),
             _index(lines, "control handed back to MISSION")]
    assert order == sorted(order)
    conflict = lines[order[3]]
    assert "rule head-on: we yield; turning right to" in conflict
    assert "domain entry in" in conflict
    kinds = [e["event"] for e in events]
    for kind in ("autopilot", "traffic-source", "track-new", "conflict", "commander"):
        assert kind in kinds, kinds
    c = next(e for e in events if e["event"] == "conflict")
    assert c["id"] == "A00000" and c["rule"] == "head-on" and c["own_yields"] is True
    assert c["entry_s"] > 0 and c["range_m"] > 100


def test_advisory_mode_says_what_it_would_do(tmp_path, caplog) -> None:
    lines, _ = _fly(tmp_path, caplog, overrides={"avoid": {"mode": "advisory"}})
    assert "we yield; would be turning right to" in lines[_index(lines, "conflict: A00000")]
    assert not any("avoiding traffic" in ln for ln in lines)


def test_a_disarmed_vehicle_with_traffic_says_why_it_does_nothing(tmp_path, caplog) -> None:
    lines, events = _fly(tmp_path, caplog, mock_args=["--start", "ground"])
    assert "the vehicle is disarmed: not taking control" in lines[_index(lines, "conflict:")]
    assert any(e["event"] == "disarmed" for e in events)
    assert not any("avoiding traffic" in ln for ln in lines)


def test_sigterm_line_reject_summary_and_journal_priorities(tmp_path) -> None:
    """`evoguard run` under systemd's JOURNAL_STREAM: every stderr line starts with a syslog
    priority; garbage datagrams are summarised within the minute; SIGTERM says it stops."""
    port = free_udp_port()
    mock = subprocess.Popen([sys.executable, "-P", "-m", "sitl_mock", "-s", "paper-s1",
                             "--speedup", "20", "--duration", "2000",
                             "--endpoint", f"udpout:127.0.0.1:{port}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    env = dict(os.environ, JOURNAL_STREAM="8:12345")
    daemon = subprocess.Popen([str(EVOGUARD), "run", "--connect", f"udpin:127.0.0.1:{port}",
                               "--speedup", "20", "--advisory"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(4.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(30):
                s.sendto(b"\xfd\x09garbage-not-mavlink", ("127.0.0.1", port))
        time.sleep(4.0)  # > 60 s of daemon time at 20x
        daemon.send_signal(signal.SIGTERM)
        _, err = daemon.communicate(timeout=30)
    finally:
        for p in (daemon, mock):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln[:3] in ("<2>", "<3>", "<4>", "<6>", "<7>") for ln in lines), lines
    assert any(ln.startswith("<6>autopilot adopted") for ln in lines), lines
    assert any("rejected in the last 60 s" in ln and "undecodable frames" in ln for ln in lines), lines
    assert any(ln.startswith("<4>SIGTERM received: stopping") for ln in lines), lines
    assert daemon.returncode == 0
