"""Telemetry logs (.tlog): read them robustly, write them as MAVProxy and QGC do.

Format: a stream of records, each an 8-byte big-endian UNIX timestamp in microseconds followed by
one MAVLink frame (v1: magic 0xFE, v2: 0xFD). No header, no index. MAVProxy, QGroundControl,
Mission Planner and pymavlink's ``mavlogfile`` read and write it.

Reading (:class:`TlogReader`) is a chunked parser over the file's bytes, decoding each frame with
pymavlink's ``MAVLink.decode`` (CRC checked, MAVLink 1 and 2 alike, unknown ids become
``UNKNOWN_<id>`` messages and are kept):

- **Corrupt bytes** (a record whose magic, length or CRC is wrong): skipped up to the next
  position where a plausible timestamp is followed by a frame that decodes; each skipped run is
  counted as a BAD_DATA chunk with its byte offset and length (``bad_chunks``). Reading goes on.
- **Truncated file** (the last record runs past the end): reading stops there;
  ``truncated_at_offset`` is the byte offset of the incomplete record; everything before it is
  delivered.
- **Not a tlog** (no decodable timestamped frame in the first :data:`SNIFF_BYTES`): :class:`TlogError`.
- **Time** is not checked here beyond plausibility: records come with their raw timestamps, in
  file order. The 3-day window (:data:`RESYNC_WINDOW_US`) applies while resynchronising, where
  a timestamp is a guess; issue 11: a record right where the previous one ended whose frame
  decodes is kept whatever its jump (a real gap of days, or one corrupt timestamp), and the
  window's reference moves only once two records in a row agree, so one wild timestamp cannot
  make the rest of the file unreadable. The replay's time policy (monotonic log time, segments
  at jumps, corrupt timestamps clamped) is :func:`companion.replay.log_times`.

Writing (:class:`TlogWriter`): one record per MAVLink frame, timestamped; chunks of bytes that a
link received are split into frames with a pymavlink parser, so a datagram that carries three
frames becomes three records. Every write is flushed.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.errors import EvoguardError

#: A file whose first this-many bytes hold no decodable timestamped frame is not a tlog.
SNIFF_BYTES = 4096
#: Timestamps outside [2000-01-01, 2100-01-01) cannot be a record's (they are payload bytes).
MIN_T_US, MAX_T_US = 946_684_800_000_000, 4_102_444_800_000_000
#: While resynchronising, a candidate timestamp must be this close to the last good one
#: (pymavlink's ``scan_timestamp`` uses the same three days).
RESYNC_WINDOW_US = 3 * 24 * 3600 * 1_000_000
_TS = struct.Struct(">Q")
_V1, _V2 = 0xFE, 0xFD


class TlogError(EvoguardError):
    """A file cannot be read as a tlog at all: ``path`` and ``problem`` (one line)."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}")


@dataclass(slots=True)
class ReadStats:
    """What the reader met: decoded frames, skipped corrupt runs, truncation."""

    size_bytes: int = 0
    frames: int = 0
    bad_chunks: list[tuple[int, int]] = field(default_factory=list)  # (offset, length) bytes
    truncated_at_offset: int | None = None
    end_offset: int = 0  # where reading stopped (== size_bytes for a whole file)

    @property
    def bad_bytes(self) -> int:
        return sum(n for _, n in self.bad_chunks)

    def problems(self) -> list[str]:
        """Human-readable, one line each, with byte offsets (empty for a clean file)."""
        out = []
        if self.bad_chunks:
            off, n = self.bad_chunks[0]
            out.append(f"{len(self.bad_chunks)} corrupt chunk(s), {self.bad_bytes} bytes skipped "
                       f"(first at byte offset {off}, {n} bytes)")
        if self.truncated_at_offset is not None:
            out.append(f"truncated: incomplete record at byte offset {self.truncated_at_offset} "
                       f"({self.size_bytes - self.truncated_at_offset} trailing bytes ignored); "
                       f"results are up to that point")
        return out


def frame_length(buf: bytes | memoryview, i: int) -> int | None:
    """Length in bytes of the MAVLink frame starting at ``buf[i]`` (header, payload, CRC and
    signature), from its header alone; None if ``buf[i]`` is not a magic byte or the header is
    cut off."""
    n = len(buf)
    if i >= n:
        return None
    magic = buf[i]
    if magic == _V1:
        return None if i + 1 >= n else 8 + buf[i + 1]
    if magic == _V2:
        if i + 2 >= n:
            return None
        signed = buf[i + 2] & 0x01
        return 12 + buf[i + 1] + (13 if signed else 0)
    return None


class TlogReader:
    """Iterate ``(t_us, offset, msg)`` over a tlog: the record's raw timestamp (µs, UNIX), the
    byte offset of the record, and the decoded pymavlink message. See the module docstring for
    corrupt and truncated files; ``stats`` fills in as the iteration proceeds."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        try:
            self._data = Path(path).read_bytes()
        except FileNotFoundError as exc:
            raise TlogError(self.path, "no such file") from exc
        except IsADirectoryError as exc:
            raise TlogError(self.path, "is a directory, not a tlog") from exc
        except OSError as exc:
            raise TlogError(self.path, f"cannot read: {exc.strerror or exc}") from exc
        self.stats = ReadStats(size_bytes=len(self._data))
        self._mav = mavlink2.MAVLink(None)
        if not self._data:
            raise TlogError(self.path, "empty file, not a tlog")
        self._check_sniff()

    def _check_sniff(self) -> None:
        head = self._data[:SNIFF_BYTES + 300]
        for i in range(0, min(len(head), SNIFF_BYTES)):
            got = self._decode_at(head, i, None)
            if got is not None and not got[2].get_type().startswith("UNKNOWN_"):
                return
        raise TlogError(self.path, f"not a tlog (no timestamped MAVLink frame in the first "
                        f"{min(len(self._data), SNIFF_BYTES)} bytes)")

    def _decode_at(self, data: bytes, off: int, last_t_us: int | None,
                   alt_t_us: int | None = None) -> tuple[int, int, Any] | None:
        """(t_us, record length, msg) if a valid record starts at ``off``, else None. With
        ``last_t_us`` the timestamp must be within the window of it (or of ``alt_t_us``)."""
        if off + 8 >= len(data):
            return None
        (t_us,) = _TS.unpack_from(data, off)
        if not MIN_T_US <= t_us < MAX_T_US:
            return None
        if last_t_us is not None and abs(t_us - last_t_us) > RESYNC_WINDOW_US and (
                alt_t_us is None or abs(t_us - alt_t_us) > RESYNC_WINDOW_US):
            return None
        flen = frame_length(data, off + 8)
        if flen is None or off + 8 + flen > len(data):
            return None
        try:
            msg = self._mav.decode(bytearray(data[off + 8:off + 8 + flen]))
        except Exception:  # noqa: BLE001 - pymavlink raises MAVError, struct.error, ...
            return None
        return t_us, 8 + flen, msg

    def __iter__(self) -> Iterator[tuple[int, int, Any]]:
        data, st = self._data, self.stats
        n, off = len(data), 0
        last_t: int | None = None   # the window's reference: the last timestamp confirmed
        jumped: int | None = None   # a timestamp out of the window, not confirmed yet
        while off < n:
            got = self._decode_at(data, off, None)  # at a record boundary: any plausible time
            if got is None:
                if self._cut_off(data, off, last_t):
                    st.truncated_at_offset = off
                    break
                nxt = self._resync(data, off + 1, last_t, jumped)
                st.bad_chunks.append((off, nxt - off))
                off = nxt
                continue
            t_us, rec_len, msg = got
            st.frames += 1
            last_t, jumped = _window_ref(last_t, jumped, t_us)
            yield t_us, off, msg
            off += rec_len
        st.end_offset = off if st.truncated_at_offset is None else st.truncated_at_offset

    def _cut_off(self, data: bytes, off: int, last_t: int | None) -> bool:
        """A record that starts well (plausible timestamp, magic) but runs past the end of the
        file, or fewer than 8 bytes left: the file was truncated there."""
        n = len(data)
        if n - off < 8:
            return True
        (t_us,) = _TS.unpack_from(data, off)
        if not MIN_T_US <= t_us < MAX_T_US or (
                last_t is not None and abs(t_us - last_t) > RESYNC_WINDOW_US):
            return False
        if off + 8 >= n:
            return True
        if data[off + 8] not in (_V1, _V2):
            return False
        flen = frame_length(data, off + 8)
        return flen is None or off + 8 + flen > n

    def _resync(self, data: bytes, start: int, last_t: int | None,
                jumped: int | None = None) -> int:
        """Offset of the next valid record at or after ``start`` (``len(data)`` if none)."""
        n = len(data)
        pos = start + 8
        while pos < n:
            a, b = data.find(b"\xfe", pos), data.find(b"\xfd", pos)
            cands = [c for c in (a, b) if c >= 0]
            if not cands:
                return n
            m = min(cands)
            cand = m - 8
            if cand >= start and self._decode_at(data, cand, last_t, jumped) is not None:
                return cand
            if cand >= start and n - cand < 8 + 280 and self._cut_off(data, cand, last_t):
                return cand  # the tail is a cut-off record: the caller reports truncation
            pos = m + 1
        return n


def _window_ref(last_t: int | None, jumped: int | None, t_us: int) -> tuple[int, int | None]:
    """(window reference, unconfirmed jump) after a record at ``t_us``: a timestamp within the
    window of the reference moves it; one out of it is held until the next record agrees."""
    if last_t is None or abs(t_us - last_t) <= RESYNC_WINDOW_US:
        return t_us, None
    if jumped is not None and abs(t_us - jumped) <= RESYNC_WINDOW_US:
        return t_us, None  # two in a row: the log really jumped
    return last_t, t_us


def read_all(path: str | Path) -> tuple[list[tuple[int, int, Any]], ReadStats]:
    """Every record of ``path`` as a list, and the reader's stats."""
    r = TlogReader(path)
    recs = list(r)
    return recs, r.stats


class TlogWriter:
    """Write timestamped MAVLink frames to ``path`` (``.tlog``), flushed after every write.

    ``rx(data, t_s)`` and ``tx(data, t_s)`` take raw bytes as a link received or sent them
    (:attr:`companion.link.MavlinkLink.on_rx_bytes` / ``on_tx_bytes``); ``t_s`` is the daemon's
    clock (s). The record's timestamp is ``epoch_us + round(t_s * 1e6)``: with the default
    ``epoch_us`` (UNIX now minus the clock's now) the file carries wall-clock dates, as MAVProxy
    shows them. Incomplete frames are kept until their bytes arrive (serial, TCP); bytes that
    are no frame at all are not written (``dropped_bytes`` counts decode failures).
    """

    def __init__(self, path: str | Path, epoch_us: int) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.epoch_us = int(epoch_us)
        self._f: BinaryIO | None = self.path.open("wb")
        self._rx = mavlink2.MAVLink(None)
        self._rx.robust_parsing = True
        self._tx = mavlink2.MAVLink(None)
        self._tx.robust_parsing = True
        self.records = 0
        self.dropped = 0

    def __repr__(self) -> str:
        return f"<TlogWriter {self.path} records={self.records} open={self._f is not None}>"

    def t_us(self, t_s: float) -> int:
        return self.epoch_us + round(t_s * 1e6)

    def rx(self, data: bytes, t_s: float) -> None:
        self._split(self._rx, data, t_s)

    def tx(self, data: bytes, t_s: float) -> None:
        self._split(self._tx, data, t_s)

    def write_frame(self, frame: bytes, t_s: float) -> None:
        """One record: the timestamp for ``t_s`` and ``frame`` (one whole MAVLink frame)."""
        if self._f is None:
            return
        self._f.write(_TS.pack(self.t_us(t_s)) + frame)
        self._f.flush()
        self.records += 1

    def _split(self, parser: Any, data: bytes, t_s: float) -> None:
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - hostile bytes: count, never raise into the link
            self.dropped += 1
            return
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.dropped += 1
                continue
            self.write_frame(bytes(m.get_msgbuf()), t_s)

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None
