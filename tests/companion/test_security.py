"""Security of the autopilot link (issue 7): MAVLink2 signing, the source filter, no secret in
any log. A scripted autopilot (real pymavlink bytes on a real UDP socket) talks to an in-process
daemon listening on an ephemeral loopback port; strangers talk to the same port.
"""

import asyncio
import contextlib
import json
import logging
import os
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion import config as config_mod
from companion.daemon import Daemon
from companion.errors import ConfigError
from companion.security import load_key, setup_signing

pytestmark = pytest.mark.timeout(60)

KEY = bytes(range(1, 33))
PX4_MISSION = (4 << 16) | (4 << 24)  # PX4 AUTO.MISSION custom_mode
INTRUDER_ICAO = 0xABC123


class Autopilot:
    """A PX4-flavoured autopilot in a few lines: HEARTBEAT, own-ship GLOBAL_POSITION_INT flying
    north at 10 m/s, and one ADS-B intruder head-on from 600 m; it records what the daemon sends
    back. ``key`` signs everything it sends (pymavlink's own signing)."""

    def __init__(self, port: int, *, sysid: int = 1, key: bytes | None = None,
                 intruder: bool = True) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=1)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            from companion.security import signing_timestamp
            self.mav.signing.timestamp = signing_timestamp()
        self.parser = M.MAVLink(None)
        if key is not None:
            self.parser.signing.secret_key = key
        self.received: list = []
        self.intruder = intruder
        self.t_s = 0.0

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def own_position(self, t_s: float):
        return M.MAVLink_global_position_int_message(
            int(t_s * 1000), int((47.0 + 10.0 * t_s / 111_200) * 1e7), int(8.0e7), 550_000,
            50_000, 1000, 0, 0, 0)

    def adsb(self, t_s: float, icao: int = INTRUDER_ICAO):
        lat = 47.0 + (600.0 - 10.0 * t_s) / 111_200
        flags = (M.ADSB_FLAGS_VALID_COORDS | M.ADSB_FLAGS_VALID_ALTITUDE |
                 M.ADSB_FLAGS_VALID_HEADING | M.ADSB_FLAGS_VALID_VELOCITY)
        return M.MAVLink_adsb_vehicle_message(icao, int(lat * 1e7), int(8.0e7), 1, 550_000,
                                              18000, 1000, 0, b"INTRUDR", 14, 0, flags, 0)

    def heartbeat(self):
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                           M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED |
                                           M.MAV_MODE_FLAG_SAFETY_ARMED, PX4_MISSION,
                                           M.MAV_STATE_ACTIVE, 3)

    def drain(self) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            self.received.extend(self.parser.parse_buffer(data) or [])

    def of(self, name: str) -> list:
        return [m for m in self.received if m.get_type() == name]

    async def run(self, duration_s: float, rate_hz: float = 20.0) -> None:
        """Fly for ``duration_s`` wall seconds (a real-time clock: the daemon's)."""
        dt = 1.0 / rate_hz
        n = 0
        while self.t_s < duration_s:
            if n % int(rate_hz / 4) == 0:
                self.send(self.heartbeat())
            if n % 2 == 0:
                self.send(self.own_position(self.t_s))
            if self.intruder and n % int(rate_hz / 2) == 0:
                self.send(self.adsb(self.t_s))
            self.drain()
            await asyncio.sleep(dt)
            self.t_s += dt
            n += 1

    def close(self) -> None:
        self.sock.close()


def config(tmp_path: Path, **security) -> config_mod.Config:
    raw = {"link": {"connect": "udpin:127.0.0.1:0", "target_sysid": 1},
           "log": {"decisions": str(tmp_path / "decisions.jsonl")},
           "security": security}
    return config_mod.from_mapping(raw, "(test)")


def key_file(tmp_path: Path, mode: int = 0o600, data: bytes = KEY) -> Path:
    p = tmp_path / "signing.key"
    p.write_bytes(data)
    p.chmod(mode)
    return p


def port_of(daemon: Daemon) -> int:
    return daemon.link._transport.get_extra_info("sockname")[1]


async def fly(daemon: Daemon, *actors, duration_s: float = 3.0) -> None:
    run = asyncio.ensure_future(daemon.run(install_signals=False))
    try:
        await asyncio.gather(*(a(duration_s) if callable(a) else a.run(duration_s)
                               for a in actors))
    finally:
        daemon.stop()
        await run


def steered(daemon: Daemon) -> bool:
    """The daemon decided to act on the intruder (wants control, streams setpoints)."""
    c = daemon.commander
    return c is not None and (c.setpoints_sent > 0 or c.takeovers > 0)


# -- the key file --------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_group_or_world_readable_key_is_refused_naming_the_key(tmp_path, mode):
    p = key_file(tmp_path, mode)
    with pytest.raises(ConfigError) as e:
        load_key(p)
    assert e.value.key == "security.signing_key_file" and f"{mode:04o}" in e.value.problem
    assert KEY.hex() not in str(e.value) and repr(KEY) not in str(e.value)
    with pytest.raises(ConfigError) as e2:
        config(tmp_path, signing_key_file=str(p))
    assert e2.value.key == "security.signing_key_file"


def test_key_file_forms(tmp_path):
    assert load_key(key_file(tmp_path)) == KEY
    assert load_key(key_file(tmp_path, data=KEY.hex().encode() + b"\n")) == KEY
    with pytest.raises(ConfigError, match="32 bytes or 64 hex"):
        load_key(key_file(tmp_path, data=b"short"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_key(tmp_path / "missing.key")
    with pytest.raises(ConfigError) as e:
        config(tmp_path, require_signing=True)
    assert e.value.key == "security.require_signing"


# -- signing ---------------------------------------------------------------------------------------
async def test_signed_autopilot_is_obeyed_and_our_frames_are_signed(tmp_path):
    """With require_signing, a signing autopilot is adopted and its intruder avoided; every
    frame the daemon sends carries a valid signature (the autopilot's parser checks it)."""
    cfg = config(tmp_path, signing_key_file=str(key_file(tmp_path)), require_signing=True)
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d), key=KEY)
    await fly(d, ap)
    ap.close()
    assert d.commander is not None and steered(d)
    assert ap.received and all(m._signed for m in ap.received)
    assert ap.of("SET_POSITION_TARGET_LOCAL_NED") and ap.of("COLLISION")
    assert ap.parser.signing.badsig_count == 0
    assert d.filter.rejects["unsigned"] == 0


async def test_unsigned_and_wrongly_signed_senders_are_rejected_and_counted(tmp_path):
    """require_signing: an unsigned autopilot and one signing with another key are never
    adopted, their ADS-B never becomes a track, and every frame is counted as unsigned."""
    cfg = config(tmp_path, signing_key_file=str(key_file(tmp_path)), require_signing=True)
    d = await Daemon.create(cfg)
    unsigned = Autopilot(port_of(d))
    wrong = Autopilot(port_of(d), key=bytes(32))
    await fly(d, unsigned, wrong, duration_s=2.0)
    for a in (unsigned, wrong):
        a.close()
    assert d.commander is None and len(d.tracks) == 0 and not steered(d)
    rej = d.filter.rejects
    assert rej["unsigned", "HEARTBEAT"] > 10 and rej["unsigned", "ADSB_VEHICLE"] > 5
    assert d.link.parser.signing.badsig_count > 0  # the wrong key's frames had a signature
    assert d.link.stats.rx_messages == 0  # nothing got past pymavlink's signature check


async def test_signing_optional_accepts_unsigned(tmp_path):
    """signing_key_file without require_signing: we sign, unsigned peers still work."""
    cfg = config(tmp_path, signing_key_file=str(key_file(tmp_path)))
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d))
    await fly(d, ap)
    ap.close()
    assert steered(d) and d.filter.rejects.total() == 0


async def test_commands_to_us_are_never_acted_on(tmp_path):
    """COMMAND_LONG/INT, SET_MODE, PARAM_SET and SETUP_SIGNING sent to the daemon, even by the
    autopilot's sysid, are counted as command_ignored and never reach the core."""
    cfg = config(tmp_path)
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d))
    seen: list[str] = []
    orig = d.core.on_message
    d.core.on_message = lambda m, t: (seen.append(m.get_type()), orig(m, t))

    async def commands(duration_s: float) -> None:
        await asyncio.sleep(0.5)
        for _ in range(5):
            ap.send(M.MAVLink_command_long_message(1, 191, M.MAV_CMD_DO_SET_MODE, 0, 1, 0, 0,
                                                   0, 0, 0, 0))
            ap.send(M.MAVLink_command_int_message(1, 191, 0, M.MAV_CMD_DO_REPOSITION, 0, 0,
                                                  0, 0, 0, 0, 0, 0, 0))
            ap.send(M.MAVLink_set_mode_message(1, 1, 0))
            ap.send(M.MAVLink_param_set_message(1, 191, b"AVD_ENABLE", 0.0, 9))
            ap.send(M.MAVLink_setup_signing_message(1, 191, bytes(32), 0))
            await asyncio.sleep(0.05)

    await fly(d, ap, commands, duration_s=2.0)
    ap.close()
    for name in ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET", "SETUP_SIGNING"):
        assert d.filter.rejects["command_ignored", name] == 5, name
        assert name not in seen


# -- strangers -------------------------------------------------------------------------------------
async def test_stranger_on_the_same_port_cannot_take_control_or_redirect(tmp_path, caplog):
    """Without signing. The real autopilot flies with no traffic. A stranger on another UDP
    socket sends (a) HEARTBEATs as another autopilot (sysid 7), (b) HEARTBEATs claiming to *be*
    the autopilot (sysid 1) with another mode, (c) ADS-B traffic head-on and its own position
    (a drone on a collision course) from sysid 7, and (d) ADS-B and own-ship positions as
    sysid 1 from its own address. None of it becomes a track, a mode, or control;
    the daemon's frames keep going to the real autopilot (the stranger gets nothing after its
    first datagram); each kind is counted and logged."""
    caplog.set_level(logging.WARNING, logger="evoguard.security")
    cfg = config(tmp_path)
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d), intruder=False)
    other = Autopilot(port_of(d), sysid=7)
    same_id = Autopilot(port_of(d), sysid=1)
    same_id.heartbeat = lambda: M.MAVLink_heartbeat_message(  # type: ignore[method-assign]
        M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 3 << 16, M.MAV_STATE_ACTIVE, 3)

    async def late(a, delay):
        async def go(duration_s):
            await asyncio.sleep(delay)
            await a.run(duration_s - delay)
        return go

    await fly(d, ap, await late(other, 0.5), await late(same_id, 0.5), duration_s=3.0)
    for a in (ap, other, same_id):
        a.close()
    assert d.commander is not None and d.core.autopilot == (1, 1)
    assert d.commander.mode == PX4_MISSION  # the spoofed mode never reached the commander
    assert len(d.tracks) == 0 and not steered(d)
    rej = d.filter.rejects
    assert rej["other_autopilot", "HEARTBEAT"] > 5
    assert rej["untrusted_adsb", "ADSB_VEHICLE"] > 5
    assert rej["untrusted_traffic", "GLOBAL_POSITION_INT"] > 5  # sysid 7's "drone"
    assert rej["peer_mismatch", "HEARTBEAT"] > 5 and rej["peer_mismatch", "ADSB_VEHICLE"] > 5
    assert rej["peer_mismatch", "GLOBAL_POSITION_INT"] > 5
    assert ap.of("HEARTBEAT") and not other.of("HEARTBEAT") and not same_id.of("HEARTBEAT")
    logged = " ".join(r.getMessage() for r in caplog.records)
    for reason in ("other_autopilot", "untrusted_adsb", "peer_mismatch"):
        assert reason in logged


async def test_allowed_peers_drop_everything_else(tmp_path):
    cfg = config(tmp_path, allowed_peers=["127.0.0.2"])
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d))
    await fly(d, ap, duration_s=1.0)
    ap.close()
    assert d.commander is None and d.filter.rejects["untrusted_peer"] > 10


# -- no secret anywhere ------------------------------------------------------------------------
async def test_no_secret_in_logs_decision_logs_or_tlogs(tmp_path, caplog):
    """A signed flight with logging at DEBUG, a decision log and a byte recorder on both
    directions (what a tlog writes): the key, its hex and its base64 appear nowhere; neither in
    the repr of the daemon, link, config or filter."""
    import base64

    caplog.set_level(logging.DEBUG)
    kf = key_file(tmp_path)
    cfg = config(tmp_path, signing_key_file=str(kf), require_signing=True)
    d = await Daemon.create(cfg)
    tlog = bytearray()
    d.link.on_rx_bytes = lambda b, t: tlog.extend(b)
    d.link.on_tx_bytes = lambda b, t: tlog.extend(b)
    ap = Autopilot(port_of(d), key=KEY)
    stranger = Autopilot(port_of(d), sysid=9)  # unsigned: rejected and logged
    await fly(d, ap, stranger, duration_s=2.5)
    ap.close()
    stranger.close()
    assert steered(d) and len(tlog) > 3_000
    texts = [r.getMessage() for r in caplog.records]
    texts += [repr(d), repr(d.link), repr(cfg), repr(d.filter), str(cfg.security)]
    decisions = (tmp_path / "decisions.jsonl").read_text()
    assert decisions and all(json.loads(x) for x in decisions.splitlines())
    blob_text = "\n".join(texts) + decisions
    for form in (KEY.hex(), KEY.hex().upper(), base64.b64encode(KEY).decode(), repr(KEY)):
        assert form not in blob_text
    assert KEY not in bytes(tlog) and KEY not in decisions.encode()


def test_setup_signing_rejects_bad_key_length():
    with pytest.raises(ConfigError):
        setup_signing(M.MAVLink(None), M.MAVLink(None), b"x" * 31, required=True)


@pytest.fixture(autouse=True)
def _no_notify_socket(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    monkeypatch.delenv("WATCHDOG_USEC", raising=False)
    yield
    with contextlib.suppress(Exception):
        os.environ.pop("EVOGUARD_TEST", None)
