"""A tiny sd_notify(3) client and the watchdog policy the daemon follows.

systemd (``Type=notify``) passes ``NOTIFY_SOCKET``: a unix datagram socket path, or an abstract
socket when it starts with ``@``. We send ``READY=1`` once the autopilot link is up,
``STATUS=...`` when the state changes, ``WATCHDOG=1`` while the decision loop is healthy, and
``STOPPING=1`` on the way out. No dependency: one ``socket.sendto`` per notification. Without
``NOTIFY_SOCKET`` (run by hand, in tests) every call is a no-op that returns False.

The watchdog is fed from the event loop (the ticker), never from a thread, so a stalled loop
stops the pings and systemd restarts the service after ``WatchdogSec``. A loop that runs but
does not decide (ticks not advancing, or a tick taking longer than its period many times in a
row) is not healthy either: :class:`Watchdog` withholds the ping then.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping

__all__ = ["Notifier", "Watchdog", "watchdog_period_s"]


class Notifier:
    """Sends sd_notify datagrams to ``NOTIFY_SOCKET`` (read once, at construction)."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        path = env.get("NOTIFY_SOCKET", "")
        # "@name" is the abstract namespace: a leading NUL byte on Linux.
        self.address: str | bytes | None = (
            None if not path else b"\0" + path[1:].encode() if path.startswith("@") else path)
        self.sent = 0
        self.errors = 0
        self._sock: socket.socket | None = None

    def __repr__(self) -> str:
        return f"<Notifier address={self.address!r} sent={self.sent} errors={self.errors}>"

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=value`` lines (``notify(READY=1, STATUS="connected")``); True if sent.

        Never raises: a missing or broken notify socket must not stop the avoidance loop
        (systemd then restarts us on the watchdog, which is the right outcome)."""
        if self.address is None:
            return False
        text = "\n".join(f"{k}={_one_line(str(v))}" for k, v in fields.items())
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            self._sock.sendto(text.encode(), self.address)
        except OSError:
            self.errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        return self.notify(READY=1, STATUS=status)

    def status(self, status: str) -> bool:
        return self.notify(STATUS=status)

    def watchdog(self) -> bool:
        return self.notify(WATCHDOG=1)

    def stopping(self, status: str = "stopping") -> bool:
        return self.notify(STOPPING=1, STATUS=status)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _one_line(text: str) -> str:
    # A newline would start a new KEY=value assignment in the datagram.
    return text.replace("\n", " ").replace("\r", " ")


def watchdog_period_s(environ: Mapping[str, str] | None = None) -> float | None:
    """Half of systemd's ``WATCHDOG_USEC`` (the sd_watchdog_enabled(3) advice), in seconds;
    None when the watchdog is off or ``WATCHDOG_PID`` names another process."""
    env = os.environ if environ is None else environ
    usec = env.get("WATCHDOG_USEC", "")
    pid = env.get("WATCHDOG_PID", "")
    if not usec.isdigit() or int(usec) == 0 or (pid and pid != str(os.getpid())):
        return None
    return int(usec) / 2e6


class Watchdog:
    """Decides, once per tick, whether the decision loop is healthy and pings if so.

    Healthy means: the tick counter advanced since the last ping and the last ``window``
    ticks did not all overrun their period (``late_factor`` x tau). ``period_s`` limits the
    ping rate (None: no watchdog configured, nothing is sent).
    """

    def __init__(self, notifier: Notifier, period_s: float | None, tau_s: float,
                 *, late_factor: float = 5.0, window: int = 10) -> None:
        self.notifier = notifier
        self.period_s = period_s
        self.tau_s = tau_s
        self.late_factor = late_factor
        self.window = window
        self.pings = 0
        self.withheld = 0
        self._last_ping_s: float | None = None
        self._last_ticks = -1
        self._late_run = 0

    def __repr__(self) -> str:
        return (f"<Watchdog period={self.period_s} pings={self.pings} withheld={self.withheld} "
                f"late_run={self._late_run}>")

    def healthy(self, ticks: int, tick_wall_s: float) -> bool:
        late = tick_wall_s > self.late_factor * self.tau_s
        self._late_run = self._late_run + 1 if late else 0
        return ticks > self._last_ticks and self._late_run < self.window

    def on_tick(self, now_s: float, ticks: int, tick_wall_s: float) -> bool:
        """Call after every tick (``now_s`` on a monotonic wall clock); True if it pinged."""
        ok = self.healthy(ticks, tick_wall_s)
        if self.period_s is None:
            return False
        if not ok:
            self.withheld += 1
            return False
        # Half a tick of slack: ticks land on a grid, so "< period" would skip to the next
        # tick and stretch every interval by up to one tau.
        slack = 0.5 * self.tau_s
        if self._last_ping_s is not None and now_s - self._last_ping_s < self.period_s - slack:
            return False
        self._last_ticks = ticks
        self._last_ping_s = now_s
        if self.notifier.watchdog():
            self.pings += 1
            return True
        return False
