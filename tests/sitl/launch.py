"""Start and stop ArduPilot SITL (ArduCopter, ArduPlane) for the test suite (issue 11).

ArduPilot only: PX4 has its own launcher (``tests/sitl/px4.py``). Everything else a SITL test
needs (ground station, intruder, daemon, judging) is autopilot-agnostic and lives in
``tests/sitl/harness.py``.

Usage::

    from tests.sitl import launch

    launch.skip_unless_available("copter")          # pytest.skip with the reason if absent
    with launch.start("copter", tmp_path) as sitl:  # boots, waits for SERIAL0 to listen
        gcs = mavutil.mavlink_connection(sitl.serial_url(0))   # SERIAL0 starts the flight code
        ...
    # leaving the block stops it: SIGTERM, then SIGKILL after a bound

Where the binaries are: ``EVOGUARD_SITL_DIR`` if set, else ``../shared/sitl`` beside the repo
(``arducopter``, ``arduplane``, ``copter.parm``, ``plane.parm``). A user points the tests at their
own build with that variable; without it the tests skip with the reason.

Ports: instance ``-I N`` moves every port by 10 x N; SERIAL0 = 5760, SERIAL1 = 5762, SERIAL2 =
5763 (TCP, 127.0.0.1 only with the loopback patch). :func:`start` picks a free N and holds a lock
file for it, so several tests (or engineers) on one machine never share an instance.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.sitl.simproc import LockedProcess

REPO_ROOT = Path(__file__).resolve().parents[2]
SITL_DIR_ENV = "EVOGUARD_SITL_DIR"
DEFAULT_SITL_DIR = REPO_ROOT / ".." / "shared" / "sitl"

# CMAC, the field ArduPilot's own SITL flies from (autotest's default home).
HOME = (-35.363261, 149.165230, 584.0, 0.0)  # lat_deg, lon_deg, alt_amsl_m, heading_deg

# --speedup 10 ran at 10.0x here (README); the harness measures the real rate anyway and runs
# the daemon at that rate. SPEEDUP can be lowered with EVOGUARD_SITL_SPEEDUP on a loaded machine.
SPEEDUP = float(os.environ.get("EVOGUARD_SITL_SPEEDUP", "10"))

SERIAL_BASE_PORT = {0: 5760, 1: 5762, 2: 5763}
MAX_INSTANCES = 40

_VEHICLES = {
    # vehicle: (binary, --model, ArduPilot's own SITL parameter file)
    "copter": ("arducopter", "+", "copter.parm"),
    "plane": ("arduplane", "plane", "plane.parm"),
}

# What every SITL test flies with (issue 11; ../shared/sitl/README.md):
# - AVD_ENABLE 0: ArduPilot's own ADS-B avoidance stays out of evoguard's way;
# - FS_GCS_ENABLE 0: a ground station that leaves is an event we test, not a failsafe;
# - SERIAL1/2 MAVLink2: the daemon's direct TCP port and the intruder's/router's port;
# - no stream rate parameters (MAVn_*): the daemon must ask for what it needs itself;
# - LOG_BACKEND_TYPE 0: no dataflash log (110 MB per copter module run); pass
#   params={"LOG_BACKEND_TYPE": 1} to :func:`start` to keep one in the scratch directory.
TEST_DEFAULTS: dict[str, float] = {
    "AVD_ENABLE": 0,
    "FS_GCS_ENABLE": 0,
    "SERIAL1_PROTOCOL": 2,
    "SERIAL2_PROTOCOL": 2,
    "FENCE_ENABLE": 0,
    "GUID_TIMEOUT": 3,
    "LOG_BACKEND_TYPE": 0,
}
COPTER_DEFAULTS: dict[str, float] = {
    "WPNAV_SPEED": 800,  # cm/s: the AUTO leg at 8 m/s (issue 11)
    "RTL_ALT": 3000,
}
PLANE_DEFAULTS: dict[str, float] = {
    "THR_FAILSAFE": 0,
    "TKOFF_THR_MINACC": 0,
}


def sitl_dir() -> Path:
    """Directory holding the SITL binaries and their parameter files."""
    env = os.environ.get(SITL_DIR_ENV, "")
    return Path(env).resolve() if env else DEFAULT_SITL_DIR.resolve()


def missing_reason(vehicle: str) -> str | None:
    """Why SITL for ``vehicle`` ("copter" or "plane") cannot run here, or None if it can."""
    binary, _, parm = _VEHICLES[vehicle]
    root = sitl_dir()
    for name in (binary, parm):
        path = root / name
        if not path.is_file():
            return (
                f"ArduPilot SITL not found: {path} (set {SITL_DIR_ENV} to a directory with "
                f"{binary} and {parm})"
            )
    if not os.access(root / binary, os.X_OK):
        return f"ArduPilot SITL not executable: {root / binary}"
    return None


def skip_unless_available(vehicle: str) -> None:
    """pytest.skip with a clear reason when the SITL binary is absent."""
    reason = missing_reason(vehicle)
    if reason:
        pytest.skip(reason)


def ports(instance: int) -> dict[int, int]:
    """SERIALn TCP port of instance N: {0: 5760 + 10N, 1: 5762 + 10N, 2: 5763 + 10N}."""
    return {n: base + 10 * instance for n, base in SERIAL_BASE_PORT.items()}


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _claim_instance() -> tuple[int, int]:
    """A free instance number and the fd of its lock (held until the SITL stops).

    Lock files in the temp directory make the choice safe between processes; the port probe
    keeps clear of anything else already listening there.
    """
    for instance in range(1, MAX_INSTANCES):  # 0 is left to a user's own SITL
        lock_path = Path(tempfile.gettempdir()) / f"evoguard-sitl-I{instance}.lock"
        fd = os.open(lock_path, os.O_CREAT | os.O_RDWR, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        if all(_port_free(p) for p in ports(instance).values()):
            return instance, fd
        os.close(fd)
    raise RuntimeError(f"no free SITL instance in 1..{MAX_INSTANCES - 1}")


def write_defaults(path: Path, vehicle: str, extra: Mapping[str, float] | None = None) -> Path:
    """Write the test's parameter file (TEST_DEFAULTS, the vehicle's, then ``extra``)."""
    params = dict(TEST_DEFAULTS)
    params.update(COPTER_DEFAULTS if vehicle == "copter" else PLANE_DEFAULTS)
    params.update(extra or {})
    path.write_text("".join(f"{name} {value:g}\n" for name, value in params.items()))
    return path


@dataclass
class Sitl(LockedProcess):
    """One running SITL process: its instance, ports, scratch directory and log."""

    vehicle: str
    workdir: Path
    instance: int
    speedup: float
    home: tuple[float, float, float, float]
    defaults: Path
    proc: subprocess.Popen[bytes] | None = None
    _lock_fd: int | None = field(default=None, repr=False)

    @property
    def log_path(self) -> Path:
        return self.workdir / "sitl.log"

    def port(self, serial: int) -> int:
        return ports(self.instance)[serial]

    def serial_url(self, serial: int) -> str:
        """pymavlink/evoguard connect string of SERIALn, e.g. ``tcp:127.0.0.1:5772``."""
        return f"tcp:127.0.0.1:{self.port(serial)}"

    def command(self) -> list[str]:
        binary, model, parm = _VEHICLES[self.vehicle]
        root = sitl_dir()
        home = ",".join(repr(float(v)) for v in self.home)  # full precision, not %g
        return [
            str(root / binary), "--model", model, "--speedup", f"{self.speedup:g}", "-w",
            "--defaults", f"{root / parm},{self.defaults}", "-I", str(self.instance),
            "--home", home,
        ]  # fmt: skip

    def boot(self, timeout_s: float = 20.0) -> None:
        """Start the process (wiping stored parameters) and wait until SERIAL0 listens.

        The flight code starts only once something connects to SERIAL0 (the ground station).
        """
        if self.proc is not None and self.proc.poll() is None:
            raise RuntimeError("SITL already running")
        log = self.log_path.open("ab")
        try:
            self.proc = subprocess.Popen(
                self.command(), cwd=self.workdir, stdout=log, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True,
            )  # fmt: skip
        finally:
            log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"SITL exited {self.proc.returncode}: {self.log_tail()}")
            if not _port_free(self.port(0)):
                return
            time.sleep(0.05)
        self.stop()
        raise TimeoutError(f"SITL SERIAL0 not listening after {timeout_s} s: {self.log_tail()}")

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout_s``; returns the exit code (None if never run)."""
        return self._end(signal.SIGTERM, timeout_s)

    def kill(self) -> None:
        """SIGKILL at once (a crash; no goodbye on any link)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5.0)

    def restart(self, timeout_s: float = 20.0) -> None:
        """Kill and boot again on the same ports and home, parameters wiped (a reboot)."""
        self.kill()
        deadline = time.monotonic() + timeout_s
        while not all(_port_free(p) for p in ports(self.instance).values()):
            if time.monotonic() > deadline:
                raise TimeoutError("SITL ports still busy after kill")
            time.sleep(0.1)
        self.boot(timeout_s)


@contextlib.contextmanager
def start(
    vehicle: str,
    workdir: Path,
    *,
    speedup: float = SPEEDUP,
    params: Mapping[str, float] | None = None,
    home: tuple[float, float, float, float] = HOME,
    boot_timeout_s: float = 20.0,
) -> Iterator[Sitl]:
    """Run SITL for ``vehicle`` ("copter" or "plane") in ``workdir`` for the ``with`` block.

    ``params`` go into the test defaults file after :data:`TEST_DEFAULTS` (later wins). Skips
    the test (pytest.skip) when the binary is absent.
    """
    skip_unless_available(vehicle)
    workdir.mkdir(parents=True, exist_ok=True)
    defaults = write_defaults(workdir / "test.parm", vehicle, params)
    instance, lock_fd = _claim_instance()
    sitl = Sitl(vehicle, workdir, instance, speedup, home, defaults, _lock_fd=lock_fd)
    try:
        sitl.boot(boot_timeout_s)
        yield sitl
    finally:
        sitl.release()
