"""How real autopilots follow velocity setpoints, and the mock's vehicle model fitted to them.

Issue 11: ``sitl_mock`` followed velocity setpoints exactly, so no test could see that the
daemon's "command back the measured speed" loop decays on a real autopilot. This flies
ArduCopter SITL (GUIDED) and PX4 SITL with SIH (OFFBOARD) through scripted velocity-setpoint
sequences (speed steps up and down, course changes of 30/90/180 deg at constant speed, a long
constant setpoint, and the daemon's own loop: command back the measured velocity), records their
own GLOBAL_POSITION_INT and ATTITUDE, fits ``sitl_mock.response.Response`` (two first-order
lags, a steady-state ratio and offset, an acceleration limit, a delay; the yaw rate measured) by
least squares on the velocity, prints a table (fitted, in the code, SITL's figures) and writes
the fitted parameters as JSON (``--out``).

The same client flies the mock: ``--agree`` flies the calibration test's sequence on SITL and on
the mock and prints how far apart they are (tests/sitl_mock/test_calibration.py does the same
through ``record_all`` and ``agreement``).

Usage:
    .venv/bin/python bench/sitl_response.py [--autopilot ardupilot|px4|both] [--out FILE.json]
        [--sequences steps,turns,long,feedback,test,fast] [--raw DIR] [--from-raw DIR]
        [--param NAME=VALUE ...] [--mock] [--agree]
Binaries: ``EVOGUARD_SITL_DIR`` (default ../shared/sitl) and ``EVOGUARD_PX4_SITL_DIR``
(default ../shared/px4-sitl), found and started by the suite's launchers (tests/sitl/).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"   # before mavutil: the v2 dialect, with extension fields

from pymavlink import mavutil  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))      # this tree's packages first (a PYTHONPATH is for the mock)

from sitl_mock import response as resp_mod  # noqa: E402

M = mavutil.mavlink
VELOCITY_YAW_MASK = 2503           # as the daemon sends (companion/flavours.py)
SETPOINT_PERIOD_S = 0.1            # 10 Hz in simulated time, as the daemon streams
TAKEOFF_M = 30.0


# ------------------------------------------------------------------------------- sequences

@dataclass(frozen=True, slots=True)
class Segment:
    """``duration_s`` of a constant ground-velocity setpoint (speed, course), or of the
    daemon's loop (``feedback``: each setpoint is the last measured horizontal velocity)."""

    duration_s: float
    speed_m_s: float = 0.0
    course_deg: float = 0.0
    feedback: bool = False


def _seg(d: float, v: float = 0.0, c: float = 0.0) -> Segment:
    return Segment(d, v, c)


#: Each sequence starts from a hover. Speeds 3-12 m/s (the copters' usual range).
SEQUENCES: dict[str, tuple[Segment, ...]] = {
    "steps": (_seg(3), _seg(15, 5), _seg(15, 8), _seg(12, 3), _seg(15, 10), _seg(12, 0)),
    "turns": (_seg(10, 8, 0), _seg(10, 8, 30), _seg(12, 8, 120), _seg(15, 8, 300),
              _seg(5, 0)),
    "long": (_seg(40, 8, 300), _seg(5, 0)),
    "feedback": (_seg(15, 8, 90), Segment(40, feedback=True), _seg(5, 0)),
    # Faster than the copters' cruise: where the airframe's speed limit shows (not fitted:
    # ArduCopter SITL's default quad tops out at 10.3 m/s whatever WPNAV_SPEED says).
    "fast": (_seg(3), _seg(15, 15), _seg(15, 20), Segment(20, feedback=True), _seg(12, 0)),
}
#: The short sequence the calibration test flies in both SITLs and the mock (about 60 s).
TEST_SEQUENCE: tuple[Segment, ...] = (_seg(2), _seg(12, 8, 0), _seg(10, 8, 90),
                                      _seg(8, 4, 90), Segment(25, feedback=True))


def segment_at(seq: Sequence[Segment], t_s: float) -> Segment | None:
    """The segment in force ``t_s`` after the sequence started (None after its end)."""
    start = 0.0
    for s in seq:
        if t_s < start + s.duration_s:
            return s
        start += s.duration_s
    return None


def total_s(seq: Sequence[Segment]) -> float:
    return sum(s.duration_s for s in seq)


# ------------------------------------------------------------------------------- records

@dataclass
class Record:
    """What one flight recorded: the vehicle's GLOBAL_POSITION_INT (t_s from its boot clock,
    velocities m/s NED, position m about the first sample) and every setpoint sent."""

    autopilot: str
    source: str
    sequence: str
    rows: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    #: (t_s, vn, ve, north_m, east_m)
    sent: list[tuple[float, float, float]] = field(default_factory=list)   # (t_s, vn, ve)
    yaw: list[tuple[float, float]] = field(default_factory=list)           # (t_s, yaw_rad)

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(asdict(self)))

    @classmethod
    def load(cls, path: Path) -> Record:
        d = json.loads(path.read_text())
        return cls(d["autopilot"], d["source"], d["sequence"],
                   [tuple(r) for r in d["rows"]], [tuple(s) for s in d["sent"]],
                   [tuple(y) for y in d.get("yaw", [])])


# ------------------------------------------------------------------------------- the client

class FlightError(RuntimeError):
    """The vehicle did not do what a flight needs (no heartbeat, refused arming...)."""


class Client:
    """A pymavlink ground station for one vehicle: every wait bounded in wall time."""

    def __init__(self, url: str, autopilot: str, *, wall_timeout_s: float = 60.0) -> None:
        self.autopilot = autopilot
        self.conn = mavutil.mavlink_connection(url, source_system=245, source_component=190,
                                               dialect="ardupilotmega", autoreconnect=False)
        self.timeout_s = wall_timeout_s
        self.sysid = 0
        self.custom_mode = -1
        self.armed = False
        self.gpi: Any = None

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()

    def recv(self, wait_s: float = 0.2) -> Any:
        msg = self.conn.recv_match(blocking=True, timeout=wait_s)
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        if msg.get_type() == "HEARTBEAT" and msg.type not in (M.MAV_TYPE_GCS,
                                                               M.MAV_TYPE_ADSB):
            if msg.autopilot in (M.MAV_AUTOPILOT_PX4, M.MAV_AUTOPILOT_ARDUPILOTMEGA):
                self.sysid = msg.get_srcSystem()
                self.custom_mode = msg.custom_mode
                self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            self.gpi = msg
        return msg

    def hello(self) -> None:
        """Heartbeats until the autopilot's comes back (udpin peers need us to speak first)."""
        deadline = time.monotonic() + self.timeout_s
        next_hb = 0.0
        while not self.sysid:
            if time.monotonic() > deadline:
                raise FlightError("no HEARTBEAT from the autopilot")
            if time.monotonic() > next_hb:
                self.heartbeat()
                next_hb = time.monotonic() + 0.5
            self.recv()

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, cmd: int, *p: float, wait_s: float = 3.0) -> int | None:
        """COMMAND_LONG; the ACK's result (None without one within ``wait_s`` wall)."""
        params = list(p) + [0.0] * (7 - len(p))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *params)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            msg = self.recv()
            if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == cmd:
                return int(msg.result)
        return None

    def interval(self, msg_id: int, hz: float) -> None:
        self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    def until(self, what: str, ok: Callable[[], bool], wall_s: float,
              every: Callable[[], None] | None = None, every_s: float = 1.0) -> None:
        deadline = time.monotonic() + wall_s
        last = 0.0
        while not ok():
            if time.monotonic() > deadline:
                raise FlightError(f"timed out waiting for {what}")
            if every is not None and time.monotonic() - last > every_s:
                every()
                last = time.monotonic()
            self.recv()

    def velocity(self, vn: float, ve: float, t_ms: int) -> None:
        yaw = math.atan2(ve, vn) if math.hypot(vn, ve) > 0.5 else 0.0
        mask = VELOCITY_YAW_MASK if math.hypot(vn, ve) > 0.5 else 3527   # no yaw when slow
        self.conn.mav.set_position_target_local_ned_send(
            t_ms & 0xFFFFFFFF, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask,
            0, 0, 0, vn, ve, 0.0, 0, 0, 0, yaw, 0)


# ------------------------------------------------------------------------------- take-off

def _arducopter_airborne(c: Client, wall_s: float) -> None:
    for msg_id, hz in ((M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20),
                       (M.MAVLINK_MSG_ID_ATTITUDE, 10)):
        c.interval(msg_id, hz)
    guided = 4

    def try_arm() -> None:
        c.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, guided, wait_s=1)
        if c.custom_mode == guided:
            c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, wait_s=1)

    # EKF3 needs a few seconds of GPS before arming is allowed.
    c.until("arming in GUIDED", lambda: c.armed and c.custom_mode == guided, wall_s, try_arm, 2)
    c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, TAKEOFF_M)
    c.until("take-off", lambda: c.gpi is not None and c.gpi.relative_alt > 900 * TAKEOFF_M,
            wall_s)


def _px4_airborne(c: Client, wall_s: float) -> None:
    c.until("a position", lambda: c.gpi is not None and c.gpi.lat != 0, wall_s)
    c.until("arming", lambda: c.armed, wall_s,
            lambda: c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, wait_s=1), 2)
    home_amsl = (c.gpi.alt - c.gpi.relative_alt) / 1000
    # COM_DISARM_PRFLT: it disarms if not off the ground within 10 s of arming.
    c.command(M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan,
              home_amsl + TAKEOFF_M)
    c.until("take-off", lambda: c.gpi.relative_alt > 900 * TAKEOFF_M and abs(c.gpi.vz) < 30,
            wall_s)
    # OFFBOARD needs a setpoint stream first (>= 2 Hz): 1.5 s of hover setpoints.
    offboard = 6 << 16
    t_end = c.gpi.time_boot_ms + 1500

    def stream() -> None:
        c.velocity(0, 0, c.gpi.time_boot_ms)

    c.until("a setpoint stream", lambda: c.gpi.time_boot_ms > t_end, wall_s, stream, 0.02)
    c.until("OFFBOARD", lambda: (c.custom_mode & 0xFFFF0000) == offboard, wall_s,
            lambda: (stream(), c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, wait_s=0.05)), 0.02)


def airborne(c: Client, wall_s: float = 90.0) -> None:
    """Arm, take off to TAKEOFF_M and end in the setpoint mode (GUIDED / OFFBOARD)."""
    c.hello()
    (_px4_airborne if c.autopilot == "px4" else _arducopter_airborne)(c, wall_s)


# ------------------------------------------------------------------------------- flying

def fly(c: Client, seq: Sequence[Segment], name: str, source: str,
        stream_wall_s: float = 0.05) -> Record:
    """Fly ``seq`` from where the vehicle is (airborne, in its setpoint mode), recording.

    Setpoints go out every SETPOINT_PERIOD_S of the vehicle's own clock (time_boot_ms), timed
    on its GLOBAL_POSITION_INT, so a sped-up SITL gets the daemon's simulated-time rate."""
    rec = Record(c.autopilot, source, name)
    t0_ms: int | None = None
    origin: tuple[float, float] | None = None
    last_sent = -math.inf
    end = total_s(seq)
    deadline = time.monotonic() + end * 2 + 60
    silent_since = time.monotonic()
    while True:
        if time.monotonic() > deadline:
            raise FlightError(f"{name}: the flight took too long")
        msg = c.recv(stream_wall_s)
        if msg is None:
            if time.monotonic() - silent_since > 10:
                raise FlightError(f"{name}: no position for 10 s")
            continue
        if msg.get_type() == "ATTITUDE" and t0_ms is not None:
            rec.yaw.append(((msg.time_boot_ms - t0_ms) / 1000, msg.yaw))
        if msg.get_type() != "GLOBAL_POSITION_INT":
            continue
        silent_since = time.monotonic()
        if t0_ms is None:
            t0_ms = msg.time_boot_ms
            origin = (msg.lat / 1e7, msg.lon / 1e7)
        t = (msg.time_boot_ms - t0_ms) / 1000
        vn, ve = msg.vx / 100, msg.vy / 100
        north, east = _local(origin, msg.lat / 1e7, msg.lon / 1e7)
        rec.rows.append((t, vn, ve, north, east))
        if t >= end:
            return rec
        if t - last_sent >= SETPOINT_PERIOD_S - 1e-3:
            seg = segment_at(seq, t)
            assert seg is not None
            cn, ce = (vn, ve) if seg.feedback else command_of(seg)
            c.velocity(cn, ce, msg.time_boot_ms)
            rec.sent.append((t, cn, ce))
            last_sent = t
        if msg.time_boot_ms % 1000 < 60:
            c.heartbeat()


def _local(origin: tuple[float, float] | None, lat: float, lon: float) -> tuple[float, float]:
    """North, east (m) about ``origin`` (flat earth: flights here span a few km at most)."""
    assert origin is not None
    r = 6_378_137.0
    north = math.radians(lat - origin[0]) * r
    east = math.radians(lon - origin[1]) * r * math.cos(math.radians(origin[0]))
    return north, east


# ------------------------------------------------------------------------------- launchers

def missing_reason(autopilot: str) -> str | None:
    """Why that SITL cannot fly here (the suite's launchers say), or None."""
    from tests.sitl import launch, px4

    return px4.missing_reason() if autopilot == "px4" else launch.missing_reason("copter")


@contextlib.contextmanager
def sitl(autopilot: str, params: dict[str, float] | None = None) -> Iterator[str]:
    """ArduCopter SITL (x10) or PX4 SITL with SIH (x5) through the suite's own launchers
    (tests/sitl/launch.py, tests/sitl/px4.py: free instance, scratch copy, clean stop);
    yields the pymavlink URL of the link to fly it on."""
    from tests.sitl import launch, px4

    reason = missing_reason(autopilot)
    if reason:
        raise FileNotFoundError(reason)
    with tempfile.TemporaryDirectory(prefix="evoguard-response-") as wd:
        if autopilot == "px4":
            with px4.start(Path(wd), params=params) as p:
                yield p.onboard_url
        else:
            # ArduCopter's default WPNAV_SPEED (the suite flies 8 m/s legs): the 10 m/s step.
            with launch.start("copter", Path(wd), params={"WPNAV_SPEED": 1000,
                                                          **(params or {})}) as s:
                yield s.serial_url(0)


def _stop(proc: subprocess.Popen[bytes], sig: int) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@contextlib.contextmanager
def mock(autopilot: str, speedup: float = 20.0) -> Iterator[str]:
    """The mock (``python -m sitl_mock``, on the ground, its vehicle model as it is) serving
    one ``udpin`` endpoint; yields the URL to talk to it."""
    with tempfile.TemporaryDirectory(prefix="evoguard-mock-") as wd:
        scn = Path(wd) / "calib.toml"
        scn.write_text(_MOCK_SCENARIO)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        cmd = [sys.executable, "-P", "-m", "sitl_mock", "--scenario", str(scn), "--autopilot",
               autopilot, "--start", "ground", "--speedup", str(speedup),
               "--endpoint", f"udpin:127.0.0.1:{port}"]
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        try:
            assert proc.stdout is not None
            ready, _, _ = select.select([proc.stdout], [], [], 20.0)
            said = proc.stdout.readline().strip() if ready else "nothing within 20 s"
            if not said.startswith("sitl_mock ready"):
                raise FlightError(f"the mock did not start: {said}")
            # Keep reading what it says, so a chatty mock never blocks on a full pipe.
            drain = threading.Thread(target=proc.stdout.read, daemon=True)
            drain.start()
            yield f"udpout:127.0.0.1:{port}"
        finally:
            _stop(proc, signal.SIGTERM)
            if proc.stdout is not None:
                proc.stdout.close()


_MOCK_SCENARIO = """name = "calibration"
description = "one copter hovering, a far-away silent intruder: bench/sitl_response.py flies it"
[sim]
tau_s = 0.2
[[vehicles]]
id = "A"
role = "ownship"
x_east_m = 0.0
y_north_m = 0.0
course_deg = 0.0
speed_m_s = 10.0
turn_rate_deg_s = 90.0
alt_m = 0.0
[[vehicles]]
id = "far"
role = "intruder"
transport = "none"
x_east_m = 50000.0
y_north_m = 50000.0
course_deg = 0.0
speed_m_s = 1.0
turn_rate_deg_s = 90.0
"""


def launcher(kind: str, autopilot: str, params: dict[str, float] | None = None
             ) -> contextlib.AbstractContextManager[str]:
    return mock(autopilot) if kind == "mock" else sitl(autopilot, params)


def record_all(kind: str, autopilot: str, names: Sequence[str],
               params: dict[str, float] | None = None) -> list[Record]:
    """One launch, airborne once, then every named sequence in turn."""
    out = []
    with launcher(kind, autopilot, params) as url:
        c = Client(url, autopilot)
        try:
            airborne(c)
            for name in names:
                out.append(fly(c, sequence(name), name, kind))
        finally:
            c.close()
    return out


# ------------------------------------------------------------------------------- fitting

def simulate(r: resp_mod.Response, rec: Record, dt_s: float = 0.02) -> list[tuple[float, ...]]:
    """The model flown through the sequence ``rec`` flew, from its first measured velocity,
    with setpoints at the instants they were sent; in feedback segments each setpoint is the
    model's own velocity then (closed loop, as the daemon's loop ran on the vehicle).
    Returns (t_s, vn, ve) at each recorded row's time."""
    seq = sequence(rec.sequence)
    tr = resp_mod.Tracker(r, rec.rows[0][1], rec.rows[0][2])
    times = [s[0] for s in rec.sent]
    out = []
    k = -1
    cmd = (rec.rows[0][1], rec.rows[0][2])
    t = rec.rows[0][0]
    for row in rec.rows:
        while t < row[0] - 1e-9:
            while k + 1 < len(times) and times[k + 1] <= t + 1e-9:
                k += 1
                seg = segment_at(seq, times[k])
                if seg is not None and seg.feedback:
                    cmd = (tr.vn_m_s, tr.ve_m_s)
                elif seg is not None:
                    cmd = command_of(seg)
            tr.step(cmd[0], cmd[1], dt_s)
            t += dt_s
        out.append((row[0], tr.vn_m_s, tr.ve_m_s))
    return out


def sequence(name: str) -> tuple[Segment, ...]:
    return TEST_SEQUENCE if name == "test" else SEQUENCES[name]


def command_of(seg: Segment) -> tuple[float, float]:
    """A constant segment's setpoint (north, east m/s)."""
    c = math.radians(seg.course_deg)
    return seg.speed_m_s * math.cos(c), seg.speed_m_s * math.sin(c)


#: Feedback segments weigh this much more in the fit: the decay of the daemon's loop is what
#: the model is for (issue 11), and those segments are a small share of the samples.
FEEDBACK_WEIGHT = 3.0


def velocity_errors(r: resp_mod.Response, recs: Sequence[Record],
                    weighted: bool = False) -> list[float]:
    errs = []
    for rec in recs:
        seq = sequence(rec.sequence)
        for row, sim in zip(rec.rows, simulate(r, rec), strict=True):
            seg = segment_at(seq, row[0]) if weighted else None
            w = FEEDBACK_WEIGHT if seg is not None and seg.feedback else 1.0
            errs += [w * (row[1] - sim[1]), w * (row[2] - sim[2])]
    return errs


def fit(recs: Sequence[Record], start: resp_mod.Response) -> resp_mod.Response:
    """Least squares on the velocity (north, east) over every recorded row; the delay (whole
    physics steps, so not smooth) on a grid, the rest by ``least_squares`` at each."""
    from scipy.optimize import least_squares

    names = [n for n in resp_mod.FITTED if n != "delay_s"]
    lo = [resp_mod.BOUNDS[n][0] for n in names]
    hi = [resp_mod.BOUNDS[n][1] for n in names]
    best: tuple[float, resp_mod.Response] | None = None
    for delay in DELAY_GRID_S:
        def make(x: Sequence[float], delay: float = delay) -> resp_mod.Response:
            return resp_mod.Response(**{**asdict(start), "delay_s": delay,
                                        **dict(zip(names, map(float, x), strict=True))})

        x0 = [min(max(getattr(start, n), a), b) for n, a, b in zip(names, lo, hi, strict=True)]
        res = least_squares(lambda x, make=make: velocity_errors(make(x), recs, True), x0,
                            bounds=(lo, hi), diff_step=1e-2, max_nfev=100)
        cost = rms(velocity_errors(make(res.x), recs, True))
        if best is None or cost < best[0]:
            best = (cost, make(res.x))
    assert best is not None
    return best[1]


DELAY_GRID_S = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)


def yaw_rate_deg_s(recs: Sequence[Record]) -> float:
    """The median yaw rate while yawing faster than 20 deg/s (ATTITUDE, all flights): the rate
    a large yaw change is flown at (ATTITUDE's own noise makes its maximum meaningless)."""
    fast = []
    for rec in recs:
        for (t0, y0), (t1, y1) in zip(rec.yaw, rec.yaw[1:], strict=False):
            if t1 - t0 > 1e-3:
                rate = abs(math.degrees(math.remainder(y1 - y0, 2 * math.pi))) / (t1 - t0)
                if rate > 20.0:
                    fast.append(rate)
    fast.sort()
    return fast[len(fast) // 2] if fast else math.nan


def rms(xs: Sequence[float]) -> float:
    return math.sqrt(sum(x * x for x in xs) / max(len(xs), 1))


def summary(rec: Record, rows: Sequence[tuple[float, ...]] | None = None) -> dict[str, float]:
    """Figures a person checks: steady-state speed of each constant segment (its last 3 s)
    over the command, and for feedback segments the speed at their start and end; of the
    recording, or of ``rows`` (t_s, vn, ve ...) flown by the model."""
    rows = rec.rows if rows is None else rows
    seq = sequence(rec.sequence)
    out: dict[str, float] = {}
    start = 0.0
    for i, s in enumerate(seq):
        end = start + s.duration_s
        tail = [math.hypot(r[1], r[2]) for r in rows if end - 3 <= r[0] < end]
        head = [math.hypot(r[1], r[2]) for r in rows if start <= r[0] < start + 0.5]
        if tail and s.feedback:
            out[f"{i}:feedback {s.duration_s:g} s from"] = head[0] if head else math.nan
            out[f"{i}:feedback {s.duration_s:g} s to"] = tail[-1]
        elif tail and s.speed_m_s > 0:
            out[f"{i}:ratio@{s.speed_m_s:g}"] = sum(tail) / len(tail) / s.speed_m_s
        start = end
    return out


# ------------------------------------------------------------------------------- agreement

@dataclass(frozen=True, slots=True)
class Agreement:
    """How far a flight (the mock's) is from a reference flight (SITL's) of one sequence.

    ``speed_rms_m_s``: rms of the velocity vector difference over the reference's samples;
    ``position_m``: the largest distance between the two (each about its own start) at a
    segment's end; ``course_deg``: the largest course difference at the end of a constant
    segment; ``feedback_end``: the feedback segment's final speed, reference over other."""

    speed_rms_m_s: float
    position_m: float
    course_deg: float
    feedback_end: float

    def __str__(self) -> str:
        return (f"speed rms {self.speed_rms_m_s:.3f} m/s, position {self.position_m:.1f} m, "
                f"course {self.course_deg:.1f} deg, feedback end speed ratio "
                f"{self.feedback_end:.3f}")


def _at(rows: Sequence[tuple[float, ...]], t: float) -> tuple[float, ...]:
    """``rows`` (sorted by t) linearly interpolated at ``t`` (clamped at the ends)."""
    import bisect

    i = bisect.bisect_left([r[0] for r in rows], t)
    if i <= 0:
        return rows[0]
    if i >= len(rows):
        return rows[-1]
    a, b = rows[i - 1], rows[i]
    w = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
    return tuple(x + (y - x) * w for x, y in zip(a, b, strict=True))


def agreement(ref: Record, other: Record) -> Agreement:
    """Compare two flights of the same sequence (see :class:`Agreement`)."""
    errs = []
    for r in ref.rows:
        o = _at(other.rows, r[0])
        errs.append(math.hypot(r[1] - o[1], r[2] - o[2]))
    seq = sequence(ref.sequence)
    pos = course = 0.0
    fb = math.nan
    end = 0.0
    for s in seq:
        end += s.duration_s
        t = min(end, ref.rows[-1][0]) - 0.05
        r, o = _at(ref.rows, t), _at(other.rows, t)
        pos = max(pos, math.hypot(r[3] - o[3], r[4] - o[4]))
        if s.feedback:
            fb = math.hypot(r[1], r[2]) / max(math.hypot(o[1], o[2]), 1e-6)
        elif s.speed_m_s > 1.0:
            d = math.degrees(math.atan2(r[2], r[1]) - math.atan2(o[2], o[1]))
            course = max(course, abs(math.remainder(d, 360.0)))
    return Agreement(rms(errs), pos, course, fb)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--autopilot", choices=("ardupilot", "px4", "both"), default="both")
    ap.add_argument("--sequences", default="steps,turns,long,feedback,test")
    ap.add_argument("--out", default=None, help="write the fitted parameters here (JSON)")
    ap.add_argument("--raw", default=None, help="keep the recorded flights in this directory")
    ap.add_argument("--from-raw", default=None, help="fit recorded flights instead of flying")
    ap.add_argument("--mock", action="store_true", help="fly the mock instead of SITL")
    ap.add_argument("--agree", action="store_true",
                    help="fly the calibration test's sequence in SITL and in the mock, compare")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="an autopilot parameter for the SITL run (repeatable)")
    a = ap.parse_args(argv)
    unknown = [n for n in a.sequences.split(",") if n != "test" and n not in SEQUENCES]
    if unknown:
        ap.error(f"--sequences: no sequence {', '.join(unknown)} (have: "
                 f"{', '.join([*SEQUENCES, 'test'])})")
    try:
        return _run(a)
    except (FileNotFoundError, FlightError, ValueError) as exc:   # one line, no traceback
        print(f"sitl_response: {exc}", file=sys.stderr)
        return 1


def _run(a: argparse.Namespace) -> int:
    pilots = ("ardupilot", "px4") if a.autopilot == "both" else (a.autopilot,)
    if a.agree:
        for pilot in pilots:
            ref = record_all("sitl", pilot, ["test"])[0]
            got = record_all("mock", pilot, ["test"])[0]
            if a.raw:
                Path(a.raw).mkdir(parents=True, exist_ok=True)
                ref.save(Path(a.raw) / f"{pilot}-test-sitl.json")
                got.save(Path(a.raw) / f"{pilot}-test-mock.json")
            print(f"{pilot}: mock against SITL, sequence 'test': {agreement(ref, got)}")
        return 0
    names = a.sequences.split(",")
    fitted: dict[str, Any] = {}
    for pilot in pilots:
        if a.from_raw:
            recs = [Record.load(p) for p in sorted(Path(a.from_raw).glob(f"{pilot}-*.json"))]
        else:
            t0 = time.monotonic()
            params = {k: float(v) for k, v in (p.split("=", 1) for p in a.param)}
            recs = record_all("mock" if a.mock else "sitl", pilot, names, params)
            print(f"{pilot}: flew {', '.join(names)} in {time.monotonic() - t0:.0f} s wall")
        if a.raw:
            Path(a.raw).mkdir(parents=True, exist_ok=True)
            for rec in recs:
                rec.save(Path(a.raw) / f"{pilot}-{rec.sequence}.json")
        now = resp_mod.for_autopilot(pilot)
        best = fit(recs, now)
        yaw = yaw_rate_deg_s(recs)
        if math.isfinite(yaw):
            best = resp_mod.Response(**{**asdict(best), "yaw_rate_deg_s": yaw})
        fitted[pilot] = {**asdict(best), "rms_m_s": rms(velocity_errors(best, recs)),
                         "rms_current_m_s": rms(velocity_errors(now, recs))}
        _table(pilot, recs, best, now)
    if a.out:
        Path(a.out).write_text(json.dumps(fitted, indent=2) + "\n")
    return 0


def _table(pilot: str, recs: Sequence[Record], best: resp_mod.Response,
           now: resp_mod.Response) -> None:
    print(f"\n{pilot}: fitted vehicle model (sitl_mock/response.py: the model in the code now)")
    for n in resp_mod.FITTED:
        print(f"  {n:<18} {getattr(best, n):8.3f}   (in the code: {getattr(now, n):.3f})")
    print(f"  {'sequence':<9} {'rms fit':>8} {'rms code':>8}  figure: SITL / fitted / code")
    for rec in recs:
        e_fit, e_now = rms(velocity_errors(best, [rec])), rms(velocity_errors(now, [rec]))
        got = summary(rec)
        fitted = summary(rec, simulate(best, rec))
        code = summary(rec, simulate(now, rec))
        print(f"  {rec.sequence:<9} {e_fit:8.3f} {e_now:8.3f}  " + ", ".join(
            f"{k} {got[k]:.3f}/{fitted.get(k, math.nan):.3f}/{code.get(k, math.nan):.3f}"
            for k in got))


if __name__ == "__main__":
    sys.exit(main())
