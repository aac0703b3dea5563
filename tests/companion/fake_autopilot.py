"""A scripted ArduCopter/PX4 peer for the lifecycle tests (issue 11): real pymavlink frames over
a real TCP server or UDP socket on 127.0.0.1, in a thread, with abilities the mock does not
have: refuse the first N mode changes (a busy or lossy autopilot), drop the connection and come
back, record every SET_MESSAGE_INTERVAL per connection.

The own-ship flies north at 8 m/s from HOME whatever it is told (so a conflict stays active);
an intruder starts ``intruder_north_m`` north flying south at 8 m/s (ADS-B, from the autopilot).
Bounded: every loop ends by ``stop()`` or after ``max_s``.
"""

from __future__ import annotations

import socket
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.geo import Origin

HOME = Origin(47.397742, 8.545594, 488.0)
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
COPTER = (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR)
PX4 = (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR)
AUTO, GUIDED, LOITER = 3, 4, 5


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class FakeAutopilot:
    """``kind`` "tcp" (a server on ``port``, one client at a time) or "udp" (sends to the
    daemon's udpin ``port``). ``mode``: the custom_mode it starts in."""

    def __init__(self, kind: str, port: int, mode: int = AUTO, flavour=COPTER,
                 intruder_north_m: float = 700.0, max_s: float = 120.0) -> None:
        self.kind, self.port, self.mode, self.flavour = kind, port, mode, flavour
        self.intruder_north_m = intruder_north_m
        self.max_s = max_s
        self.refuse = 0                       # refuse this many mode changes away from GUIDED
        self.mode_requests: list[tuple[float, int, int]] = []  # (t, mode, result)
        self.intervals: list[dict[int, float]] = []  # per connection: msg id -> interval us
        self.connections = 0
        self.heartbeats_sent: list[tuple[float, int]] = []  # (t, custom_mode)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._drop = threading.Event()
        self._listening = threading.Event()
        self._t0 = time.monotonic()
        self._enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self._thread = threading.Thread(target=self._run, daemon=True)

    # -- control from the test ---------------------------------------------------------------
    def start(self) -> FakeAutopilot:
        self._thread.start()
        if self.kind == "tcp":
            assert self._listening.wait(5.0)
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.ident is not None:  # started (a dropped peer may not be again)
            self._thread.join(timeout=5.0)

    def drop(self) -> None:
        """Close the TCP connection (and the listening socket) until :meth:`start` again."""
        self._drop.set()
        self._thread.join(timeout=5.0)
        self._drop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._listening.clear()

    def t(self) -> float:
        return time.monotonic() - self._t0

    # -- the vehicle ---------------------------------------------------------------------------
    def _frames(self, t: float, last: dict[str, float]) -> list[bytes]:
        out = []
        if t - last.get("hb", -1.0) >= 0.5:
            last["hb"] = t
            out.append(self._heartbeat(t))
        if t - last.get("pos", -1.0) >= 0.1:
            last["pos"] = t
            lat, lon, alt = HOME.to_geodetic(0.0, 8.0 * t, 50.0)
            out.append(M.MAVLink_global_position_int_message(
                int(1000 + t * 1000), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                50_000, 800, 0, 0, 0).pack(self._enc))
        if t - last.get("adsb", -1.0) >= 0.2:
            last["adsb"] = t
            lat, lon, alt = HOME.to_geodetic(0.0, self.intruder_north_m - 8.0 * t, 50.0)
            out.append(M.MAVLink_adsb_vehicle_message(
                0xA1B2C3, round(lat * 1e7), round(lon * 1e7), M.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                round(alt * 1000), 18000, 800, 0, b"UAS1", 14, 0,
                M.ADSB_FLAGS_VALID_COORDS | M.ADSB_FLAGS_VALID_ALTITUDE
                | M.ADSB_FLAGS_VALID_HEADING | M.ADSB_FLAGS_VALID_VELOCITY
                | M.ADSB_FLAGS_VALID_CALLSIGN, 0).pack(self._enc))
        return out

    def _heartbeat(self, t: float) -> bytes:
        with self.lock:
            self.heartbeats_sent.append((t, self.mode))
            mode = self.mode
        return M.MAVLink_heartbeat_message(self.flavour[1], self.flavour[0], ARMED, mode,
                                           M.MAV_STATE_ACTIVE, 3).pack(self._enc)

    def _custom_mode(self, m) -> int:
        if self.flavour == PX4:
            return (int(m.param2) << 16) | (int(m.param3) << 24)
        return int(m.param2)

    def _on(self, m, t: float) -> list[bytes]:
        if m.get_type() != "COMMAND_LONG":
            return []
        if m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            with self.lock:
                self.intervals[-1][int(m.param1)] = m.param2
            result = M.MAV_RESULT_ACCEPTED
        elif m.command == M.MAV_CMD_DO_SET_MODE:
            mode = self._custom_mode(m)
            with self.lock:
                if self.refuse and mode != GUIDED:
                    self.refuse -= 1
                    result = M.MAV_RESULT_TEMPORARILY_REJECTED
                else:
                    self.mode, result = mode, M.MAV_RESULT_ACCEPTED
                self.mode_requests.append((t, mode, result))
        else:
            result = M.MAV_RESULT_UNSUPPORTED
        out = [M.MAVLink_command_ack_message(m.command, result, 0, 0, m.get_srcSystem(),
                                             m.get_srcComponent()).pack(self._enc)]
        if m.command == M.MAV_CMD_DO_SET_MODE and result == M.MAV_RESULT_ACCEPTED:
            out.append(self._heartbeat(t))  # ArduPilot announces a mode change at once
        return out

    def _run(self) -> None:
        if self.kind == "tcp":
            self._run_tcp()
        else:
            self._run_udp()

    def _serve(self, send, recv) -> None:
        """Until stop/drop/max_s or the peer goes: frames out, commands in."""
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        last: dict[str, float] = {}
        with self.lock:
            self.connections += 1
            self.intervals.append({})
        while not (self._stop.is_set() or self._drop.is_set()) and self.t() < self.max_s:
            t = self.t()
            try:
                for f in self._frames(t, last):
                    send(f)
                data = recv()
            except OSError:
                return
            if data is None:
                return  # the peer closed
            for m in parser.parse_buffer(data) or []:
                for f in self._on(m, self.t()):
                    send(f)

    def _run_tcp(self) -> None:
        srv = socket.socket()
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", self.port))
        srv.listen(1)
        srv.settimeout(0.1)
        self._listening.set()
        try:
            while not (self._stop.is_set() or self._drop.is_set()) and self.t() < self.max_s:
                try:
                    conn, _ = srv.accept()
                except TimeoutError:
                    continue
                conn.settimeout(0.05)

                def recv(conn=conn):
                    try:
                        data = conn.recv(65536)
                    except TimeoutError:
                        return b""
                    return data if data else None
                with conn:
                    self._serve(conn.sendall, recv)
        finally:
            srv.close()

    def _run_udp(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.05)
        dest = ("127.0.0.1", self.port)

        def recv():
            try:
                return sock.recv(65536)
            except TimeoutError:
                return b""
        with sock:
            self._serve(lambda f: sock.sendto(f, dest), recv)

    # -- what the test reads -------------------------------------------------------------------
    def last_heartbeat_mode(self) -> int | None:
        with self.lock:
            return self.heartbeats_sent[-1][1] if self.heartbeats_sent else None
