"""Damaged copies of a real tlog for the time-jump tests and bench (issue 11): a forward jump
inserted, bytes flipped, single records given absurd timestamps. Each writes a new file and
leaves the original alone; every choice is seeded, so a test sees the same bytes every run."""

from __future__ import annotations

import random
import struct
from pathlib import Path

from companion.tlog import TlogReader

#: The 720 KB APM ArduCopter flight of issue 11's finding (19,359 frames, 630 s, no gaps).
APM = "apm-copter_2013-10-13_18-50-10_mission.tlog"
TWO_DAYS_S = 2 * 24 * 3600.0
_TS = struct.Struct(">Q")


def records(src: Path) -> list[tuple[int, bytes]]:
    """(t_us, frame bytes) of every record the reader decodes from ``src``."""
    return [(t_us, bytes(m.get_msgbuf())) for t_us, _, m in TlogReader(src)]


def write(dst: Path, recs: list[tuple[int, bytes]]) -> Path:
    dst.write_bytes(b"".join(_TS.pack(t) + frame for t, frame in recs))
    return dst


def with_jump(src: Path, dst: Path, jump_s: float = TWO_DAYS_S, at: float = 0.5) -> int:
    """``src`` with every record from the fraction ``at`` of its records on shifted forward by
    ``jump_s``; returns the index of the first shifted record."""
    recs = records(src)
    k = int(len(recs) * at)
    shift = round(jump_s * 1e6)
    write(dst, recs[:k] + [(t + shift, f) for t, f in recs[k:]])
    return k


def second_part(src: Path, dst: Path, at: float = 0.5) -> int:
    """The records of ``src`` from the fraction ``at`` on, alone (what follows the jump)."""
    recs = records(src)
    k = int(len(recs) * at)
    write(dst, recs[k:])
    return k


def with_holes(src: Path, dst: Path, n: int = 1000, hole_s: float = 50.0) -> int:
    """The first ``n`` records of ``src``, each ``hole_s`` after the previous (a hostile log
    whose holes all stay under the gap bound); returns ``n``."""
    recs = records(src)[:n]
    t0, step = recs[0][0], round(hole_s * 1e6)
    write(dst, [(t0 + i * step, f) for i, (_, f) in enumerate(recs)])
    return len(recs)


def flipped(src: Path, dst: Path, n: int = 2000, seed: int = 11) -> list[int]:
    """``src`` with ``n`` single bits flipped at seeded random byte offsets (returned sorted)."""
    data = bytearray(src.read_bytes())
    rng = random.Random(seed)
    offs = []
    for _ in range(n):
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
        offs.append(i)
    dst.write_bytes(bytes(data))
    return sorted(offs)
