"""What to hand control back to, kept on disk so it survives a SIGKILL (issue 11).

A daemon killed while in control leaves the vehicle in GUIDED/OFFBOARD. Its successor (systemd
``Restart=on-failure``) would find it there and, remembering nothing, hand back to the mode it
found instead of the mission. So when the daemon takes over it writes the mode it took over
from, per autopilot system id, with the wall-clock time; the record goes when control is
handed back (or taken by the pilot). ``log.state_dir`` (systemd's ``StateDirectory``) holds
``handback.json``; a record older than ``log.state_max_age_s`` is ignored. The rule: in
docs/daemon.md, "Lifecycle rules (issue 11)".
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger("evoguard")

FILE_NAME = "handback.json"


class HandbackStore:
    """``handback.json`` in ``directory``: ``{"<sysid>": {"autopilot", "mode", "t_unix_s"}}``.
    Writes are atomic (temporary file, fsync, rename): a kill mid-write leaves the old record."""

    def __init__(self, directory: str | Path, max_age_s: float,
                 wall: Callable[[], float] = time.time) -> None:
        self.path = Path(directory) / FILE_NAME
        self.max_age_s = max_age_s
        self._wall = wall
        self._warned = False

    def __repr__(self) -> str:
        return f"<HandbackStore {self.path}>"

    def _read(self) -> dict[str, Any]:
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError) as exc:
            log.warning("hand-back record %s unreadable, ignored: %s", self.path, exc)
            return {}
        return data if isinstance(data, dict) else {}

    def _write(self, data: dict[str, Any]) -> None:
        tmp = self.path.with_suffix(".tmp")
        try:
            with tmp.open("w") as f:
                json.dump(data, f, sort_keys=True)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            if not self._warned:  # once: a read-only disk must not flood the journal
                log.warning("cannot write the hand-back record %s: %s", self.path, exc)
                self._warned = True

    def load(self, sysid: int, autopilot: str) -> tuple[int, float] | None:
        """(mode, age_s) of a fresh record for this system and autopilot kind, else None."""
        rec = self._read().get(str(sysid))
        if not isinstance(rec, dict) or rec.get("autopilot") != autopilot:
            return None
        try:
            mode, t = int(rec["mode"]), float(rec["t_unix_s"])
        except (KeyError, TypeError, ValueError):
            return None
        age = self._wall() - t
        if not 0.0 <= age <= self.max_age_s:
            log.info("hand-back record for system %d is %.0f s old (limit %.0f s): ignored",
                     sysid, age, self.max_age_s)
            return None
        return mode, age

    def save(self, sysid: int, autopilot: str, mode: int, mode_name: str) -> None:
        data = self._read()
        data[str(sysid)] = {"autopilot": autopilot, "mode": mode, "mode_name": mode_name,
                            "t_unix_s": round(self._wall(), 3)}
        self._write(data)

    def clear(self, sysid: int) -> None:
        data = self._read()
        if data.pop(str(sysid), None) is not None:
            self._write(data)
