"""Live replay: play a tlog's frames onto a MAVLink UDP endpoint, paced by log time.

Each record's original frame bytes (as the log holds them, MAVLink 1 or 2) go out in one
datagram at ``t0 + (t_log - t_log0) / rate`` on the event loop's monotonic clock: real time at
``rate = 1``, X times faster at ``rate = X``. Pacing is absolute (no drift from accumulated
sleeps); a late frame goes out at once, never skipped. Log time is the replay's monotonic log
time (:func:`companion.replay.log_times`), so a joined recording plays its segments one after
the other instead of jumping back.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from dataclasses import dataclass

from companion.errors import ConfigError
from companion.link import parse_url


@dataclass
class PlayStats:
    frames: int = 0
    bytes: int = 0
    late_frames: int = 0   # sent more than 50 ms (wall) after their due time
    wall_s: float = 0.0
    log_s: float = 0.0


class _Sender(asyncio.DatagramProtocol):
    def error_received(self, exc: Exception) -> None:  # nobody listening yet: keep playing
        pass


async def play(frames: Sequence[tuple[float, bytes]], url: str, rate: float = 1.0,
               limit_s: float | None = None) -> PlayStats:
    """Send ``frames`` ((log time s, frame bytes), in time order) to ``url`` (udpout:HOST:PORT)
    at ``rate`` times real time; stop after ``limit_s`` of log time if given."""
    if not rate > 0:
        raise ValueError(f"--rate: must be > 0, got {rate}")
    ep = parse_url(url, "--to")
    if ep.kind != "udpout":
        raise ConfigError("--to", f"live replay sends to udpout:HOST:PORT, got {url!r}")
    loop = asyncio.get_running_loop()
    try:
        transport, _ = await loop.create_datagram_endpoint(_Sender, remote_addr=(ep.host, ep.port))
    except OSError as exc:
        raise ConfigError("--to", f"cannot open {ep}: {exc.strerror or exc}") from exc
    st = PlayStats()
    try:
        if not frames:
            return st
        t_log0 = frames[0][0]
        t_wall0 = loop.time()
        for t_log, buf in frames:
            if limit_s is not None and t_log - t_log0 > limit_s:
                break
            due = t_wall0 + (t_log - t_log0) / rate
            delay = due - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            elif delay < -0.05:
                st.late_frames += 1
            transport.sendto(buf)
            st.frames += 1
            st.bytes += len(buf)
            st.log_s = t_log - t_log0
        st.wall_s = loop.time() - t_wall0
    finally:
        transport.close()
    return st
