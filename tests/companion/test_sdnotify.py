"""sd_notify and the watchdog (issue 7) against a real unix datagram socket as NOTIFY_SOCKET,
path and abstract; then the daemon's READY/STATUS/WATCHDOG/STOPPING sequence end to end."""

import asyncio
import os
import socket
import time

import pytest

from companion import config as config_mod
from companion.daemon import Daemon
from companion.sdnotify import Notifier, Watchdog, watchdog_period_s
from tests.companion.test_security import Autopilot, port_of

pytestmark = pytest.mark.timeout(60)


def listener(address):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(address)
    s.settimeout(2.0)
    return s


def test_notify_to_a_path_socket(tmp_path):
    path = str(tmp_path / "notify")
    with listener(path) as s:
        n = Notifier({"NOTIFY_SOCKET": path})
        assert n.ready("link connected\nsecond line")
        assert s.recv(4096) == b"READY=1\nSTATUS=link connected second line"
        assert n.watchdog() and s.recv(4096) == b"WATCHDOG=1"
        n.close()


def test_notify_to_an_abstract_socket():
    name = f"evoguard-test-{os.getpid()}-{time.monotonic_ns()}"
    with listener("\0" + name) as s:
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.stopping("bye") and s.recv(4096) == b"STOPPING=1\nSTATUS=bye"
        n.close()


def test_no_socket_is_a_no_op_and_a_dead_socket_never_raises(tmp_path):
    assert not Notifier({}).notify(READY=1)
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody")})
    assert not n.watchdog() and n.errors == 1
    n.close()


def test_watchdog_period_is_half_of_watchdog_usec():
    assert watchdog_period_s({"WATCHDOG_USEC": "5000000"}) == 2.5
    assert watchdog_period_s({"WATCHDOG_USEC": "5000000", "WATCHDOG_PID": "1"}) is None
    assert watchdog_period_s({}) is None and watchdog_period_s({"WATCHDOG_USEC": "0"}) is None


def test_watchdog_withholds_pings_while_ticks_overrun(tmp_path):
    """Ticks taking > 5 tau ten times running: no ping until a tick is on time again."""
    path = str(tmp_path / "notify")
    with listener(path) as s:
        s.settimeout(0.05)
        w = Watchdog(Notifier({"NOTIFY_SOCKET": path}), 0.0, 0.2)
        t, ticks = 0.0, 0
        pinged, got = [], []
        for wall in [0.01] * 3 + [2.0] * 15 + [0.01] * 3:
            ticks += 1
            t += 0.2
            pinged.append(w.on_tick(t, ticks, wall))
            if pinged[-1]:  # drain: a unix datagram queue holds only ~10
                got.append(s.recv(64))
        assert pinged[:3] == [True] * 3
        assert pinged[3:12] == [True] * 9 and pinged[12:18] == [False] * 6  # 10th late: stop
        assert pinged[18:] == [True] * 3 and w.withheld == 6
        assert got == [b"WATCHDOG=1"] * 15
        w.notifier.close()


async def test_daemon_ready_only_after_autopilot_then_status_watchdog_stopping(tmp_path,
                                                                              monkeypatch):
    """The daemon starts with no autopilot: STATUS says waiting, no READY. The autopilot
    appears: READY=1 with a status line; WATCHDOG=1 at about 1/(WATCHDOG_USEC/2); control
    changes give STATUS lines; the stop sends STOPPING=1."""
    path = str(tmp_path / "notify")
    sock = listener(path)
    sock.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.setenv("WATCHDOG_USEC", "400000")  # ping every 0.2 s
    cfg = config_mod.from_mapping({"link": {"connect": "udpin:127.0.0.1:0"}}, "(t)")
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d))
    got: list[tuple[float, bytes]] = []
    t0 = time.monotonic()

    async def collect(duration_s):
        end = time.monotonic() + duration_s + 0.3
        while time.monotonic() < end:
            try:
                got.append((time.monotonic() - t0, sock.recv(4096)))
            except BlockingIOError:
                await asyncio.sleep(0.01)

    async def late_autopilot(duration_s):
        await asyncio.sleep(1.0)
        await ap.run(duration_s - 1.0)

    run = asyncio.ensure_future(d.run(install_signals=False))
    col = asyncio.ensure_future(collect(3.0))
    await late_autopilot(3.0)
    d.stop()
    await run
    await col
    sock.close()
    ap.close()
    msgs = [m.decode() for _, m in got]
    ready = [i for i, m in enumerate(msgs) if m.startswith("READY=1")]
    assert len(ready) == 1
    assert got[ready[0]][0] > 1.0  # not before the autopilot was heard
    assert msgs[0].startswith("STATUS=link waiting")
    assert "STATUS=link connected" in msgs[ready[0]]
    pings = [t for t, m in got if m == b"WATCHDOG=1"]
    assert 12 <= len(pings) <= 22  # ~3.3 s after start at one per 0.2 s
    assert any(m.startswith("STATUS=") and "control" in m for m in msgs[ready[0] + 1:])
    assert msgs[-1].startswith("STOPPING=1\nSTATUS=stopping")
