"""The pymavlink link over real loopback sockets and a real pty: decode, send, count bad bytes."""

import asyncio
import os
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.errors import ConfigError, LinkLost
from companion.link import MavlinkLink, parse_url


def _heartbeat():
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)


def _packer(sysid=1, compid=1):
    return M.MAVLink(None, srcSystem=sysid, srcComponent=compid)


@pytest.mark.parametrize(("url", "kind"), [("udpin:0.0.0.0:14540", "udpin"),
                                           ("udpout:127.0.0.1:14550", "udpout"),
                                           ("tcp:127.0.0.1:5760", "tcp"),
                                           ("/dev/ttyACM0:57600", "serial"),
                                           ("serial:/dev/ttyUSB0:921600", "serial")])
def test_parse_url(url, kind):
    """pymavlink-style URLs parse to their kind."""
    assert parse_url(url).kind == kind


@pytest.mark.parametrize("url", ["udpin:14540", "tcp:host:99999", "bogus", "/dev/tty:123"])
def test_bad_url_names_the_key(url):
    """A malformed URL raises ConfigError naming link.connect."""
    with pytest.raises(ConfigError, match="link.connect"):
        parse_url(url)


async def test_udpin_receives_and_replies_to_the_sender():
    """udpin: messages from a real UDP socket decode; replies go back to that sender."""
    link = await MavlinkLink.create("udpin:127.0.0.1:0")
    port = link._transport.get_extra_info("sockname")[1]
    loop = asyncio.get_running_loop()
    got: asyncio.Queue[bytes] = asyncio.Queue()

    class Peer(asyncio.DatagramProtocol):
        def datagram_received(self, data, addr):
            got.put_nowait(data)

    tr, _ = await loop.create_datagram_endpoint(Peer, remote_addr=("127.0.0.1", port))
    try:
        mav = _packer()
        tr.sendto(_heartbeat().pack(mav))
        r = await asyncio.wait_for(link.recv(), 5)
        assert r.msg.get_type() == "HEARTBEAT" and r.msg.get_srcSystem() == 1
        await link.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER,
                                                    M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        data = await asyncio.wait_for(got.get(), 5)
        back = _packer().parse_buffer(data)
        assert back[0].get_type() == "HEARTBEAT" and back[0].get_srcComponent() == 191
    finally:
        tr.close()
        await link.close()


async def test_garbage_between_frames_is_counted_not_raised():
    """Line noise (no frame start bytes in it) and a corrupted frame between good frames: the
    good ones decode, the bad ones are counted. (Noise holding a start byte can swallow the
    next frame whole; the daemon fuzz test covers that.)"""
    link = await MavlinkLink.create("udpin:127.0.0.1:0")
    try:
        mav = _packer()
        good = _heartbeat().pack(mav)
        bad = bytearray(_heartbeat().pack(mav))
        bad[-1] ^= 0xFF  # break the CRC
        noise = bytes(b for b in random.Random(3).randbytes(200) if b not in (0xFD, 0xFE))
        link.feed(noise + good + bytes(bad) + good)
        msgs = []
        while not link._queue.empty():
            msgs.append((await link.recv()).msg.get_type())
        assert msgs.count("HEARTBEAT") == 2
        assert link.stats.bad_data >= 1
    finally:
        await link.close()


async def test_serial_over_a_pty():
    """A serial link on a real pty reads frames written to the other end, and writes back."""
    master, slave = os.openpty()
    link = await MavlinkLink.create(f"{os.ttyname(slave)}:57600")
    try:
        os.write(master, _heartbeat().pack(_packer()))
        r = await asyncio.wait_for(link.recv(), 5)
        assert r.msg.get_type() == "HEARTBEAT"
        await link.send(_heartbeat())
        await asyncio.sleep(0.05)
        data = os.read(master, 1024)
        assert _packer().parse_buffer(data)[0].get_type() == "HEARTBEAT"
    finally:
        await link.close()
        os.close(master)
        os.close(slave)


async def test_tcp_link_and_loss():
    """tcp: frames flow from a real server; when it closes, recv raises LinkLost."""
    conns = []

    async def serve(reader, writer):
        writer.write(_heartbeat().pack(_packer()))
        await writer.drain()
        conns.append(writer)

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    link = await MavlinkLink.create(f"tcp:127.0.0.1:{port}")
    try:
        r = await asyncio.wait_for(link.recv(), 5)
        assert r.msg.get_type() == "HEARTBEAT"
        for w in conns:
            w.close()
        with pytest.raises(LinkLost):
            await asyncio.wait_for(link.recv(), 5)
    finally:
        await link.close()
        server.close()
        await server.wait_closed()


async def test_unopenable_device_is_a_config_error():
    """A serial device that does not exist: ConfigError naming link.connect."""
    with pytest.raises(ConfigError, match="link.connect"):
        await MavlinkLink.create("/dev/does-not-exist:57600")
