"""The MAVLink link: pymavlink's codec behind a small async interface (``recv``, ``send``).

Bytes arrive through asyncio transports (UDP and TCP protocols, a serial fd watched with
``loop.add_reader``): no busy polling, no thread per message. Each chunk goes through one
pymavlink parser; every decoded message is queued with its receive time on the daemon's clock.
Undecodable bytes are counted (``bad_data``), never raised. Sending packs with pymavlink, so
sequence numbers and CRCs are pymavlink's.

URL forms (pymavlink's): ``udpin:HOST:PORT`` (listen; reply to the last sender),
``udpout:HOST:PORT`` (send there; receive replies on the same socket), ``tcp:HOST:PORT``
(connect), ``serial:DEVICE:BAUD`` or ``DEVICE:BAUD`` (e.g. ``/dev/ttyACM0:921600``).

Issue 11: a tcp: or serial link whose peer goes away can be reopened (:meth:`MavlinkLink.reopen`;
the daemon retries with backoff and gives up after ``link.reconnect_timeout_s`` with
:class:`LinkGone`). While it is down, sends are dropped and counted (``tx_errors``), never
written to a closed transport.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import termios
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.errors import ConfigError, EvoguardError, LinkLost

#: Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
COMPANION_COMPID = 191
#: Messages waiting for the reader; beyond this the oldest are dropped (and counted).
QUEUE_MAX = 4096

_BAUDS = {b: getattr(termios, f"B{b}") for b in (9600, 19200, 38400, 57600, 115200, 230400,
                                                 460800, 500000, 921600, 1500000)
          if hasattr(termios, f"B{b}")}


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed link URL."""

    kind: str  # "udpin" | "udpout" | "tcp" | "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


#: The spellings users paste, from MAVSDK (``udp://``, ``udpin://``, ``udpout://``, ``tcp://``,
#: ``tcpout://``, ``serial://``), MAVProxy and pymavlink (``udp:``, ``udpin:``, ``udpout:``,
#: ``tcp:``, ``DEVICE,BAUD``), and what each means here. MAVSDK's and pymavlink's ``udp`` both
#: listen (bind), so both are udpin; ``tcp`` connects out to the autopilot (or router).
URL_FORMS = (
    ("udpin:HOST:PORT  udpin://HOST:PORT  udp:HOST:PORT  udp://HOST:PORT  udp://:PORT",
     "listen on HOST:PORT (bind); the autopilot or router sends to it"),
    ("udpout:HOST:PORT  udpout://HOST:PORT", "send to HOST:PORT (the autopilot listens there)"),
    ("tcp:HOST:PORT  tcp://HOST:PORT  tcpout://HOST:PORT",
     "connect to HOST:PORT (SITL's serial ports, mavlink-router's TCP server); reconnects"),
    ("serial:///dev/ttyX:BAUD  serial:/dev/ttyX:BAUD  /dev/ttyX:BAUD  /dev/ttyX,BAUD",
     "a serial port at BAUD"),
)
_SCHEMES = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp",
            "tcpout": "tcp"}


def url_help() -> str:
    """The accepted spellings, one per line (for --help and error messages)."""
    return "\n".join(f"  {forms}\n      {what}" for forms, what in URL_FORMS)


def parse_url(url: str, key: str = "link.connect") -> Endpoint:
    """Parse a link URL in any spelling of :data:`URL_FORMS`; a bad one raises
    :class:`ConfigError` naming ``key`` and saying what was wrong."""
    text = url.strip()
    scheme, sep, rest = text.partition("://")
    mavsdk = bool(sep)
    if not sep:
        scheme, sep, rest = text.partition(":")
        if text.startswith("/"):  # a bare device path
            scheme, rest = "serial", text
    scheme = scheme.lower()
    if scheme == "serial":
        return _serial(rest, url, key)
    if scheme in ("tcpin", "udpbcast"):
        raise ConfigError(key, f"{scheme}: is not supported (evoguard listens with udpin: and "
                          f"connects out with tcp:), got {url!r}")
    if scheme not in _SCHEMES or not sep:
        raise ConfigError(key, f"unknown scheme {scheme!r} in {url!r}; use one of: "
                          "udpin:, udpout:, tcp:, serial: (or MAVSDK's udp://, udpin://, "
                          "udpout://, tcp://, serial://)")
    kind = _SCHEMES[scheme]
    host, _, port_s = rest.rpartition(":")
    if not host and kind == "udpin" and mavsdk and rest.startswith(":"):
        host = "0.0.0.0"  # MAVSDK's udp://:14540 listens on every interface
    lowest = 0 if kind == "udpin" else 1  # udpin:HOST:0 listens on any free port
    if not host or not port_s.isdigit() or not lowest <= int(port_s) < 65536:
        raise ConfigError(key, f"expected {scheme}:HOST:PORT with a port {lowest}..65535, "
                          f"got {url!r}")
    return Endpoint(kind, host, int(port_s))


def _serial(rest: str, url: str, key: str) -> Endpoint:
    device, sep, baud_s = rest.rpartition(",")
    if not sep:
        device, _, baud_s = rest.rpartition(":")
    if not device.startswith("/") or not baud_s.isdigit():
        raise ConfigError(key, f"expected serial:/dev/DEVICE:BAUD (or /dev/DEVICE,BAUD), "
                          f"got {url!r}")
    if int(baud_s) not in _BAUDS:
        raise ConfigError(key, f"unsupported baud {baud_s} (known: {sorted(_BAUDS)})")
    return Endpoint("serial", device=device, baud=int(baud_s))


class LinkGone(EvoguardError):
    """Issue 11: the link could not be opened, or reopened, within ``timeout_s``: the daemon
    exits non-zero so systemd (Restart=on-failure) starts it again."""

    def __init__(self, endpoint: str, timeout_s: float, why: str) -> None:
        self.endpoint, self.timeout_s, self.why = endpoint, timeout_s, why
        super().__init__(f"link {endpoint} not up within {timeout_s:.0f} s ({why})")


@dataclass(frozen=True, slots=True)
class Received:
    """One decoded message and when it arrived (the daemon's monotonic clock, seconds)."""

    msg: Any
    t_rx_s: float
    addr: tuple[str, int] | None = None  # the UDP sender (issue 7: source filter); else None


class Link(Protocol):
    """What the daemon needs from a link; the pymavlink link and test stubs implement it."""

    async def recv(self) -> Received: ...
    async def send(self, msg: Any) -> None: ...
    async def close(self) -> None: ...


@dataclass
class LinkStats:
    rx_bytes: int = 0
    rx_messages: int = 0
    bad_data: int = 0
    queue_dropped: int = 0
    tx_messages: int = 0
    tx_errors: int = 0
    by_type: dict[str, int] = field(default_factory=dict)


class _Sink:
    """File-like object pymavlink writes packed frames to; hands them to the transport."""

    def __init__(self, write: Callable[[bytes], None]) -> None:
        self.write = write


class MavlinkLink:
    """A MAVLink2 link over UDP, TCP or serial. Build with :meth:`create`."""

    def __init__(self, endpoint: Endpoint, clock: Callable[[], float], sysid: int, compid: int):
        self.endpoint = endpoint
        self.stats = LinkStats()
        self._clock = clock
        self._queue: asyncio.Queue[Received] = asyncio.Queue(QUEUE_MAX)
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._mav = mavlink2.MAVLink(_Sink(self._write), srcSystem=sysid, srcComponent=compid)
        self._transport: Any = None
        self._fd: int | None = None
        self._peer: tuple[str, int] | None = None
        self._closed = asyncio.Event()
        self.on_rx_bytes: Callable[[bytes, float], None] | None = None  # recorders (tlog)
        self.on_tx_bytes: Callable[[bytes, float], None] | None = None
        self.signing_setup: Callable[[Any, Any], None] | None = None
        self.lock_peer = False  # issue 7: see feed() and set_peer()

    def __repr__(self) -> str:
        s = self.stats
        return (f"<MavlinkLink {self.endpoint} rx={s.rx_messages} bad={s.bad_data} "
                f"tx={s.tx_messages} peer={self._peer}>")

    @property
    def encoder(self) -> Any:
        """The pymavlink MAVLink object used to pack (for signing setup)."""
        return self._mav

    @property
    def parser(self) -> Any:
        return self._parser

    @classmethod
    async def create(cls, url: str, *, clock: Callable[[], float] | None = None,
                     sysid: int = 1, compid: int = COMPANION_COMPID) -> MavlinkLink:
        """Open the link described by ``url`` (see the module docstring)."""
        link = cls.unopened(url, clock=clock, sysid=sysid, compid=compid)
        try:
            await link._open(asyncio.get_running_loop())
        except OSError as exc:
            raise ConfigError("link.connect",
                              f"cannot open {link.endpoint}: {exc.strerror or exc}") from exc
        link._closed.clear()
        return link

    @classmethod
    def unopened(cls, url: str, *, clock: Callable[[], float] | None = None,
                 sysid: int = 1, compid: int = COMPANION_COMPID) -> MavlinkLink:
        """The link, not yet open: the daemon opens tcp:/serial links with :meth:`reopen`,
        retrying while the peer is not there yet (issue 11)."""
        ep = parse_url(url)
        link = cls(ep, clock or asyncio.get_running_loop().time, sysid, compid)
        link._closed.set()  # not open: recv raises LinkLost until reopen succeeds
        return link

    @property
    def reopenable(self) -> bool:
        """tcp: and serial links end when the peer goes; UDP sockets never do."""
        return self.endpoint.kind in ("tcp", "serial")

    @property
    def is_open(self) -> bool:
        return not self._closed.is_set()

    async def reopen(self) -> None:
        """Drop the old connection and open a new one (one attempt; OSError if it fails).
        The parser (and its signing state) is kept; half a frame from the old connection is
        dropped, it is not the new one's."""
        self._drop()
        p = self._parser
        if hasattr(p, "buf") and hasattr(p, "buf_index"):
            p.buf, p.buf_index, p.expected_length = bytearray(), 0, mavlink2.HEADER_LEN_V1 + 2
        await self._open(asyncio.get_running_loop())
        self._closed.clear()

    async def _open(self, loop: asyncio.AbstractEventLoop) -> None:
        ep = self.endpoint
        if ep.kind == "udpin":
            self._transport, _ = await loop.create_datagram_endpoint(
                lambda: _Udp(self), local_addr=(ep.host, ep.port))
        elif ep.kind == "udpout":
            self._peer = (ep.host, ep.port)
            self._transport, _ = await loop.create_datagram_endpoint(
                lambda: _Udp(self), remote_addr=(ep.host, ep.port))
        elif ep.kind == "tcp":
            self._transport, _ = await loop.create_connection(lambda: _Tcp(self), ep.host, ep.port)
        else:
            self._fd = _open_serial(ep.device, ep.baud)
            loop.add_reader(self._fd, self._read_serial)

    # -- receive ------------------------------------------------------------------------------
    def feed(self, data: bytes, addr: tuple[str, int] | None = None) -> None:
        """Parse one chunk of bytes (called by the transports; also usable by replay)."""
        t = self._clock()
        self.stats.rx_bytes += len(data)
        # Issue 7: with lock_peer, only the first sender sets the reply address; the daemon
        # moves it to the autopilot's (set_peer), so a stranger cannot redirect our setpoints.
        if addr is not None and self.endpoint.kind == "udpin" and (
                self._peer is None or not self.lock_peer):
            self._peer = addr
        if self.on_rx_bytes is not None:
            self.on_rx_bytes(data, t)
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink raises many types on hostile bytes
            self.stats.bad_data += 1
            return
        for m in msgs:
            name = m.get_type()
            if name == "BAD_DATA":
                self.stats.bad_data += 1
                continue
            self.stats.rx_messages += 1
            self.stats.by_type[name] = self.stats.by_type.get(name, 0) + 1
            if self._queue.full():
                self._queue.get_nowait()
                self.stats.queue_dropped += 1
            self._queue.put_nowait(Received(m, t, addr))

    def set_peer(self, addr: tuple[str, int]) -> None:
        """udpin: send to ``addr`` from now on (the daemon calls it for the autopilot)."""
        if self.endpoint.kind == "udpin":
            self._peer = addr

    def _read_serial(self) -> None:
        assert self._fd is not None
        try:
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return
        except OSError:
            self.connection_lost()
            return
        if not data:
            self.connection_lost()
            return
        self.feed(data)

    def connection_lost(self) -> None:
        self._closed.set()

    async def recv(self) -> Received:
        """Next decoded message; raises :class:`LinkLost` once the transport is gone."""
        if not self._queue.empty():
            return self._queue.get_nowait()
        get = asyncio.ensure_future(self._queue.get())
        lost = asyncio.ensure_future(self._closed.wait())
        try:
            done, _ = await asyncio.wait({get, lost}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for f in (get, lost):
                if not f.done():
                    f.cancel()
        if get in done:
            return get.result()
        raise LinkLost(0.0, f"{self.endpoint} (connection closed)")

    # -- send ---------------------------------------------------------------------------------
    async def send(self, msg: Any) -> None:
        """Pack and send one message (pymavlink sets sequence, CRC and, if set up, signature)."""
        self._mav.send(msg)

    def _write(self, buf: bytes) -> None:
        if self.on_tx_bytes is not None:
            self.on_tx_bytes(buf, self._clock())
        if self.endpoint.kind == "tcp" and (self._transport is None
                                            or self._transport.is_closing()):
            # Issue 11: not to a closed transport (asyncio warned "socket.send() raised
            # exception." every second); the daemon is reconnecting.
            self.stats.tx_errors += 1
            return
        if self.endpoint.kind == "serial" and self._fd is None:
            self.stats.tx_errors += 1
            return
        try:
            if self._fd is not None:
                os.write(self._fd, buf)
            elif self.endpoint.kind in ("udpin", "udpout"):
                if self._peer is None:
                    return  # udpin: nobody has talked to us yet
                self._transport.sendto(buf, None if self.endpoint.kind == "udpout" else self._peer)
            else:
                self._transport.write(buf)
            self.stats.tx_messages += 1
        except OSError:
            self.stats.tx_errors += 1

    async def close(self) -> None:
        self._drop()
        self._closed.set()

    def _drop(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._fd)
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None
        if self._transport is not None:
            self._transport.close()
            self._transport = None


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.link.feed(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.: keep going
        self.link.stats.tx_errors += 1


class _Tcp(asyncio.Protocol):
    def __init__(self, link: MavlinkLink) -> None:
        self.link = link

    def data_received(self, data: bytes) -> None:
        self.link.feed(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.link.connection_lost()


def _open_serial(device: str, baud: int) -> int:
    """Open a serial device raw and non-blocking at ``baud`` (termios; no extra dependency)."""
    fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        attrs[4] = attrs[5] = _BAUDS[baud]
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except termios.error:
        pass  # a pty has no baud rate; a real UART accepted the raw setting above
    return fd
