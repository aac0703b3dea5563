"""Recording a running daemon: a .tlog of everything its link received and sent, and the tick
schedule beside it, so a replay can reproduce the daemon's decisions exactly.

Files:

- ``FILE.tlog``: standard tlog (pymavlink, MAVProxy's ``mavlogdump.py`` read it). Received frames
  and our own sent frames are interleaved in time order, as MAVProxy records both directions.
  Our own frames are the ones from component ``link.compid`` (191, the onboard computer).
- ``FILE.tlog.ticks`` (:data:`TICKS_SUFFIX`): line 1 a JSON header (``epoch_us``, the daemon's
  config as a mapping); then one line per tick: ``T_US N``, the tick time in µs since
  ``epoch_us`` and how many received messages the core had taken before that tick.

Why the side file: the live ticks happen when the event loop wakes (tau plus jitter) and a tick
may run before a message already received is taken; a replay on a tau grid would decide at other
times from other inputs. With the recorded times and counts the replay feeds the same messages in
the same order at the same times and ticks at the same instants. Why the microsecond clock
(:class:`MicrosecondClock`): a tlog stores µs; a daemon clock rounded to µs makes every time the
core sees exactly representable in the file, so replayed times are bit-identical floats.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, TextIO

from companion.clock import Clock
from companion.config import SPEC, Config
from companion.tlog import TlogWriter

TICKS_SUFFIX = ".ticks"
TICKS_FORMAT = "evoguard-ticks/1"


class MicrosecondClock(Clock):
    """The daemon's clock rounded to whole microseconds (what a tlog timestamp can hold)."""

    def __call__(self) -> float:
        return round(super().__call__() * 1e6) / 1e6


def config_mapping(cfg: Config) -> dict[str, dict[str, Any]]:
    """The config as a plain mapping that :func:`companion.config.from_mapping` accepts."""
    return {s: dict(getattr(cfg, s)) for s in SPEC}


def ticks_path(tlog: str | Path) -> Path:
    return Path(str(tlog) + TICKS_SUFFIX)


class TickLog:
    """Writes the tick schedule (see the module docstring); flushed every line."""

    def __init__(self, path: str | Path, epoch_us: int, cfg: Config) -> None:
        self.path = Path(path)
        self.epoch_us = epoch_us
        self._f: TextIO | None = self.path.open("w", encoding="utf-8")
        head = {"format": TICKS_FORMAT, "epoch_us": epoch_us, "config": config_mapping(cfg)}
        self._f.write(json.dumps(head, sort_keys=True, default=list) + "\n")
        self._f.flush()
        self.ticks = 0

    def on_tick(self, t_s: float, messages_in: int) -> None:
        if self._f is None:
            return
        self._f.write(f"{round(t_s * 1e6)} {messages_in}\n")
        self._f.flush()
        self.ticks += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def read_ticks(path: str | Path) -> tuple[dict[str, Any], list[tuple[int, int]]]:
    """(header, [(t_us since epoch, messages_in)]) of a tick file; ValueError if malformed.
    A last line cut off mid-write (the daemon was killed) is ignored."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    if not lines:
        raise ValueError(f"{path}: empty tick file")
    try:
        head = json.loads(lines[0])
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: line 1 is not a JSON header") from exc
    if not isinstance(head, dict) or head.get("format") != TICKS_FORMAT:
        raise ValueError(f"{path}: not an evoguard tick file (format {TICKS_FORMAT})")
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        parts = line.split()
        if len(parts) != 2 or not all(p.isdigit() for p in parts):
            if i == len(lines):
                break
            raise ValueError(f"{path}: line {i}: expected 'T_US N', got {line!r}")
        rows.append((int(parts[0]), int(parts[1])))
    return head, rows


class Recorder:
    """Record a daemon: hooks its link's byte callbacks and its core's tick callback.

    Build with :meth:`attach` after ``Daemon.create`` (give the daemon a
    :class:`MicrosecondClock`), :meth:`close` after ``run`` returns."""

    def __init__(self, tlog: TlogWriter, ticks: TickLog) -> None:
        self.tlog, self.ticks = tlog, ticks

    @classmethod
    def attach(cls, path: str | Path, daemon: Any) -> Recorder:
        clock = daemon.clock
        epoch_us = round(time.time() * 1e6) - round(clock() * 1e6)
        rec = cls(TlogWriter(path, epoch_us), TickLog(ticks_path(path), epoch_us, daemon.cfg))
        link = daemon.link
        link.on_rx_bytes = rec.tlog.rx
        link.on_tx_bytes = rec.tlog.tx
        daemon.core.on_tick = rec.ticks.on_tick
        return rec

    def close(self) -> None:
        self.tlog.close()
        self.ticks.close()
