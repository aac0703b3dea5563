"""pymavlink's own mavutil sees a clean MAVLink2 stream: no bad CRCs, no sequence gaps."""

from __future__ import annotations

from collections import defaultdict

from tests.sitl_mock.helpers import M


def test_clean_stream_crc_and_sequence(run_mock, client):
    rm = run_mock("mock-five-intruders", speedup=3.0)
    c = client(rm.port())
    msgs = c.collect(2.0)
    assert len(msgs) > 300
    mav = c.conn.mav
    assert mav.total_receive_errors == 0 and mav.total_packets_received >= len(msgs)
    assert c.conn.mav_loss == 0                       # mavutil's own sequence check
    seqs = defaultdict(list)
    for m in msgs:
        seqs[(m.get_srcSystem(), m.get_srcComponent())].append(m.get_seq())
    assert set(seqs) == {(1, 1), (42, 1)}             # the vehicle and the swarm drone
    for key, s in seqs.items():
        assert all((b - a) % 256 == 1 for a, b in zip(s, s[1:], strict=False)), key
    assert all(m.get_msgbuf()[0] == 0xFD for m in msgs)   # MAVLink2 frames only


def test_mavlink2_only_even_to_a_v1_peer(run_mock, client):
    c = client(run_mock().port())
    c.mav.send(c.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
               force_mavlink1=True)
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, 242)
    assert ack.get_msgbuf()[0] == 0xFD and ack.target_system == 250


def test_tcp_server_endpoint_serves_several_clients(run_mock):
    from tests.sitl_mock.helpers import Client, mavutil

    rm = run_mock(endpoints=("tcpin:127.0.0.1:0",), start="ground")
    url = f"tcp:127.0.0.1:{rm.port()}"
    a = Client(mavutil.mavlink_connection(url, source_system=250, source_component=191,
                                          dialect="ardupilotmega"))
    b = Client(mavutil.mavlink_connection(url, source_system=251, source_component=191,
                                          dialect="ardupilotmega"))
    try:
        for c in (a, b):
            hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1)
            assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_PX4
        ack = a.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 250
        assert b.recv("HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1 and
                      m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
        assert a.conn.mav.total_receive_errors == 0
    finally:
        a.close()
        b.close()
