"""The decision log: one JSON line per tick while any track is near, flushed, size-rotated.

Lines are written through :class:`logging.handlers.RotatingFileHandler` (flushes every record,
rotates at ``max_bytes`` keeping ``backups`` files). Output is deterministic for the same inputs:
keys sorted, floats as Python prints them, the time is the decision time, not the wall clock.
"""

from __future__ import annotations

import json
import logging
import logging.handlers
import math
from pathlib import Path
from typing import Any

from companion.errors import ConfigError


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def dumps(record: dict[str, Any]) -> str:
    """One line of JSON: sorted keys, NaN/inf as null."""
    return json.dumps(_clean(record), sort_keys=True, separators=(",", ":"))


class DecisionLog:
    """Append decision records to ``path`` (rotated); ``lines`` counts what was written."""

    def __init__(self, path: str | Path, max_bytes: int, backups: int) -> None:
        self.path = Path(path)
        # Issue 14: no folder is made that the user did not make (a typo once created a tree
        # at the filesystem root); the unit's StateDirectory= and the demo's workdir exist.
        if not self.path.parent.is_dir():
            raise ConfigError("log.decisions", f"{path}: folder {self.path.parent} does not "
                              "exist (create it, or point log.decisions elsewhere)")
        self._logger = logging.getLogger(f"evoguard.decisions.{id(self)}")
        self._logger.propagate = False
        self._logger.setLevel(logging.INFO)
        self._handler = logging.handlers.RotatingFileHandler(
            self.path, maxBytes=max_bytes, backupCount=backups, encoding="utf-8")
        self._handler.setFormatter(logging.Formatter("%(message)s"))
        self._logger.addHandler(self._handler)
        self.lines = 0

    def write(self, record: dict[str, Any]) -> None:
        self._logger.info(dumps(record))
        self.lines += 1

    def close(self) -> None:
        self._handler.flush()
        self._logger.removeHandler(self._handler)
        self._handler.close()
