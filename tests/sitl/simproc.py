"""What the ArduPilot and PX4 launchers share: a simulator process that holds its instance's
lock file and writes one log (``tests/sitl/launch.py``, ``tests/sitl/px4.py``)."""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path


class LockedProcess:
    """Mixin: ``release()`` stops the process and lets the instance go; ``log_tail()`` for
    failure messages. The class using it has ``stop()``, ``_lock_fd`` and ``log_path``."""

    _lock_fd: int | None
    log_path: Path
    proc: subprocess.Popen[bytes] | None

    def _end(self, sig: int, timeout_s: float) -> int | None:
        """Signal ``sig`` (the simulator's clean stop), SIGKILL after ``timeout_s``; the exit
        code (None if it never ran)."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(sig)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=timeout_s)
        return proc.returncode

    def stop(self) -> int | None:  # pragma: no cover - overridden
        raise NotImplementedError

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
