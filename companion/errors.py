"""The errors evoguard raises: one small flat hierarchy, every field public.

Translate third-party errors (pymavlink, OS, TOML) into these at the boundary with
``raise X(...) from exc`` so callers catch one family and can read what went wrong.
"""

from __future__ import annotations


class EvoguardError(Exception):
    """Base of every error evoguard raises on purpose."""


class ConfigError(EvoguardError):
    """A configuration value is refused. ``key`` is the dotted key name (``"tracks.max_tracks"``),
    ``problem`` says why in a few words; ``str()`` is ``"key: problem"``, one line."""

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{key}: {problem}")


class ConfigErrors(ConfigError):
    """Several configuration values refused at once (issue 14: every bad key is reported, with
    the file). ``errors`` lists them; ``key``/``problem`` are the first one's."""

    def __init__(self, source: str, errors: list[ConfigError]) -> None:
        self.source = source
        self.errors = list(errors)
        first = self.errors[0]
        super().__init__(first.key, first.problem)
        if len(self.errors) == 1:
            self.args = (f"{source}: {first.key}: {first.problem}",)
        else:
            lines = "".join(f"\n  {e.key}: {e.problem}" for e in self.errors)
            self.args = (f"{source}: {len(self.errors)} problems:{lines}",)

    def __str__(self) -> str:
        return str(self.args[0])


class LinkLost(EvoguardError):
    """The autopilot link went silent: no HEARTBEAT from it for ``silent_s`` seconds
    (``peer`` names the link or system, ``""`` when not known)."""

    def __init__(self, silent_s: float, peer: str = "") -> None:
        self.silent_s = silent_s
        self.peer = peer
        where = f" from {peer}" if peer else ""
        super().__init__(f"no heartbeat{where} for {silent_s:.1f} s")


class ProtocolError(EvoguardError):
    """The peer broke the MAVLink contract in a way that stops us (not a single bad message: those
    are counted and dropped). ``msg_type`` is the MAVLink message name, ``""`` if none."""

    def __init__(self, problem: str, msg_type: str = "") -> None:
        self.problem = problem
        self.msg_type = msg_type
        super().__init__(f"{msg_type}: {problem}" if msg_type else problem)


class StaleTraffic(EvoguardError):
    """A track is too old to decide on: ``track_id`` was last reported ``age_s`` seconds ago,
    more than ``limit_s``."""

    def __init__(self, track_id: str, age_s: float, limit_s: float) -> None:
        self.track_id = track_id
        self.age_s = age_s
        self.limit_s = limit_s
        super().__init__(f"{track_id}: {age_s:.1f} s old (limit {limit_s:.1f} s)")
