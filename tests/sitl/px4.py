"""PX4 SITL (v1.16, SIH quadrotor) for the test suite, and a ground station for it (issue 11).

PX4 only: ArduPilot has ``tests/sitl/launch.py``; what does not depend on the autopilot
(intruder, daemon, judging) is in ``tests/sitl/harness.py``.

Usage::

    with px4.start(tmp_path) as sitl:        # copies the build, fresh working dir, free instance
        gcs = px4.GroundStation(sitl)        # its own UDP port, talking to PX4's GCS port
        gcs.takeoff_into_mission(leg)        # arm, climb, MISSION leg north at 8 m/s
        ... evoguard run --connect sitl.onboard_url --speedup gcs.measured_rate() ...
    # leaving the block stops it: SIGINT, then SIGKILL after a bound, stale locks removed

Where the build is: ``EVOGUARD_PX4_SITL_DIR`` if set, else ``../shared/px4-sitl`` beside the repo
(its README). It is read-only where CI runs, so each test session copies it to a scratch
directory and recreates the module links; each test gets a fresh working directory (PX4 keeps
its parameters there).

Ports of instance N (``etc/init.d-posix/px4-rc.mavlink``): PX4's onboard link listens on
14580 + N and sends to 14540 + N (the companion's ``udpin`` port); its GCS link listens on
18570 + N and sends to 14550 for *every* instance until a ground station talks to it, then to
that station. So the ground station here never binds 14550: it talks first, from a port of its
own (``udpout``), and parallel runs do not collide. N is 1..9 (above 9 PX4 sends every onboard
link to 14549), chosen with a lock file and a probe of all its ports.
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink import mavutil

REPO_ROOT = Path(__file__).resolve().parents[2]
PX4_DIR_ENV = "EVOGUARD_PX4_SITL_DIR"
DEFAULT_PX4_DIR = REPO_ROOT / ".." / "shared" / "px4-sitl"

# README: factor 5 ran at 4.6-4.7x real time; the tests measure the rate (time_boot_ms against
# the wall clock) and give the daemon that, not 5.
SPEED_FACTOR = float(os.environ.get("EVOGUARD_PX4_SPEED_FACTOR", "5"))
HOME = (47.397743, 8.545594)  # PX4's default SITL home (Zurich), lat/lon deg
CRUISE_M_S = 8.0  # the MISSION leg's speed (issue 11)
ALT_M = 10.0  # take-off and mission altitude above home

# What every PX4 SITL test flies with (README):
# - COM_OBL_RC_ACT 5: when our setpoints stop, hold (the default lands and disarms);
# - SDLOG_MODE -1: no flight logs in the working directory;
# - MPC_XY_CRUISE 8: the mission's cruise speed (the mission also carries a speed item).
TEST_PARAMS: dict[str, float] = {
    "COM_OBL_RC_ACT": 5,
    "SDLOG_MODE": -1,
    "MPC_XY_CRUISE": CRUISE_M_S,
}

INSTANCES = range(1, 10)  # 0 is left to a user's own PX4; above 9 the onboard ports collide
PX4_LOCK_PREFIX = "px4_lock-"  # PX4's own lock and socket, in /tmp (hard-coded in PX4)
PX4_SOCK_PREFIX = "px4-sock-"

# PX4 custom modes (HEARTBEAT.custom_mode: main mode in byte 2, sub mode in byte 3).
MAIN_AUTO, MAIN_OFFBOARD, MAIN_POSCTL = 4, 6, 3
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION = 2, 3, 4
MODE_NAMES = {
    (1, 0): "MANUAL", (2, 0): "ALTCTL", (3, 0): "POSCTL", (4, 1): "AUTO.READY",
    (4, 2): "AUTO.TAKEOFF", (4, 3): "AUTO.LOITER", (4, 4): "AUTO.MISSION", (4, 5): "AUTO.RTL",
    (4, 6): "AUTO.LAND", (6, 0): "OFFBOARD", (7, 0): "STABILIZED",
}  # fmt: skip


def mode_name(custom_mode: int) -> str:
    """PX4's name for a HEARTBEAT custom mode (``AUTO.MISSION``, ``OFFBOARD``, ...)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main != MAIN_AUTO:
        sub = 0
    return MODE_NAMES.get((main, sub), f"0x{custom_mode:08x}")


def px4_dir() -> Path:
    env = os.environ.get(PX4_DIR_ENV, "")
    return Path(env).resolve() if env else DEFAULT_PX4_DIR.resolve()


def missing_reason() -> str | None:
    """Why PX4 SITL cannot run here, or None if it can."""
    root = px4_dir()
    for name in ("bin/px4", "run-sih.sh", "LINKS", "etc/init.d-posix/rcS"):
        if not (root / name).is_file():
            return (f"PX4 SITL not found: {root / name} (set {PX4_DIR_ENV} to a PX4 SITL build "
                    "laid out as ../shared/px4-sitl: bin/px4, etc/, run-sih.sh, LINKS)")
    return None


def skip_unless_available() -> None:
    reason = missing_reason()
    if reason:
        pytest.skip(reason)


def copy_build(dst: Path) -> Path:
    """Copy the build to ``dst`` (writable) with the ``bin/px4-<module>`` links recreated.

    The shared copy may have lost its links (each is then a 3-byte file saying ``px4``), which
    the start-up script cannot run: those are replaced by symlinks, as make-links.sh would.
    """
    shutil.copytree(px4_dir(), dst, symlinks=True)
    for path in [dst, *dst.rglob("*")]:
        if not path.is_symlink():
            path.chmod(path.stat().st_mode | 0o200)
    bindir = dst / "bin"
    for name in (dst / "LINKS").read_text().split():
        link = bindir / name
        if link.is_symlink():
            continue
        link.unlink(missing_ok=True)
        link.symlink_to("px4")
    return dst


def ports(instance: int) -> dict[str, int]:
    """Every UDP port PX4 instance N binds or sends to (px4-rc.mavlink)."""
    n = instance
    return {"onboard_remote": 14540 + n, "onboard": 14580 + n, "gcs": 18570 + n,
            "payload": 14280 + n, "payload_remote": 14030 + n, "gimbal": 13030 + n,
            "gimbal_remote": 13280 + n, "sih": 19450 + n, "sih_remote": 19410 + n}


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _px4_lock_free(instance: int) -> bool:
    """No PX4 server holds instance N's lock (PX4 flocks /tmp/px4_lock-N while it runs)."""
    path = Path("/tmp") / f"{PX4_LOCK_PREFIX}{instance}"
    if not path.exists():
        return True
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)  # closing drops our probe lock at once
    return True


def _remove_stale_locks(instance: int) -> None:
    """After a SIGKILL PX4 leaves its lock and socket behind; drop them when nobody holds them."""
    if _px4_lock_free(instance):
        for prefix in (PX4_LOCK_PREFIX, PX4_SOCK_PREFIX):
            with contextlib.suppress(OSError):
                (Path("/tmp") / f"{prefix}{instance}").unlink()


def claim_instance() -> tuple[int, int]:
    """A free instance number and the fd of our lock on it (held until the test ends)."""
    for instance in INSTANCES:
        lock_path = Path(tempfile.gettempdir()) / f"evoguard-px4-I{instance}.lock"
        fd = os.open(lock_path, os.O_CREAT | os.O_RDWR, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if _px4_lock_free(instance) and all(_udp_free(p) for p in ports(instance).values()):
            return instance, fd
        os.close(fd)
    raise RuntimeError(f"no free PX4 instance in {INSTANCES.start}..{INSTANCES.stop - 1}")


@dataclass
class Px4:
    """One PX4 SITL process: its build copy, working directory, instance and log."""

    build: Path
    workdir: Path
    instance: int
    speed_factor: float
    params: dict[str, float]
    proc: subprocess.Popen[bytes] | None = None
    _lock_fd: int | None = field(default=None, repr=False)

    @property
    def sysid(self) -> int:
        return self.instance + 1

    @property
    def onboard_port(self) -> int:
        """Where PX4's onboard link sends: the companion listens here (``udpin``)."""
        return ports(self.instance)["onboard_remote"]

    @property
    def onboard_url(self) -> str:
        return f"udpin:127.0.0.1:{self.onboard_port}"

    @property
    def px4_onboard_port(self) -> int:
        """PX4's own onboard socket (where a forwarder sends what the companion says)."""
        return ports(self.instance)["onboard"]

    @property
    def gcs_port(self) -> int:
        return ports(self.instance)["gcs"]

    @property
    def log_path(self) -> Path:
        return self.workdir / "px4.log"

    def boot(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            raise RuntimeError("PX4 already running")
        _remove_stale_locks(self.instance)
        env = dict(os.environ, PX4_SIM_SPEED_FACTOR=f"{self.speed_factor:g}")
        env.update({f"PX4_PARAM_{k}": f"{v:g}" for k, v in self.params.items()})
        self.workdir.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("ab") as log:
            self.proc = subprocess.Popen(
                [str(self.build / "run-sih.sh"), str(self.workdir / "px4"), str(self.instance)],
                cwd=self.workdir, env=env, stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True,
            )  # fmt: skip

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT (PX4's clean stop), then SIGKILL after ``timeout_s``; stale locks removed."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=timeout_s)
        _remove_stale_locks(self.instance)
        return proc.returncode

    def release(self) -> None:
        self.stop()
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def log_tail(self, n_chars: int = 2000) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-n_chars:]
        except OSError:
            return ""


_build_lock = threading.Lock()
_build_cache: dict[str, Path] = {}


def _session_build() -> Path:
    """One writable copy of the build per test process (3.9 MB), made on first use."""
    with _build_lock:
        key = str(px4_dir())
        if key not in _build_cache or not (_build_cache[key] / "bin" / "px4").exists():
            dst = Path(tempfile.mkdtemp(prefix="evoguard-px4-build-")) / "px4"
            _build_cache[key] = copy_build(dst)
        return _build_cache[key]


@contextlib.contextmanager
def start(workdir: Path, *, speed_factor: float = SPEED_FACTOR,
          params: Mapping[str, float] | None = None) -> Iterator[Px4]:
    """Run PX4 SITL in a fresh ``workdir`` for the ``with`` block (skips when absent).

    ``params`` (PX4 names) go on top of :data:`TEST_PARAMS`, set at start as PX4_PARAM_*.
    Wait for it with :class:`GroundStation`.
    """
    skip_unless_available()
    build = copy_build(workdir / "build") if os.environ.get("EVOGUARD_PX4_COPY_PER_TEST") \
        else _session_build()
    instance, lock_fd = claim_instance()
    px4 = Px4(build, workdir, instance, speed_factor, {**TEST_PARAMS, **(params or {})},
              _lock_fd=lock_fd)
    try:
        px4.boot()
        yield px4
    finally:
        px4.release()


@dataclass
class Fix:
    """One GLOBAL_POSITION_INT from PX4 (its own truth), in SI units, local to home."""

    t_boot_s: float
    wall_s: float
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    alt_amsl_m: float
    north_m: float
    east_m: float
    vn_m_s: float
    ve_m_s: float

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self.vn_m_s, self.ve_m_s)

    @property
    def course_deg(self) -> float:
        return math.degrees(math.atan2(self.ve_m_s, self.vn_m_s)) % 360.0


def local_ne(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    """North, east (m) of a point from PX4's home (flat earth: the tests fly a few km)."""
    r = 6_371_000.0
    north = math.radians(lat_deg - HOME[0]) * r
    east = math.radians(lon_deg - HOME[1]) * r * math.cos(math.radians(HOME[0]))
    return north, east


def latlon_of(north_m: float, east_m: float) -> tuple[float, float]:
    r = 6_371_000.0
    return (HOME[0] + math.degrees(north_m / r),
            HOME[1] + math.degrees(east_m / (r * math.cos(math.radians(HOME[0])))))


@dataclass
class ModeChange:
    t_boot_s: float  # the last position's boot time when the HEARTBEAT arrived
    wall_s: float
    mode: str
    armed: bool


class GroundStation:
    """A ground station on PX4's GCS link: records its positions and modes, sends commands.

    A reader thread keeps everything PX4 sends (positions at 50 Hz of simulated time, modes
    from each HEARTBEAT) and beats our HEARTBEAT at 1 Hz; sends are serialised with a lock so
    pymavlink's sequence numbers stay whole.
    """

    def __init__(self, px4: Px4, sysid: int = 255, compid: int = 190) -> None:
        self.px4 = px4
        self.target = px4.sysid
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{px4.gcs_port}", source_system=sysid, source_component=compid,
            dialect="common")  # fmt: skip
        self._send_lock = threading.Lock()
        self._cv = threading.Condition()
        self.fixes: list[Fix] = []
        self.modes: list[ModeChange] = []
        self.acks: list[tuple[float, int, int]] = []  # (wall, command, result)
        self.mission_msgs: list[object] = []
        self.statustexts: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="px4-gcs", daemon=True)
        self._thread.start()

    # -- wire --------------------------------------------------------------------------------
    def send(self, fn_name: str, *args: object) -> None:
        with self._send_lock:
            getattr(self.conn.mav, fn_name)(*args)

    def _read(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self.send("heartbeat_send", mavutil.mavlink.MAV_TYPE_GCS,
                          mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = now + 1.0
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.1)
            except OSError:
                msg = None  # ICMP refusal before PX4 listens
            if msg is None or msg.get_srcSystem() != self.target:
                continue
            self._on(msg, time.monotonic())

    def _on(self, msg: object, wall: float) -> None:
        kind = msg.get_type()  # type: ignore[attr-defined]
        with self._cv:
            if kind == "GLOBAL_POSITION_INT":
                m = msg
                lat, lon = m.lat / 1e7, m.lon / 1e7  # type: ignore[attr-defined]
                north, east = local_ne(lat, lon)
                self.fixes.append(Fix(m.time_boot_ms / 1000.0, wall, lat, lon,  # type: ignore
                                      m.relative_alt / 1000.0, m.alt / 1000.0,  # type: ignore
                                      north, east,
                                      m.vx / 100.0, m.vy / 100.0))  # type: ignore
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:  # type: ignore
                mode = mode_name(msg.custom_mode)  # type: ignore[attr-defined]
                armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)  # type: ignore
                if not self.modes or (self.modes[-1].mode, self.modes[-1].armed) != (mode, armed):
                    self.modes.append(ModeChange(self.t_boot_s(), wall, mode, armed))
            elif kind == "COMMAND_ACK":
                self.acks.append((wall, msg.command, msg.result))  # type: ignore[attr-defined]
            elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"):
                self.mission_msgs.append(msg)
            elif kind == "STATUSTEXT":
                self.statustexts.append(msg.text)  # type: ignore[attr-defined]
            else:
                return
            self._cv.notify_all()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()

    # -- state -------------------------------------------------------------------------------
    def t_boot_s(self) -> float:
        """PX4's simulated time now (its last position's time_boot_ms), 0 before any."""
        return self.fixes[-1].t_boot_s if self.fixes else 0.0

    def last_fix(self) -> Fix | None:
        return self.fixes[-1] if self.fixes else None

    def mode(self) -> str | None:
        return self.modes[-1].mode if self.modes else None

    def armed(self) -> bool:
        return bool(self.modes and self.modes[-1].armed)

    def wait_for(self, pred, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
        """Wait (wall clock, bounded) until ``pred()`` holds; TimeoutError names ``what``."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"PX4: {what} not within {timeout_s} s "
                                       f"(mode {self.mode()}, log: {self.px4.log_tail(600)})")
                self._cv.wait(min(left, 0.2))

    def sleep_sim(self, sim_s: float, timeout_s: float | None = None) -> None:
        """Wait until PX4's clock has advanced ``sim_s`` (bounded by a wall timeout)."""
        t_end = self.t_boot_s() + sim_s
        bound = timeout_s if timeout_s is not None else 5.0 + 2.0 * sim_s
        self.wait_for(lambda: self.t_boot_s() >= t_end, bound, f"{sim_s} s of sim time")

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        """HEARTBEAT and a position heard, and EKF2 settled enough to report a home position."""
        self.wait_for(lambda: self.modes and len(self.fixes) > 10, timeout_s, "first position")

    def measured_rate(self, wall_s: float = 2.0) -> float:
        """PX4's simulated seconds per wall second, from its time_boot_ms (issue 11)."""
        self.wait_for(lambda: bool(self.fixes), 10.0, "a position")
        a = self.fixes[-1]
        time.sleep(wall_s)
        b = self.fixes[-1]
        return (b.t_boot_s - a.t_boot_s) / (b.wall_s - a.wall_s)

    # -- commands ----------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout_s: float = 3.0, tries: int = 3) -> int:
        """COMMAND_LONG until its ACK (result returned); bounded retries."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for attempt in range(tries):
            t0 = time.monotonic()
            self.send("command_long_send", self.target, 1, cmd, attempt, *p)
            try:
                self.wait_for(lambda: any(w >= t0 and c == cmd for w, c, _ in self.acks),
                              timeout_s, f"ACK of command {cmd}")
            except TimeoutError:
                continue
            return next(r for w, c, r in reversed(self.acks) if c == cmd and w >= t0)
        raise TimeoutError(f"PX4: no ACK of command {cmd} after {tries} tries")

    def set_mode(self, main: int, sub: int = 0) -> int:
        """MAV_CMD_DO_SET_MODE with PX4's custom main/sub mode (what a pilot's GCS sends)."""
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def upload_mission(self, items: list[tuple[int, int, list[float]]],
                       timeout_s: float = 10.0) -> None:
        """Upload (frame, command, [p1..p4, lat, lon, alt]) items with MISSION_ITEM_INT."""
        t0 = len(self.mission_msgs)
        self.send("mission_count_send", self.target, 1, len(items), 0)
        deadline = time.monotonic() + timeout_s
        seen = t0
        while time.monotonic() < deadline:
            self.wait_for(lambda: len(self.mission_msgs) > seen, deadline - time.monotonic(),
                          "mission request")
            msg = self.mission_msgs[seen]
            seen += 1
            if msg.get_type() == "MISSION_ACK":  # type: ignore[attr-defined]
                if msg.type != 0:  # type: ignore[attr-defined]
                    raise RuntimeError(f"PX4 refused the mission: MISSION_ACK type {msg.type}")  # type: ignore
                return
            seq = msg.seq  # type: ignore[attr-defined]
            frame, cmd, p = items[seq]
            lat, lon, alt = p[4], p[5], p[6]
            self.send("mission_item_int_send", self.target, 1, seq, frame, cmd, 0, 1,
                      p[0], p[1], p[2], p[3], int(round(lat * 1e7)), int(round(lon * 1e7)),
                      alt, 0)
        raise TimeoutError("PX4: mission upload not acknowledged")

    def leg_north(self, length_m: float, speed_m_s: float = CRUISE_M_S) -> list:  # type: ignore[type-arg]
        """A MISSION leg: speed item, then waypoints due north of the vehicle at ALT_M."""
        f = self.last_fix()
        assert f is not None
        rel = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        wp = mavutil.mavlink.MAV_CMD_NAV_WAYPOINT
        items = [(rel, wp, [0, 0, 0, math.nan, *latlon_of(f.north_m, f.east_m), ALT_M]),
                 (mavutil.mavlink.MAV_FRAME_MISSION, mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED,
                  [1, speed_m_s, -1, 0, 0, 0, 0]),
                 (rel, wp, [0, 0, 0, math.nan, *latlon_of(f.north_m + length_m, f.east_m),
                            ALT_M])]
        return items

    def takeoff_into_mission(self, leg_m: float, timeout_s: float = 40.0) -> None:
        """Arm, take off to ALT_M, upload a leg north at CRUISE_M_S and switch to MISSION;
        returns once the vehicle flies the leg at cruise (speed within 10 %)."""
        self.wait_ready()
        self.wait_for(lambda: self.fixes[-1].t_boot_s > 8.0, timeout_s, "EKF settled")
        self.upload_mission(self.leg_north(leg_m))
        for _ in range(5):  # arming is refused until the estimator is happy
            if self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0:
                break
            self.sleep_sim(1.0)
        else:
            raise RuntimeError(f"PX4 refused to arm: {self.statustexts[-3:]}")
        ground = self.fixes[-1]
        self.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan,
                     math.nan, ground.alt_amsl_m - ground.alt_rel_m + ALT_M)
        self.wait_for(lambda: self.fixes[-1].alt_rel_m > ALT_M - 1.0, timeout_s, "take-off")
        if self.set_mode(MAIN_AUTO, SUB_MISSION) != 0:
            raise RuntimeError("PX4 refused MISSION")
        self.wait_for(lambda: self.mode() == "AUTO.MISSION"
                      and self.fixes[-1].speed_m_s > 0.9 * CRUISE_M_S, timeout_s,
                      "mission leg at cruise")
