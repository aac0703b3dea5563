"""What the ArduPilot and PX4 launchers share: a simulator process that holds its instance's
lock file and writes one log (``tests/sitl/launch.py``, ``tests/sitl/px4.py``)."""

from __future__ import annotations

import os
from pathlib import Path


class LockedProcess:
    """Mixin: ``release()`` stops the process and lets the instance go; ``log_tail()`` for
    failure messages. The class using it has ``stop()``, ``_lock_fd`` and ``log_path``."""

    _lock_fd: int | None
    log_path: Path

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
