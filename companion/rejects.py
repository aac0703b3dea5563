"""Counting rejected input by reason, and logging it without flooding the log.

A hostile or broken peer can send thousands of bad messages a second. Every one is *counted*
(:class:`RejectCounter`, exact, never throttled); only the *log lines* are rate-limited
(:class:`RateLimitedLog`: at most ``max_lines`` per reason per ``interval_s``, then one line
saying how many were held back). The clock is injected (a callable returning seconds on any
monotonic scale), so the limiter is deterministic under test and nothing here reads a clock.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from companion.errors import ConfigError


class RejectCounter:
    """Exact reject counts keyed by ``(reason, msg_type)``.

    ``counter[reason]`` is the total for a reason over every message type;
    ``counter[reason, msg_type]`` the count for one pair; ``total()`` the grand total.
    """

    def __init__(self) -> None:
        self._counts: Counter[tuple[str, str]] = Counter()

    def count(self, reason: str, msg_type: str, n: int = 1) -> int:
        """Add ``n`` rejects of ``msg_type`` for ``reason``; return the new pair count."""
        key = (str(reason), str(msg_type))
        self._counts[key] += n
        return self._counts[key]

    def __getitem__(self, key: str | tuple[str, str]) -> int:
        if isinstance(key, tuple):
            return self._counts.get(key, 0)
        return sum(n for (reason, _), n in self._counts.items() if reason == key)

    def total(self) -> int:
        """Every reject counted so far."""
        return sum(self._counts.values())

    def by_reason(self) -> dict[str, int]:
        """``{reason: count}`` over all message types (for logs and status lines)."""
        out: Counter[str] = Counter()
        for (reason, _), n in self._counts.items():
            out[reason] += n
        return dict(out)

    def items(self) -> Iterator[tuple[tuple[str, str], int]]:
        """``((reason, msg_type), count)`` pairs."""
        return iter(sorted(self._counts.items()))

    def __len__(self) -> int:
        return len(self._counts)

    def __repr__(self) -> str:
        return f"RejectCounter(total={self.total()}, by_reason={self.by_reason()})"


@dataclass
class _Window:
    start_s: float
    lines: int = 0
    held: int = 0


class RateLimitedLog:
    """At most ``max_lines`` log lines per reason per ``interval_s`` (fixed windows per reason).

    Lines beyond the limit are held back and counted; the first line of the next window for that
    reason says how many were held. ``clock()`` returns seconds (monotonic); it is only read when
    :meth:`log` is called.
    """

    def __init__(self, logger: logging.Logger, clock: Callable[[], float], max_lines: int = 5,
                 interval_s: float = 60.0, level: int = logging.WARNING) -> None:
        if not isinstance(max_lines, int) or max_lines < 1:
            raise ConfigError("rejects.max_lines", f"must be an integer >= 1, got {max_lines!r}")
        if not interval_s > 0:
            raise ConfigError("rejects.interval_s", f"must be > 0, got {interval_s!r}")
        self.logger = logger
        self.clock = clock
        self.max_lines = max_lines
        self.interval_s = float(interval_s)
        self.level = level
        self._windows: dict[str, _Window] = {}

    def log(self, reason: str, message: str, *args: object) -> bool:
        """Log ``message % args`` under ``reason`` unless over the limit; True if logged."""
        now = self.clock()
        w = self._windows.get(reason)
        if w is None or now - w.start_s >= self.interval_s or now < w.start_s:
            held = w.held if w is not None else 0
            w = self._windows[reason] = _Window(now)
            if held:
                message = f"{message} (%d similar held back)"
                args = (*args, held)
        if w.lines >= self.max_lines:
            w.held += 1
            return False
        w.lines += 1
        self.logger.log(self.level, "%s: " + message, reason, *args)
        return True

    def held_back(self, reason: str) -> int:
        """Lines held back for ``reason`` in its current window."""
        w = self._windows.get(reason)
        return w.held if w is not None else 0


class Rejects:
    """Counter + rate-limited log: what the track table calls for every refused message.

    :meth:`reject` always counts; the log line is subject to the rate limit.
    """

    def __init__(self, clock: Callable[[], float], logger: logging.Logger | None = None,
                 max_lines: int = 5, interval_s: float = 60.0) -> None:
        self.counter = RejectCounter()
        self.log = RateLimitedLog(logger or logging.getLogger("evoguard.rejects"), clock,
                                  max_lines, interval_s)

    def reject(self, reason: str, msg_type: str, detail: str = "") -> None:
        """Count one reject of ``msg_type`` for ``reason`` and maybe log ``detail``."""
        self.counter.count(reason, msg_type)
        self.log.log(reason, "%s rejected%s", msg_type, f" ({detail})" if detail else "")

    def __repr__(self) -> str:
        return f"Rejects({self.counter.by_reason()})"
