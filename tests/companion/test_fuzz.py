"""Fuzz (issue 7): >= 100,000 hostile MAVLink frames with valid CRCs, plus garbage bytes between
them, sent over real UDP at an in-process daemon (udpin on an ephemeral loopback port) while a
scripted autopilot flies a real head-on ADS-B encounter on the same link.

Pass: the daemon keeps deciding on the real intruder throughout, no exception escapes or is
logged, memory stays under a stated bound, and the reject counters account for the hostile
input by reason.
"""

import asyncio
import contextlib
import logging
import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from companion import config as config_mod
from companion.daemon import Daemon
from tests.companion.test_security import INTRUDER_ICAO, Autopilot, port_of, steered

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]

N_FRAMES = 100_000
FRAMES_PER_DATAGRAM = 25
#: RSS growth allowed from warm-up (10 % of the frames) to the end: the track table is capped
#: (traffic.max_tracks = 200), the link queue at 4096 messages, reject counters are keyed by
#: (reason, message type): nothing may grow with the number of frames or distinct ICAOs.
RSS_BOUND_MB = 40.0
NAN, INF = float("nan"), float("inf")
INT32_MAX = 2**31 - 1


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def mutate(frame: bytes, rng: random.Random) -> bytes:
    """Flip random payload bytes of a MAVLink2 frame and recompute its CRC (valid frame,
    nonsense fields)."""
    b = bytearray(frame)
    n = b[1]
    for _ in range(rng.randint(1, 6)):
        if n:
            b[10 + rng.randrange(n)] = rng.randrange(256)
    msgid = b[7] | b[8] << 8 | b[9] << 16
    crc = M.x25crc(bytes(b[1:10 + n]))
    crc.accumulate(bytes([M.mavlink_map[msgid].crc_extra]))
    b[10 + n:12 + n] = struct.pack("<H", crc.crc)
    return bytes(b)


class Hostile:
    """Builds the hostile frames. Own-ship types come from the autopilot's ids only with values
    that must be refused (NaN/inf, out of range, time backwards); anything else may be random."""

    def __init__(self, seed: int = 7) -> None:
        self.rng = random.Random(seed)
        self.enc = {(s, c): M.MAVLink(None, srcSystem=s, srcComponent=c)
                    for s, c in ((1, 1), (1, 42), (9, 1), (200, 1), (255, 190))}
        self.next_icao = 0x100000

    def pack(self, msg, ids=(1, 1)) -> bytes:
        return msg.pack(self.enc[ids])

    def adsb(self) -> bytes:
        r = self.rng
        flags = r.choice([0x1FF, r.randrange(65536), M.ADSB_FLAGS_VALID_COORDS])
        kind = r.randrange(8)
        icao, lat, lon, alt, hdg, hv, vv, tslc = (
            r.randrange(1, 0xFFFFFF), int(47.4e7), int(8.0e7), 550_000, 9000, 1000, 0, 0)
        if kind == 0:
            icao = r.choice([0, 0x1000000, 0xFFFFFFFF])  # ICAO 0 and > 24 bits
        elif kind == 1:
            lat, lon = r.choice([(INT32_MAX, 0), (int(91e7), 0), (0, int(181e7)), (-INT32_MAX, 0)])
        elif kind == 2:
            hv, vv = r.choice([(65535, 0), (50_000, 0), (1000, 32767), (1000, -32768)])
        elif kind == 3:
            hdg, alt, tslc = r.choice([(36000, alt, 0), (65535, alt, 0), (hdg, INT32_MAX, 0),
                                       (hdg, -INT32_MAX, 0), (hdg, alt, 255)])
        elif kind == 4:  # 10,000 distinct, well-formed ICAOs 50 km away: the table must cap
            icao = self.next_icao = 0x100000 + (self.next_icao - 0x100000 + 1) % 10_000
            lat, flags = int(47.45e7), 0x1FF & ~M.ADSB_FLAGS_SIMULATED
        msg = M.MAVLink_adsb_vehicle_message(icao, lat, lon, r.randrange(2), alt, hdg, hv, vv,
                                             b"FUZZ%04d" % r.randrange(10_000),
                                             r.randrange(20), tslc, flags,
                                             r.randrange(65536))
        return self.pack(msg)

    def own_bad(self, t_ms: int) -> bytes:
        r = self.rng
        k = r.randrange(5)
        if k == 0:
            a, b = r.choice([NAN, INF, -INF, 1e30]), r.choice([NAN, INF, 0.0])
            msg = M.MAVLink_attitude_message(t_ms, a, b, a, b, a, b)
        elif k == 1:
            msg = M.MAVLink_vfr_hud_message(r.choice([NAN, INF]), NAN, 0, 0, INF, -INF)
        elif k == 2:
            msg = M.MAVLink_scaled_pressure_message(t_ms, NAN, INF, 0)
        elif k == 3:  # own position out of range / sentinels
            lat, lon = r.choice([(INT32_MAX, 0), (int(95e7), int(8e7)), (int(47e7), int(200e7))])
            msg = M.MAVLink_global_position_int_message(t_ms, lat, lon, 550_000, 50_000,
                                                        32767, -32768, 0, 65535)
        else:  # time going backwards (by 0.5..2 s) with a sane position
            msg = M.MAVLink_global_position_int_message(max(0, t_ms - r.randint(500, 2000)),
                                                        int(47.2e7), int(8e7), 550_000,
                                                        50_000, 0, 0, 0, 0)
        return self.pack(msg)

    def random_frame(self) -> bytes:
        """A random well-formed message from a non-autopilot id, payload then mutated."""
        r = self.rng
        ids = r.choice([(1, 42), (9, 1), (200, 1), (255, 190)])
        tmpl = r.choice([
            M.MAVLink_heartbeat_message(r.randrange(40), r.randrange(20), 0, 0, 0, 3),
            M.MAVLink_global_position_int_message(0, int(47e7), int(8e7), 0, 0, 0, 0, 0, 0),
            M.MAVLink_adsb_vehicle_message(1, 0, 0, 0, 0, 0, 0, 0, b"X", 0, 0, 0, 0),
            M.MAVLink_command_long_message(1, 191, 400, 0, NAN, INF, 0, 0, 0, 0, 0),
            M.MAVLink_statustext_message(6, b"fuzz"),
            M.MAVLink_collision_message(0, 1, 0, 0, NAN, INF, -INF),
            M.MAVLink_attitude_message(0, NAN, 0, 0, 0, 0, 0),
            M.MAVLink_param_set_message(1, 191, b"X", NAN, 9),
            M.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        ])
        return mutate(self.pack(tmpl, ids), r)

    def frame(self, t_ms: int) -> bytes:
        k = self.rng.random()
        return (self.adsb() if k < 0.5 else self.own_bad(t_ms) if k < 0.7
                else self.random_frame())

    def garbage(self) -> bytes:
        r = self.rng
        return bytes(r.randrange(256) for _ in range(r.randrange(0, 12))) + (
            b"\xfd" if r.random() < 0.2 else b"")  # sometimes a false start marker


async def test_fuzz_100k_frames_while_deciding_on_the_real_intruder(caplog):
    caplog.set_level(logging.WARNING)
    cfg = config_mod.from_mapping({"link": {"connect": "udpin:127.0.0.1:0", "target_sysid": 1},
                                   "traffic": {"max_tracks": 200}}, "(fuzz)")
    d = await Daemon.create(cfg)
    ap = Autopilot(port_of(d))
    fuzz = Hostile()
    sent = {"frames": 0, "datagrams": 0}
    seen_real: list[int] = []
    rss: dict[str, float] = {}

    async def flood(duration_s: float) -> None:
        await asyncio.sleep(1.0)  # the encounter is set up and the autopilot adopted
        while sent["frames"] < N_FRAMES:
            chunk = bytearray()
            for _ in range(FRAMES_PER_DATAGRAM):
                if fuzz.rng.random() < 0.2:
                    chunk += fuzz.garbage()
                chunk += fuzz.frame(int(ap.t_s * 1000))
            ap.sock.sendto(bytes(chunk), ap.addr)  # from the autopilot's own address
            sent["bytes"] = sent.get("bytes", 0) + len(chunk)
            sent["frames"] += FRAMES_PER_DATAGRAM
            sent["datagrams"] += 1
            if sent["frames"] == N_FRAMES // 10:
                rss["warm"] = rss_mb()
            # Back-pressure: the daemon parses in pure Python (pymavlink); keep at most ~100 kB
            # in flight so the loopback socket buffer does not overflow (bounded wait).
            for _ in range(100):
                if sent["bytes"] - d.link.stats.rx_bytes < 100_000:
                    break
                await asyncio.sleep(0.005)
            await asyncio.sleep(0)
            if sent["datagrams"] % 200 == 0:
                t = d.last_tick
                seen_real.append(int(t is not None and any(
                    x.id == f"{INTRUDER_ICAO:06X}" for x in t.near)))
        rss["end"] = rss_mb()

    run = asyncio.ensure_future(d.run(install_signals=False))
    try:
        # The encounter: 600 m head-on at 20 m/s closing. The flood runs through it.
        await _until(ap, flood)
    finally:
        d.stop()
        await run
        ap.close()

    assert sent["frames"] >= N_FRAMES
    st = d.link.stats
    decoded = st.rx_messages
    # the bytes arrived (little loopback loss). Not every frame decodes: garbage holding a start
    # marker and an unknown message id is taken by pymavlink as an UNKNOWN_n message of up to
    # 280 bytes (no CRC extra to check it against), swallowing the frames behind it.
    assert st.rx_bytes > 0.95 * sent["bytes"], (st.rx_bytes, sent)
    assert decoded > 0.6 * N_FRAMES, (decoded, st.bad_data, st.queue_dropped)
    # it kept deciding on the real intruder while flooded
    assert sum(seen_real) >= 0.9 * len(seen_real) and len(seen_real) >= 15, seen_real
    assert steered(d), d
    assert len(d.tracks) <= 200
    # no exception escaped the reader or was logged by it
    assert not [r for r in caplog.records if r.exc_info], [r.getMessage() for r in
                                                            caplog.records if r.exc_info][:3]
    rej = d.tracks.rejects.counter
    for reason in ("icao_invalid", "speed_absurd", "heading_invalid"):
        assert rej[reason] > 100, (reason, rej.by_reason())
    assert len(d.tracks) == 200  # 10,000 far ICAOs: the table is full and stays capped
    assert d.filter.rejects["command_ignored"] > 100
    growth = rss["end"] - rss["warm"]
    print(f"\nfuzz: {sent['frames']} frames in {sent['datagrams']} datagrams; decoded {decoded}, "
          f"bad_data {st.bad_data}, queue_dropped {st.queue_dropped}; track rejects "
          f"{rej.by_reason()}; filter {d.filter.rejects.by_reason()}; evicted "
          f"{d.tracks.evicted}; RSS {rss['warm']:.1f} -> {rss['end']:.1f} MB")
    assert growth < RSS_BOUND_MB, rss
    assert math.isfinite(growth)


async def _until(ap: Autopilot, flood) -> None:
    """Run the autopilot until the flood is done (or 50 s, a hard stop)."""
    fl = asyncio.ensure_future(flood(0.0))
    fly = asyncio.ensure_future(ap.run(50.0))
    try:
        await asyncio.wait_for(fl, timeout=50.0)
    finally:
        fly.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await fly
