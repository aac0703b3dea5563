"""Issue 14: the connection URLs users paste (MAVSDK, MAVProxy, pymavlink spellings) are read
as they mean there, anything else is "unknown scheme" in one line, and a pasted MAVSDK URL
really connects (a daemon subprocess, the mock on real UDP)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.errors import ConfigError
from companion.link import Endpoint, parse_url
from evoguard.demo import free_udp_port

EVOGUARD = Path(sys.executable).with_name("evoguard")


@pytest.mark.parametrize(("url", "want"), [
    ("udpin:127.0.0.1:14540", Endpoint("udpin", "127.0.0.1", 14540)),
    ("udp:127.0.0.1:14540", Endpoint("udpin", "127.0.0.1", 14540)),      # pymavlink: listens
    ("udp://127.0.0.1:14540", Endpoint("udpin", "127.0.0.1", 14540)),    # MAVSDK v1
    ("udp://:14540", Endpoint("udpin", "0.0.0.0", 14540)),               # MAVSDK, any address
    ("udpin://0.0.0.0:14540", Endpoint("udpin", "0.0.0.0", 14540)),      # MAVSDK v2
    ("udpout://127.0.0.1:14580", Endpoint("udpout", "127.0.0.1", 14580)),
    ("udpout:127.0.0.1:14580", Endpoint("udpout", "127.0.0.1", 14580)),
    ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
    ("tcp://127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
    ("tcpout://localhost:5760", Endpoint("tcp", "localhost", 5760)),
    ("serial:///dev/ttyACM0:57600", Endpoint("serial", device="/dev/ttyACM0", baud=57600)),
    ("serial:/dev/ttyAMA0:921600", Endpoint("serial", device="/dev/ttyAMA0", baud=921600)),
    ("/dev/ttyUSB0:115200", Endpoint("serial", device="/dev/ttyUSB0", baud=115200)),
    ("/dev/ttyACM0,921600", Endpoint("serial", device="/dev/ttyACM0", baud=921600)),  # MAVProxy
])
def test_spellings(url: str, want: Endpoint) -> None:
    assert parse_url(url) == want


@pytest.mark.parametrize(("url", "says"), [
    ("http://127.0.0.1:80", "unknown scheme 'http'"),
    ("mavlink://x:1", "unknown scheme 'mavlink'"),
    ("tcpin:0.0.0.0:5760", "not supported"),
    ("udp://127.0.0.1", "HOST:PORT"),
    ("udpout:127.0.0.1:0", "port 1..65535"),
    ("/dev/ttyACM0:12345", "unsupported baud"),
])
def test_bad_urls_name_the_key_and_the_problem(url: str, says: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_url(url)
    assert err.value.key == "link.connect" and says in str(err.value)


@pytest.mark.realtime
def test_a_pasted_mavsdk_url_connects(tmp_path: Path) -> None:
    """`udp://127.0.0.1:PORT` used to fail with "Name or service not known"; now it listens,
    says how it read the URL, and adopts the mock that sends there."""
    port = free_udp_port()
    daemon = subprocess.Popen([str(EVOGUARD), "run", "--connect", f"udp://127.0.0.1:{port}",
                               "--advisory"], stderr=subprocess.PIPE, text=True)
    mock = subprocess.Popen([sys.executable, "-P", "-m", "sitl_mock", "-s", "paper-s1",
                             "--endpoint", f"udpout:127.0.0.1:{port}", "--duration", "60"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(6.0)
        daemon.terminate()
        _, err = daemon.communicate(timeout=30)
    finally:
        for p in (daemon, mock):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    assert f"read as udpin:127.0.0.1:{port}" in err, err
    assert "autopilot adopted: px4" in err, err


def test_run_refuses_an_unknown_scheme_in_one_line() -> None:
    out = subprocess.run([str(EVOGUARD), "run", "--connect", "http://127.0.0.1:1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "unknown scheme 'http'" in out.stderr and len(out.stderr.strip().splitlines()) == 1
