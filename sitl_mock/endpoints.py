"""UDP endpoints, as autopilot SITL offers them.

``udpout:HOST:PORT`` sends to a listener there (MAVSDK ``udpin://``, a GCS on 14550) from one
socket and takes replies on it. ``udpin:HOST:PORT`` binds and serves every peer it has heard
from (pymavlink's own ``udpin`` would answer only the last one). A URL may carry per-endpoint
faults as a query: ``udpin:127.0.0.1:14560?loss_pct=20&latency_s=0.1``.

Each endpoint is one MAVLink channel: its own encoders (so its own sequence numbers) per
source system, its own parsers per peer, its own fault model and counters.
"""

from __future__ import annotations

import asyncio
import logging
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qsl

from sitl_mock.faults import LinkFaults, read_faults
from sitl_mock.wire import MAVLinkMessage, encoder, parser

log = logging.getLogger("sitl_mock.endpoints")

#: A udpin peer not heard from for this long (wall s) is no longer sent to.
PEER_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class EndpointSpec:
    kind: str                   # "udpin" | "udpout"
    host: str
    port: int
    faults: dict[str, Any] = field(default_factory=dict)   # raw FAULT_SPEC overrides

    @property
    def url(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def _number(text: str) -> Any:
    if ":" in text:      # a window start:duration
        return [[float(v) for v in text.split(":")]]
    return float(text)


def parse_endpoint(url: str) -> EndpointSpec:
    """``udpin:HOST:PORT`` or ``udpout:HOST:PORT`` (``://`` also accepted), optional ``?faults``."""
    base, _, query = url.partition("?")
    kind, sep, rest = base.replace("://", ":", 1).partition(":")
    host, _, port_text = rest.rpartition(":")
    if kind not in ("udpin", "udpout") or not sep or not host:
        raise ValueError(f"--endpoint {url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--endpoint {url!r}: port must be an integer") from None
    if not 0 <= port <= 65535 or (kind == "udpout" and port == 0):
        raise ValueError(f"--endpoint {url!r}: port out of range")
    try:
        faults = {k: _number(v) for k, v in parse_qsl(query, strict_parsing=bool(query))}
    except ValueError as exc:
        raise ValueError(f"--endpoint {url!r}: bad fault query: {exc}") from None
    read_faults({**_zero_faults(), **faults}, f"--endpoint {url}")   # validate keys now
    return EndpointSpec(kind, host, port, faults)


def _zero_faults() -> dict[str, Any]:
    from evoguard.scenario import FAULT_SPEC

    return {k: f.default for k, f in FAULT_SPEC.items()}


OnMessage = Callable[["UdpEndpoint", MAVLinkMessage], None]
OnBad = Callable[["UdpEndpoint", str], None]


class UdpEndpoint(asyncio.DatagramProtocol):
    """One UDP channel of the vehicle."""

    def __init__(self, spec: EndpointSpec, faults: LinkFaults, on_message: OnMessage,
                 clock: Callable[[], float], speedup: float,
                 on_bad: OnBad | None = None) -> None:
        self.spec = spec
        self.faults = faults
        self._on_message = on_message
        self._on_bad = on_bad or (lambda ep, detail: None)
        self._clock = clock                 # simulated time, s
        self._speedup = speedup
        self._transport: asyncio.DatagramTransport | None = None
        self._encoders: dict[tuple[int, int], Any] = {}
        self._parsers: dict[Any, Any] = {}
        self._peers: dict[Any, float] = {}  # udpin: addr -> last heard (loop time)
        self._pending: set[asyncio.TimerHandle] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self.bad_frames = 0
        self.send_errors = 0
        self.local_port = 0

    def __repr__(self) -> str:
        return f"<UdpEndpoint {self.url} peers={len(self._peers)} stats={self.faults.stats}>"

    @property
    def url(self) -> str:
        return f"{self.spec.kind}:{self.spec.host}:{self.local_port or self.spec.port}" \
            if self.spec.kind == "udpin" else self.spec.url

    async def open(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self.spec.kind == "udpin":
            await self._loop.create_datagram_endpoint(
                lambda: self, local_addr=(self.spec.host, self.spec.port))
        else:
            await self._loop.create_datagram_endpoint(
                lambda: self, remote_addr=(self.spec.host, self.spec.port))
        assert self._transport is not None
        self.local_port = self._transport.get_extra_info("sockname")[1]

    def close(self) -> None:
        for h in self._pending:
            h.cancel()
        self._pending.clear()
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    def reset(self) -> None:
        """A reboot: sequence numbers start again from 0."""
        self._encoders.clear()

    # ------------------------------------------------------------- asyncio protocol
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = transport  # type: ignore[assignment]

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable for a listener not (yet) there: normal for udpout.
        self.send_errors += 1

    def datagram_received(self, data: bytes, addr: Any) -> None:
        if not self.faults.incoming_ok(self._clock()):
            return
        if self.spec.kind == "udpin":
            assert self._loop is not None
            self._peers[addr] = self._loop.time()
        p = self._parsers.get(addr)
        if p is None:
            p = self._parsers[addr] = parser()
        try:
            msgs = p.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some garbage even when robust
            self.bad_frames += 1
            self._on_bad(self, f"{len(data)} bytes from {addr}: {exc}")
            p.buf = bytearray()
            p.buf_index = 0
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.bad_frames += 1
                self._on_bad(self, f"from {addr}: {msg.reason}")
                continue
            self._on_message(self, msg)

    # ------------------------------------------------------------- sending
    def send(self, msg: MAVLinkMessage, sysid: int, compid: int = 1) -> None:
        enc = self._encoders.get((sysid, compid))
        if enc is None:
            enc = self._encoders[(sysid, compid)] = encoder(sysid, compid, self._emit)
        enc.send(msg)

    def _emit(self, frame: bytes) -> None:
        if self._transport is None:
            return
        for delay_s, data in self.faults.outgoing(frame, self._clock()):
            if delay_s <= 0:
                self._sendto(data)
            else:
                assert self._loop is not None
                wall = delay_s / self._speedup if self._speedup > 0 else 0.0
                handle = self._loop.call_later(wall, self._deliver, data)
                self._pending.add(handle)

    def _deliver(self, data: bytes) -> None:
        self._pending = {h for h in self._pending if not h.cancelled() and
                         h.when() > (self._loop.time() if self._loop else 0)}
        self._sendto(data)

    def _sendto(self, data: bytes) -> None:
        t = self._transport
        if t is None or t.is_closing():
            return
        if self.spec.kind == "udpout":
            t.sendto(data)
            return
        assert self._loop is not None
        now = self._loop.time()
        for addr, seen in list(self._peers.items()):
            if now - seen > PEER_TIMEOUT_S:
                del self._peers[addr]
                continue
            t.sendto(data, addr)


def link_faults(spec: EndpointSpec, base: dict[str, Any], rng: random.Random) -> LinkFaults:
    """The endpoint's faults: scenario/CLI ``base`` overridden by the URL query."""
    return LinkFaults.from_table(read_faults({**base, **spec.faults}, spec.url), rng)
