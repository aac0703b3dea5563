"""Faults on demand, each shown on the wire: loss, latency, duplication, reordering,
corruption, link cuts, GPS loss and reboot; and garbage input never stops the vehicle."""

from __future__ import annotations

import socket
import time

import pytest

from tests.sitl_mock.helpers import M, wait_until


def _seq_stream(msgs, sysid=1):
    return [m.get_seq() for m in msgs if m.get_srcSystem() == sysid]


def test_loss_pct_drops_about_that_share(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0?loss_pct=30",), speedup=5.0)
    c = client(rm.port())
    c.collect(1.0)
    st = rm.call(lambda: rm.mock.endpoints[0].faults.stats)
    share = st.dropped_out / (st.dropped_out + st.sent)
    assert share == pytest.approx(0.30, abs=0.06)
    gaps = c.conn.mav_loss
    assert gaps > 0                                      # pymavlink sees sequence gaps


def test_latency_delays_every_packet(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0?latency_s=0.4",))
    c = client(rm.port())
    t_sent = time.monotonic()
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, 242)
    assert ack is not None and time.monotonic() - t_sent >= 0.38


def test_duplicate_pct_repeats_sequence_numbers(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0?duplicate_pct=50",), speedup=3.0)
    c = client(rm.port())
    seqs = _seq_stream(c.collect(1.0))
    repeats = sum(1 for a, b in zip(seqs, seqs[1:], strict=False) if a == b)
    assert repeats > 0.3 * len(seqs) / 2


def test_reorder_pct_delivers_out_of_order(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0?reorder_pct=20",), speedup=3.0)
    c = client(rm.port())
    seqs = _seq_stream(c.collect(1.0))
    backwards = sum(1 for a, b in zip(seqs, seqs[1:], strict=False) if 0 < (a - b) % 256 < 128)
    assert backwards > 3


def test_corrupt_pct_gives_bad_crcs_the_client_rejects(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0?corrupt_pct=20",), speedup=3.0)
    c = client(rm.port())
    good = c.collect(1.0)
    corrupted = rm.call(lambda: rm.mock.endpoints[0].faults.stats.corrupted)
    assert corrupted > 10
    assert c.conn.mav.total_receive_errors > 0.5 * corrupted * 0.5
    assert good                                         # the rest still parse


def test_link_cut_silences_both_ways_then_recovers(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0",), faults={"link_cuts": [[1.0, 2.0]]})
    c = client(rm.port())
    assert wait_until(lambda: rm.call(lambda: rm.mock.t_s) >= 1.1, 3)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 242, timeout_s=0.5) is None   # nothing in/out
    assert wait_until(lambda: rm.call(lambda: rm.mock.t_s) >= 3.05, 3)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 242).result == M.MAV_RESULT_ACCEPTED


def test_gps_loss_reports_no_fix_and_stops_global_position(run_mock, client):
    rm = run_mock(faults={"gps_loss": [[0.5, 30.0]]}, start="ground")
    c = client(rm.port())
    assert wait_until(lambda: rm.call(lambda: rm.mock.t_s) >= 0.6, 3)
    gps = c.recv("GPS_RAW_INT", cond=lambda m: rm.mock.t_s > 0.6)
    assert gps.fix_type == M.GPS_FIX_TYPE_NO_FIX and gps.satellites_visible == 0
    c.collect(0.1)
    assert c.recv("GLOBAL_POSITION_INT", 0.5) is None
    status = c.recv("SYS_STATUS", 1.5)
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_DENIED


def test_reboot_stops_heartbeats_then_boots_anew(run_mock, client):
    rm = run_mock(faults={"reboots": [[1.0, 2.0]]}, speedup=2.0)
    c = client(rm.port())
    before = c.recv("GLOBAL_POSITION_INT")
    assert wait_until(lambda: rm.call(lambda: rm.mock.rebooting), 2)
    c.collect(0.1)
    assert c.recv("HEARTBEAT", 0.6, lambda m: m.get_srcSystem() == 1) is None
    hb = c.recv("HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1)
    assert hb is not None and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_seq() < 5                             # sequence numbers start again
    gpi = c.recv("GLOBAL_POSITION_INT")
    assert gpi.time_boot_ms < before.time_boot_ms + 500


def test_garbage_and_truncated_frames_are_counted_not_fatal(run_mock, client):
    rm = run_mock()
    c = client(rm.port())
    port = rm.port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for junk in [b"\xfd\x09garbage", b"\x00" * 300, bytes(range(256)), b"\xfe\x21" + b"x" * 40]:
            s.sendto(junk, ("127.0.0.1", port))
        good = bytearray(c.mav.command_long_encode(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0)
                         .pack(c.mav))
        good[-1] ^= 0xFF                               # bad CRC
        s.sendto(bytes(good), ("127.0.0.1", port))
    assert wait_until(lambda: rm.call(lambda: rm.mock.endpoints[0].bad_frames) >= 2, 2)
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED


def test_unexpected_messages_are_ignored(run_mock, client):
    rm = run_mock()
    c = client(rm.port())
    c.mav.mission_item_int_send(1, 1, 5, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0)   # no upload open
    c.mav.param_set_send(1, 1, b"NOPE", 1.0, M.MAV_PARAM_TYPE_REAL32)
    c.mav.set_position_target_local_ned_send(0, 1, 1, 99, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 242).result == M.MAV_RESULT_ACCEPTED
    assert rm.call(lambda: rm.mock.bad.counts.get("handler error", 0)) == 0


def test_bad_input_is_logged_at_a_rate_limit(run_mock, client, caplog):
    rm = run_mock()
    c = client(rm.port())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(50):
            frame = bytearray(c.mav.command_long_encode(1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0)
                              .pack(c.mav))
            frame[-2] ^= 0x55                       # bad CRC every time
            s.sendto(bytes(frame), ("127.0.0.1", rm.port()))
    assert wait_until(lambda: rm.call(lambda: rm.mock.bad.counts.get("bad frame", 0)) >= 45, 3)
    lines = [r for r in caplog.records if r.name == "sitl_mock" and "bad frame" in r.message]
    assert 1 <= len(lines) <= 2                     # 50 bad frames, one line per 5 s
    assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 242).result == M.MAV_RESULT_ACCEPTED


def test_jitter_spreads_the_delay_above_the_latency(run_mock, client):
    rm = run_mock(endpoints=("udpin:127.0.0.1:0?latency_s=0.1&jitter_s=0.3",))
    c = client(rm.port())
    delays = []
    for _ in range(6):
        t = time.monotonic()
        assert c.command(M.MAV_CMD_REQUEST_MESSAGE, 242, timeout_s=2.0) is not None
        delays.append(time.monotonic() - t)
    assert min(delays) >= 0.095 and max(delays) <= 0.5
    assert max(delays) - min(delays) > 0.05
