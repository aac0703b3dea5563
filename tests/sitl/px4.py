"""PX4 SITL (v1.16, SIH quadrotor) for the test suite, and a ground station for it (issue 11).

PX4 only: ArduPilot has ``tests/sitl/launch.py``; what does not depend on the autopilot
(intruder, daemon, judging) is in ``tests/sitl/harness.py``.

Usage::

    with px4.start(tmp_path) as sitl:          # build copied there, fresh working dir, free N
        gcs = px4.connect_gcs(sitl)            # harness.Mavlink on PX4's GCS link, own port
        px4.upload_leg_north(gcs, 2000.0)      # MISSION leg north at 8 m/s (MISSION_ITEM_INT)
        px4.take_off(gcs)                      # arm, climb to ALT_M, holding
        px4.start_mission(gcs)                 # AUTO.MISSION, returns at the settled cruise
        ... evoguard run --connect sitl.onboard_url --speedup px4.measure_rate(gcs) ...
    # leaving the block stops it: SIGINT, then SIGKILL after a bound, stale locks removed

Where the build is: ``EVOGUARD_PX4_SITL_DIR`` if set, else ``../shared/px4-sitl`` beside the repo
(its README); without it the tests skip with the reason. It is read-only where CI runs, so each
test copies it into its own scratch directory (the ``bin/px4-<module>`` links recreated when the
copy lost them, as ``make-links.sh`` does) and runs PX4 in a fresh working directory beside it
(PX4 keeps its parameters there).

Ports of instance N (``etc/init.d-posix/px4-rc.mavlink``): PX4's onboard link listens on
14580 + N and sends to 14540 + N (the companion's ``udpin`` port); its GCS link listens on
18570 + N and sends to 14550 for *every* instance until a ground station talks to it, then to
that station. So the ground station here never binds 14550: it talks first, from a port of its
own, and parallel runs do not collide. N is 1..9 (above 9 PX4 sends every onboard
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

from tests.sitl import harness
from tests.sitl.simproc import LockedProcess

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


def custom_mode(main: int, sub: int = 0) -> int:
    """The HEARTBEAT custom mode of PX4 main/sub mode (``custom_mode(6)`` is OFFBOARD)."""
    return (main << 16) | (sub << 24)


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
    """No PX4 server holds instance N's lock (a POSIX record lock on /tmp/px4_lock-N while it
    runs; not flock: probed here with lockf, taken and dropped at once)."""
    path = Path("/tmp") / f"{PX4_LOCK_PREFIX}{instance}"
    if not path.exists():
        return True
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    finally:
        os.close(fd)  # closing drops our probe lock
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
class Px4(LockedProcess):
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
        code = self._end(signal.SIGINT, timeout_s)
        if self.proc is not None:
            _remove_stale_locks(self.instance)
        return code


@contextlib.contextmanager
def start(workdir: Path, *, speed_factor: float = SPEED_FACTOR,
          params: Mapping[str, float] | None = None) -> Iterator[Px4]:
    """Run PX4 SITL in a fresh ``workdir`` for the ``with`` block (skips when absent).

    ``params`` (PX4 names) go on top of :data:`TEST_PARAMS`, set at start as PX4_PARAM_*.
    Wait for it with :class:`GroundStation`.
    """
    skip_unless_available()
    workdir.mkdir(parents=True, exist_ok=True)
    build = copy_build(workdir / "build")  # 3.9 MB; the working directory is workdir/px4
    instance, lock_fd = claim_instance()
    px4 = Px4(build, workdir, instance, speed_factor, {**TEST_PARAMS, **(params or {})},
              _lock_fd=lock_fd)
    try:
        px4.boot()
        yield px4
    finally:
        px4.release()


# -- PX4 flows on the harness's MAVLink client (tests/sitl/harness.py) ----------------------------

ORIGIN = harness.Origin(*HOME)
OFFBOARD = custom_mode(MAIN_OFFBOARD)
AUTO_MISSION = custom_mode(MAIN_AUTO, SUB_MISSION)
AUTO_LOITER = custom_mode(MAIN_AUTO, SUB_LOITER)  # PX4's HOLD


def connect_gcs(px4: Px4, timeout_wall_s: float = 30.0, *, sysid: int = harness.GCS_SYSID,
                position_rate_hz: float = 25.0) -> harness.Mavlink:
    """A ground station on PX4's GCS link, from a port of its own (never 14550).

    PX4's GCS link sends to 14550 until someone talks to it, then to that sender: so a
    HEARTBEAT goes first from the port the client will listen on (``udpin``, which answers the
    last sender), then the harness's client binds that port and waits for PX4's HEARTBEAT.
    Retried until PX4 is up, bounded.
    """
    port = harness.free_udp_port()
    deadline = time.monotonic() + timeout_wall_s
    mav = mavutil.mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    beat = mav.heartbeat_encode(mavutil.mavlink.MAV_TYPE_GCS,
                                mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
    while True:
        if px4.proc is not None and px4.proc.poll() is not None:
            raise RuntimeError(f"PX4 exited {px4.proc.returncode}: {px4.log_tail()}")
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("127.0.0.1", port))
            s.sendto(beat, ("127.0.0.1", px4.gcs_port))
        link = harness.Mavlink(f"udpin:127.0.0.1:{port}", ORIGIN, sysid=sysid,
                               target_sysid=px4.sysid, position_rate_hz=position_rate_hz)
        try:
            return link.connect(timeout_s=min(2.0, max(0.5, deadline - time.monotonic())))
        except TimeoutError:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no HEARTBEAT from PX4 instance {px4.instance}: "
                                   f"{px4.log_tail()}") from None


class Beat:
    """Our ground station's HEARTBEAT at 1 Hz (wall), as QGroundControl sends it."""

    def __init__(self, gcs: harness.Mavlink) -> None:
        self.gcs = gcs
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-heartbeat", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            with contextlib.suppress(OSError, ConnectionError):
                self.gcs.send(lambda m: m.heartbeat_encode(
                    mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def measure_rate(gcs: harness.Mavlink, wall_s: float = 3.0) -> float:
    """PX4's simulated seconds per wall second: the least-squares slope of its time_boot_ms
    against our arrival time over ``wall_s``. PX4's positions arrive in bursts when the
    machine is loaded, and a two-point ratio then read 5.6 for a true 4.8 (the daemon's
    ``--speedup`` would then run its clock 17 % fast)."""
    pairs: list[tuple[float, float]] = []

    def on(msg: object) -> None:
        if msg.get_type() == "GLOBAL_POSITION_INT":  # type: ignore[attr-defined]
            pairs.append((time.monotonic(), msg.time_boot_ms / 1000.0))  # type: ignore

    gcs.listeners.append(on)
    try:
        time.sleep(wall_s)
    finally:
        gcs.listeners.remove(on)
    if len(pairs) < 10:
        raise TimeoutError(f"PX4: {len(pairs)} positions in {wall_s} s")
    n = len(pairs)
    mw = sum(w for w, _ in pairs) / n
    mb = sum(b for _, b in pairs) / n
    return (sum((w - mw) * (b - mb) for w, b in pairs)
            / sum((w - mw) ** 2 for w, _ in pairs))


def mode_of(gcs: harness.Mavlink) -> str | None:
    m = gcs.mode
    return None if m is None else mode_name(m.custom_mode)


def set_mode(gcs: harness.Mavlink, main: int, sub: int = 0, timeout_wall_s: float = 10.0) -> int:
    """MAV_CMD_DO_SET_MODE as PX4 wants it (param2 main mode, param3 sub mode), what a pilot's
    ground station sends; returns the ACK result once the HEARTBEAT shows the mode."""
    want = custom_mode(main, sub)
    result = gcs.command_acked(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                               mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)
    if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
        gcs.wait_until(lambda: (m := gcs.mode) is not None and m.custom_mode == want,
                       timeout_wall_s, f"PX4 mode {mode_name(want)}")
    return result


def take_off(gcs: harness.Mavlink, timeout_wall_s: float = 40.0) -> None:
    """Arm and MAV_CMD_NAV_TAKEOFF to ALT_M (AUTO.TAKEOFF, then AUTO.LOITER); returns when
    within 1 m of it and holding. Arming is retried: PX4 refuses until its estimator has a
    position, and disarms by itself when no take-off follows within 10 s (COM_DISARM_PRFLT)."""
    gcs.wait_until(lambda: len(gcs.fixes) > 5, timeout_wall_s, "PX4 position")
    deadline = time.monotonic() + timeout_wall_s
    while True:
        gcs.arm(timeout_wall_s=max(1.0, deadline - time.monotonic()))
        ground = gcs.last_fix()
        assert ground is not None
        home_amsl_m = ground.alt_m - ground.rel_alt_m
        gcs.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan,
                    home_amsl_m + ALT_M)
        try:
            gcs.wait_until(lambda: (f := gcs.last_fix()) is not None and f.rel_alt_m > 1.0, 5.0,
                           "climbing")
            break
        except TimeoutError:
            if time.monotonic() > deadline:
                raise
    gcs.wait_until(lambda: (f := gcs.last_fix()) is not None and f.rel_alt_m > ALT_M - 1.0
                   and mode_of(gcs) == "AUTO.LOITER", timeout_wall_s,
                   "take-off altitude, holding")  # a mode asked for during AUTO.TAKEOFF is lost


def upload_leg_north(gcs: harness.Mavlink, length_m: float,
                     speed_m_s: float = CRUISE_M_S) -> tuple[float, float]:
    """Upload a MISSION with MISSION_ITEM_INT: a waypoint over the vehicle, DO_CHANGE_SPEED,
    a waypoint ``length_m`` due north, all at ALT_M; returns (north, east) of the leg's start.

    PX4 numbers its mission items from 0 (no home placeholder, unlike ArduPilot)."""
    f = gcs.last_fix()
    assert f is not None
    wp = mavutil.mavlink.MAV_CMD_NAV_WAYPOINT
    items = [
        harness.mission_item(gcs.mav, ORIGIN, wp, f.north_m, f.east_m, ALT_M,
                             params=(0, 0, 0, math.nan)),
        harness.mission_item(gcs.mav, ORIGIN, mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0,
                             params=(1, speed_m_s, -1, 0), frame=mavutil.mavlink.MAV_FRAME_MISSION),
        harness.mission_item(gcs.mav, ORIGIN, wp, f.north_m + length_m, f.east_m, ALT_M,
                             params=(0, 0, 0, math.nan)),
    ]  # fmt: skip
    # PX4 drops a transfer whose next item is late by 5 s of *its* time (1 s wall at 5x): on a
    # loaded machine that happens ("Operation timeout"); start the transfer again, bounded.
    for attempt in range(3):
        try:
            gcs.upload_mission(items, timeout_wall_s=10.0)
            break
        except (TimeoutError, RuntimeError):
            if attempt == 2:
                raise
            time.sleep(1.0)
    return f.north_m, f.east_m


def start_mission(gcs: harness.Mavlink, speed_m_s: float = CRUISE_M_S,
                  timeout_wall_s: float = 40.0) -> None:
    """Switch to AUTO.MISSION (confirmed by HEARTBEAT); returns once it flies at cruise.

    PX4 creeps up to the mission speed: 7.4 m/s 1 s after the switch, 7.8 after 10 s, 7.9-8.0
    after 15 s (measured here). An encounter starts only once it is there (3 % of cruise), so
    what the daemon sees at take-over is the cruise, not an acceleration still going on."""
    if set_mode(gcs, MAIN_AUTO, SUB_MISSION) != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        raise RuntimeError(f"PX4 refused AUTO.MISSION: {gcs.statustexts[-3:]}")
    gcs.wait_until(lambda: (g := gcs.last_fix()) is not None
                   and g.speed_m_s > 0.97 * speed_m_s, timeout_wall_s, "the leg at cruise")


class LinkCutter:
    """A UDP forwarder between PX4's onboard link and the daemon that can drop everything.

    PX4 sends to ``px4.onboard_port`` (bound here); the daemon listens on ``daemon_port`` and
    answers to our second socket, whose datagrams go on to PX4's own port. ``cut()`` drops
    both ways: the daemon's link is lost, PX4 loses our setpoints (its failsafe acts).
    """

    def __init__(self, px4: Px4, daemon_port: int) -> None:
        self.px4_addr = ("127.0.0.1", px4.px4_onboard_port)
        self.daemon_addr = ("127.0.0.1", daemon_port)
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.up.bind(("127.0.0.1", px4.onboard_port))
        self.down = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.down.bind(("127.0.0.1", 0))
        for s in (self.up, self.down):
            s.settimeout(0.05)
        self.dropping = threading.Event()
        self.dropped = 0
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._pump, args=(a, b, addr), daemon=True)
                         for a, b, addr in ((self.up, self.down, self.daemon_addr),
                                            (self.down, self.up, self.px4_addr))]
        for t in self._threads:
            t.start()

    def _pump(self, src: socket.socket, dst: socket.socket, addr: tuple[str, int]) -> None:
        while not self._stop.is_set():
            try:
                data = src.recv(65536)
            except (TimeoutError, OSError):
                continue
            if self.dropping.is_set():
                self.dropped += 1
                continue
            with contextlib.suppress(OSError):
                dst.sendto(data, addr)

    def cut(self) -> None:
        self.dropping.set()

    def restore(self) -> None:
        self.dropping.clear()

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        self.up.close()
        self.down.close()
