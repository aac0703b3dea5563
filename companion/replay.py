"""Offline replay: a tlog's messages fed to a :class:`~companion.core.Core` at their log times.

The same ``Core`` the daemon runs, driven by the log instead of sockets and a clock:
``core.on_message(msg, t_s)`` for every decoded message, ``core.tick(t_s)`` on the tick schedule,
``core.setpoint(t_s)`` at ``command.setpoint_rate_hz``. Nothing else decides.

**Log time** (:func:`log_times`): seconds, monotonic. A record's time is its timestamp minus the
segment's first timestamp, plus the segment's start. A new *segment* starts at a backward jump of
more than :data:`BACKWARD_TOLERANCE_S` (joined recordings restart their clock) and, issue 11, at
a forward gap longer than ``max_gap_s`` (default :func:`gap_bound_s`: 60 s, at least 10 link
timeouts): the new segment starts :data:`SEGMENT_GAP_S` after the previous one ended, so log
time never contains the gap, and it is replayed with a fresh ``Core`` (tracks, planner memory,
own-ship ageing, control and link state all start again, as after a restart: after that long a
silence the daemon would have lost the link and dropped every track anyway). Nothing is ever
ticked through a gap, so replay time depends on the records, not on the timestamps: a damaged
log with a timestamp days ahead cannot stall it. Smaller backward steps (timestamp jitter) are
clamped to the previous time; shorter forward gaps are kept (the core sees silence, as the
daemon would).

**Corrupt timestamps**: up to :data:`MAX_BAD_RUN` records in a row whose timestamps break with
the records on both sides while those agree with each other (a flipped bit in a record's 8
timestamp bytes) are given the previous record's time and counted (``Segment.bad_times``)
instead of starting segments around them.

**Tick schedule**: on a tau grid from each segment's start (``t0 + k * tau``; messages at or
before a tick time are fed before it); in a silence after the link dropped, once a tick can
change nothing until the next message (:meth:`_Run.quiet`), the grid ticks up to it are
skipped and counted (``skipped_ticks``), so a log with a 59 s hole after every record costs a
few ticks per record, not 300; or, when the tlog was recorded by evoguard and its tick
file (:mod:`companion.recording`) is beside it, the recorded schedule: the same tick times after
the same number of received messages, so the replay's decisions are the live ones exactly.

**What the daemon sent**: frames from component ``link.compid`` (our own address) are counted,
never fed to the core: the live daemon never received its own frames.

Deterministic: same records + config -> the same decision records, in order; no clock is read.
"""

from __future__ import annotations

import math
import sys
from collections import Counter, defaultdict, deque
from collections.abc import Callable, Iterable, Sequence
from itertools import islice
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.config import Config
from companion.command import Control
from companion.core import Core, LinkState
from companion.decision_log import dumps
from companion.recording import read_ticks, ticks_path
from companion.tlog import ReadStats, TlogReader

BACKWARD_TOLERANCE_S = 1.0
SEGMENT_GAP_S = 1.0
#: Issue 11: a forward gap longer than this (s) starts a new segment (see :func:`gap_bound_s`).
FORWARD_GAP_MIN_S = 60.0
#: ... and never shorter than this many link timeouts (``link.heartbeat_timeout_s``).
FORWARD_GAP_LINK_TIMEOUTS = 10
#: Own-ship and traffic positions kept for the report, at most this often (s of log time).
TRACK_SAMPLE_S = 1.0
#: Up to this many records in a row with corrupt timestamps are clamped, not segmented.
MAX_BAD_RUN = 3
#: Setpoints asked for after a tick cover at most this much log time (s) before the next tick.
STREAM_CAP_S = 1.0


def gap_bound_s(cfg: Config) -> float:
    """The default forward-gap bound: 60 s, or 10 link timeouts if longer. After a silence that
    long the daemon has lost the link and expired every track: nothing a new segment resets
    would have survived it live."""
    return max(FORWARD_GAP_MIN_S, FORWARD_GAP_LINK_TIMEOUTS * cfg.link["heartbeat_timeout_s"])


@dataclass(frozen=True, slots=True)
class Record:
    """One message at its log time: ``t_s`` (s, monotonic), ``segment``, the raw ``t_us`` and
    byte ``offset`` (-1: injected, not from the file), and the decoded ``msg``."""

    t_s: float
    segment: int
    t_us: int
    offset: int
    msg: Any


@dataclass(frozen=True, slots=True)
class Segment:
    """A stretch of log replayed with one ``Core``. ``reason``: why it starts ("start", or
    "backward" / "forward" for a time jump from the previous segment's ``last_us`` to this
    ``first_us``); ``bad_times``: records in it whose corrupt timestamp was clamped."""

    index: int
    start_s: float
    end_s: float
    first_us: int
    last_us: int
    messages: int
    first_offset: int
    reason: str = "start"
    bad_times: int = 0


def log_times(raw: Iterable[tuple[int, int, Any]], epoch_us: int | None = None,
              max_gap_s: float | None = FORWARD_GAP_MIN_S) -> tuple[list[Record], list[Segment]]:
    """Records with monotonic log times, and the segments (see the module docstring).

    ``epoch_us``: the time origin of the first segment (default: its first timestamp); a recorded
    tlog passes its tick file's epoch so times equal the daemon's clock exactly. ``max_gap_s``:
    a longer forward gap starts a segment; None: never (a recorded tick schedule already says
    when the daemon ticked, gaps included)."""
    out: list[Record] = []
    segs: list[Segment] = []
    tol_us = round(BACKWARD_TOLERANCE_S * 1e6)
    gap_us = None if max_gap_s is None else round(max_gap_s * 1e6)

    def breaks(a_us: int, b_us: int) -> str | None:
        if b_us < a_us - tol_us:
            return "backward"
        if gap_us is not None and b_us > a_us + gap_us:
            return "forward"
        return None

    seg = -1
    start_us = prev_us = 0
    base_s = 0.0
    first_off = n = bad = 0
    reason = "start"

    def close() -> None:
        if seg >= 0:
            segs.append(Segment(seg, base_s, out[-1].t_s, start_us, prev_us, n, first_off,
                                reason, bad))

    it = iter(raw)
    ahead = deque(islice(it, MAX_BAD_RUN + 1))  # the current record and the next few
    clamp = 0  # records still to clamp in a run of corrupt timestamps
    while ahead:
        cur = ahead.popleft()
        nxt = next(it, None)
        if nxt is not None:
            ahead.append(nxt)
        t_us, off, msg = cur
        jump = "start" if seg < 0 else breaks(prev_us, t_us)
        if seg >= 0 and clamp == 0:
            clamp = _outlier_run(prev_us, [t_us] + [a[0] for a in ahead], tol_us, breaks)
        if clamp > 0:
            clamp -= 1
            bad += 1
            t_us, jump = prev_us, None  # corrupt timestamps between two that agree: keep them
        if jump is not None:
            close()
            base_s = 0.0 if seg < 0 else out[-1].t_s + SEGMENT_GAP_S
            seg += 1
            start_us = epoch_us if (seg == 0 and epoch_us is not None) else t_us
            prev_us, first_off, n, bad, reason = t_us, off, 0, 0, jump
        prev_us = max(prev_us, t_us)
        n += 1
        out.append(Record(base_s + (prev_us - start_us) / 1e6, seg, cur[0], off, msg))
    close()
    return out, segs


def _outlier_run(prev_us: int, ahead_us: list[int], tol_us: int,
                 breaks: Callable[[int, int], str | None]) -> int:
    """How many records from ``ahead_us[0]`` on carry corrupt timestamps: k > 0 if each of
    ``ahead_us[:k]`` breaks with ``prev_us`` (a jump, or a step back of more than the tolerance
    to ``ahead_us[k]``) while ``prev_us -> ahead_us[k]`` is an ordinary step; else 0."""
    for k in range(1, len(ahead_us)):
        if breaks(prev_us, ahead_us[k]) is None:
            back = ahead_us[k] + tol_us
            return k if all(breaks(prev_us, t) is not None or t > back
                            for t in ahead_us[:k]) else 0
    return 0


def merge(records: Sequence[Record], extra: Sequence[Record]) -> list[Record]:
    """``records`` and ``extra`` (injected) in log-time order; at equal times the log's first."""
    if not extra:
        return list(records)
    tagged = [(r.t_s, 0, i, r) for i, r in enumerate(records)]
    tagged += [(r.t_s, 1, i, r) for i, r in enumerate(extra)]
    tagged.sort(key=lambda x: x[:3])
    return [x[3] for x in tagged]


@dataclass
class ReplayResult:
    """Everything a replay saw and decided; :meth:`summary` is the ``--json`` report."""

    path: str
    schedule: str                      # "tau-grid" | "recorded"
    read: ReadStats
    segments: list[Segment]
    duration_s: float = 0.0
    messages: Counter = field(default_factory=Counter)          # type -> count (fed + own)
    own_frames: Counter = field(default_factory=Counter)        # the recorded daemon's frames
    injected: int = 0
    ticks: int = 0
    records: list[dict[str, Any]] = field(default_factory=list)  # decision records, in order
    #: Everything the decision log holds, in order: the records and the console's events
    #: (issue 14), ``{"t_s", "event", "text", ...}``.
    lines: list[dict[str, Any]] = field(default_factory=list)
    outbox: Counter = field(default_factory=Counter)            # type -> would have sent
    setpoints: list[dict[str, Any]] = field(default_factory=list)
    own_track: list[tuple[float, float, float, float]] = field(default_factory=list)
    traffic: dict[str, list[tuple[float, float, float, float]]] = field(
        default_factory=lambda: defaultdict(list))
    statustexts: list[tuple[float, str]] = field(default_factory=list)
    max_gap_s: float | None = None     # forward gaps longer than this started a segment
    skipped_ticks: int = 0             # grid ticks skipped in silence (no-ops, see _Run.quiet)

    def decision_lines(self) -> list[str]:
        """The decision output: one deterministic JSON line per record or event, as the
        daemon writes its decision log."""
        return [dumps(r) for r in self.lines]

    def events(self) -> list[dict[str, Any]]:
        return [r for r in self.lines if "event" in r]

    def conflicts(self) -> dict[str, dict[str, Any]]:
        """Per track with a predicted intrusion: first/last time, ticks, earliest entry time,
        who yields (the first ruling), and the minimum horizontal range seen."""
        out: dict[str, dict[str, Any]] = {}
        for rec in self.records:
            for tr in rec["tracks"]:
                entry = tr["entry_s"]
                if entry is None or not math.isfinite(entry):
                    continue
                c = out.setdefault(tr["id"], {"first_t_s": rec["t_s"], "ticks": 0,
                                              "min_entry_s": entry, "right_of_way": None})
                c["last_t_s"] = rec["t_s"]
                c["ticks"] += 1
                c["min_entry_s"] = min(c["min_entry_s"], entry)
                if c["right_of_way"] is None and tr["right_of_way"] is not None:
                    c["right_of_way"] = dict(tr["right_of_way"])
        return out

    def min_separation(self) -> dict[str, dict[str, float]]:
        """Per track: the smallest horizontal range (m) in any decision record, and when."""
        out: dict[str, dict[str, float]] = {}
        for rec in self.records:
            for tr in rec["tracks"]:
                cur = out.get(tr["id"])
                if cur is None or tr["range_m"] < cur["range_m"]:
                    out[tr["id"]] = {"range_m": tr["range_m"], "t_s": rec["t_s"],
                                     "dz_m": tr["z_m"] - (rec["own"] or {}).get("z_m", 0.0)}
        return out

    def status_counts(self) -> Counter:
        return Counter(r["status"] for r in self.records)

    def summary(self) -> dict[str, Any]:
        """The report as plain data (JSON-ready; tracks sampled every TRACK_SAMPLE_S)."""
        return {
            "file": self.path, "schedule": self.schedule, "duration_s": self.duration_s,
            "bytes": self.read.size_bytes, "frames": self.read.frames,
            "problems": self.read.problems(),
            "bad_chunks": [{"offset": o, "bytes": b} for o, b in self.read.bad_chunks[:20]],
            "truncated_at_offset": self.read.truncated_at_offset,
            "segments": [vars_of(s) for s in self.segments],
            "gaps": time_jumps(self.segments), "max_gap_s": self.max_gap_s,
            "bad_timestamps": sum(s.bad_times for s in self.segments),
            "messages_by_type": dict(sorted(self.messages.items())),
            "own_frames_by_type": dict(sorted(self.own_frames.items())),
            "injected_messages": self.injected, "ticks": self.ticks,
            "skipped_ticks": self.skipped_ticks,
            "decision_records": len(self.records),
            "status": dict(sorted(self.status_counts().items())),
            "own_track": [list(p) for p in self.own_track],
            "traffic_tracks": {k: [list(p) for p in v] for k, v in sorted(self.traffic.items())},
            "conflicts": self.conflicts(), "min_separation": self.min_separation(),
            "would_send": dict(sorted(self.outbox.items())),
            "setpoints": {"count": len(self.setpoints), "first": self.setpoints[:5],
                          # what the recorded daemon really sent (its own frames in the log)
                          "recorded": sum(self.own_frames.get(k, 0) for k in SETPOINT_TYPES)},
            "statustexts": [list(x) for x in self.statustexts],
        }


#: The messages the daemon streams as setpoints (velocity; heading for a plane).
SETPOINT_TYPES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT",
                  "COMMAND_INT")


def vars_of(s: Segment) -> dict[str, Any]:
    return {k: getattr(s, k) for k in s.__slots__}


def utc(t_us: int) -> str:
    """A raw tlog timestamp (UNIX µs) as ``YYYY-MM-DD HH:MM:SS.ffffff UTC``."""
    from datetime import datetime, timezone

    return datetime.fromtimestamp(t_us / 1e6, timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f UTC")


def time_jumps(segments: Sequence[Segment]) -> list[dict[str, Any]]:
    """Issue 11: every jump that started a segment, with the log times on both sides: ``kind``
    ("forward" gap or "backward" jump), ``jump_s`` (raw timestamps, signed), ``from_utc`` /
    ``to_utc``, the byte offset of the first record after it and the log time it resumes at
    (the gap itself is not in log time and is never ticked through)."""
    out = []
    for prev, seg in zip(segments, segments[1:]):
        out.append({"segment": seg.index, "kind": seg.reason,
                    "jump_s": (seg.first_us - prev.last_us) / 1e6,
                    "from_utc": utc(prev.last_us), "to_utc": utc(seg.first_us),
                    "at_offset": seg.first_offset, "resumes_at_s": seg.start_s})
    return out


def jump_warning(j: dict[str, Any]) -> str:
    """One line for a time jump (the command line prints these on stderr)."""
    what = "forward gap" if j["kind"] == "forward" else "backward jump"
    return (f"warning: log time {what} of {abs(j['jump_s']):.1f} s, {j['from_utc']} -> "
            f"{j['to_utc']} (byte offset {j['at_offset']}): new segment {j['segment']} at "
            f"{j['resumes_at_s']:.1f} s of log time, fresh state, nothing replayed across it")


class _Run:
    """One segment's replay: a fresh Core, fed and ticked; results go into ``res``."""

    def __init__(self, cfg: Config, res: ReplayResult) -> None:
        self.cfg, self.res = cfg, res
        self.core = Core(cfg)
        self.core.on_record = self._take
        self.own_compid = cfg.link["compid"]
        self.sp_period_s = 1.0 / cfg.command["setpoint_rate_hz"]
        self._sp_base: float | None = None  # the streamer's schedule: base + k * period
        self._sp_k = 0
        self._next_sample_s = -math.inf
        self._traffic_next: dict[str, float] = {}

    def _take(self, rec: dict[str, Any]) -> None:
        self.res.lines.append(rec)
        if "event" not in rec:
            self.res.records.append(rec)

    def quiet(self) -> bool:
        """Issue 11: whether every tick until the next message must be a no-op. The link is
        not up (no link check, commands or reports), not in control (nothing to log or hand
        back), no tracks (nothing to expire or decide on) and no valid own-ship (the planner
        returns at once): each holds until a message arrives, so such ticks can be skipped."""
        core, c = self.core, self.core.commander
        last = core.last_tick
        commanding = c is not None and (c.streaming or c.state is Control.HANDING_BACK)
        return (core.state is not LinkState.CONNECTED and len(core.tracks) == 0
                and last is not None and (last.own is None or not last.own.valid)
                and not commanding)

    def feed(self, r: Record) -> bool:
        """Feed one record; False if it is one of our own frames (counted, not fed)."""
        msg = r.msg
        name = msg.get_type()
        self.res.messages[name] += 1
        if msg.get_srcComponent() == self.own_compid:
            self.res.own_frames[name] += 1
            return False
        self.core.on_message(msg, r.t_s)
        self._drain(r.t_s)
        return True

    def tick(self, t_s: float, next_t_s: float) -> None:
        tick = self.core.tick(t_s)
        self.res.ticks += 1
        self._drain(t_s)
        self._sample(tick, t_s)
        # The streamer runs at its own rate between ticks; issue 11: for at most
        # STREAM_CAP_S, so a hostile tick schedule with a huge step cannot loop over the time.
        # Times are t_s + j * period (not a running sum) and compared to the microsecond, so
        # the count per tick does not depend on where the segment starts in log time.
        # Issue 14: the streamer's phase runs on across ticks, as the daemon's absolute schedule
        # does; restarting it at every tick gave 3 setpoints per 0.21 s tick (838 counted for
        # 635 sent). It restarts only when more than a period behind (a gap, a new segment).
        end_t_s = min(next_t_s, t_s + max(STREAM_CAP_S, self.cfg.tau_s)) - 1e-6
        if self._sp_base is None or self._sp_time(self._sp_k) < t_s - self.sp_period_s:
            self._sp_base, self._sp_k = t_s, 0
        while (sp_t := self._sp_time(self._sp_k)) < end_t_s:
            if sp_t >= t_s - 1e-6:
                sp = self.core.setpoint(sp_t)
                if sp is not None:
                    self.res.setpoints.append(_setpoint_row(sp, sp_t))
            self._sp_k += 1

    def _sp_time(self, k: int) -> float:
        assert self._sp_base is not None
        return self._sp_base + k * self.sp_period_s

    def _drain(self, t_s: float) -> None:
        for m in self.core.take_outbox():
            name = m.get_type()
            self.res.outbox[name] += 1
            if name == "STATUSTEXT":
                text = m.text.decode() if isinstance(m.text, bytes) else m.text
                self.res.statustexts.append((t_s, text.rstrip("\x00")))

    def _sample(self, tick: Any, t_s: float) -> None:
        own = tick.own
        if own is not None and own.valid and t_s >= self._next_sample_s:
            self.res.own_track.append((t_s, own.x_m, own.y_m, own.z_m))
            self._next_sample_s = t_s + TRACK_SAMPLE_S
        for tr in tick.near:
            if t_s >= self._traffic_next.get(tr.id, -math.inf):
                self.res.traffic[tr.id].append((t_s, tr.x_m, tr.y_m, tr.z_m))
                self._traffic_next[tr.id] = t_s + TRACK_SAMPLE_S


def _setpoint_row(sp: Any, t_s: float) -> dict[str, Any]:
    name = sp.get_type()
    if name == "SET_POSITION_TARGET_LOCAL_NED":
        return {"t_s": t_s, "type": name, "vn_m_s": sp.vx, "ve_m_s": sp.vy, "vd_m_s": sp.vz,
                "yaw_rad": sp.yaw}
    return {"t_s": t_s, "type": name, "course_deg": getattr(sp, "param2", None)}


def replay_records(records: Sequence[Record], segments: Sequence[Segment], cfg: Config,
                   res: ReplayResult, *, schedule: list[tuple[float, int]] | None = None,
                   progress: Callable[[int], None] | None = None) -> ReplayResult:
    """Drive a Core over ``records`` (log-time order). ``schedule``: recorded (tick time,
    messages taken before it); None: a tau grid per segment. ``progress(n)`` every 2000 records."""
    by_seg: dict[int, list[Record]] = defaultdict(list)
    for r in records:
        by_seg[r.segment].append(r)
    done = 0
    for seg in segments:
        recs = by_seg.get(seg.index, [])
        run = _Run(cfg, res)
        if schedule is not None and seg.index == 0:
            done = _recorded(run, recs, schedule, progress, done)
        else:
            done = _grid(run, recs, seg, cfg.tau_s, progress, done)
    res.duration_s = sum(s.end_s - s.start_s for s in segments)
    return res


def _grid(run: _Run, recs: Sequence[Record], seg: Segment, tau_s: float,
          progress: Callable[[int], None] | None, done: int) -> int:
    k = 1
    t_tick = seg.start_s + tau_s
    for r in recs:
        while r.t_s > t_tick:
            run.tick(t_tick, seg.start_s + (k + 1) * tau_s)
            k += 1
            if run.quiet():  # silence after the link dropped: skip to just before r
                last_k = math.floor((r.t_s - seg.start_s) / tau_s) - 1
                if last_k > k:
                    run.res.skipped_ticks += last_k - k
                    k = last_k
            t_tick = seg.start_s + k * tau_s
        run.feed(r)
        done += 1
        if progress is not None and done % 2000 == 0:
            progress(2000)
    # the last tick at or after the last message ends the segment
    end = recs[-1].t_s if recs else seg.start_s
    while t_tick <= end + tau_s:
        run.tick(t_tick, seg.start_s + (k + 1) * tau_s)
        k += 1
        t_tick = seg.start_s + k * tau_s
    return done


def _recorded(run: _Run, recs: Sequence[Record], schedule: list[tuple[float, int]],
              progress: Callable[[int], None] | None, done: int) -> int:
    it = iter(recs)
    for i, (t_tick, n_before) in enumerate(schedule):
        while run.core.messages_in < n_before:
            r = next(it, None)
            if r is None:
                break
            done += 1
            if progress is not None and done % 2000 == 0:
                progress(2000)
            run.feed(r)
        nxt = schedule[i + 1][0] if i + 1 < len(schedule) else t_tick + run.cfg.tau_s
        run.tick(t_tick, nxt)
    for r in it:  # received after the last tick: taken, never decided on
        run.feed(r)
    return done


def load_schedule(path: str | Path) -> tuple[int, dict[str, Any], list[tuple[float, int]]] | None:
    """(epoch_us, config mapping, [(t_s, messages_in)]) from the tick file beside a tlog, or
    None if there is none."""
    p = ticks_path(path)
    if not p.exists():
        return None
    head, rows = read_ticks(p)
    return int(head["epoch_us"]), head.get("config", {}), [(k / 1e6, n) for k, n in rows]


def replay(path: str | Path, cfg: Config, *, inject: Sequence[Record] = (),
           schedule: list[tuple[float, int]] | None = None, epoch_us: int | None = None,
           progress: bool = False, max_gap_s: float | None = None) -> ReplayResult:
    """Replay ``path`` with ``cfg``: read, assign log times, merge ``inject``, drive a Core.

    ``schedule``/``epoch_us``: a recorded tick schedule (see :func:`load_schedule`); without
    them, ticks on a tau grid. ``progress``: a tqdm bar on stderr (only if stderr is a tty).
    ``max_gap_s``: forward gaps longer than this start a segment (default
    :func:`gap_bound_s`; never with a recorded schedule, which ticks where the daemon did)."""
    reader = TlogReader(path)
    gap = None if schedule is not None else (gap_bound_s(cfg) if max_gap_s is None
                                             else max_gap_s)
    records, segments = log_times(reader, epoch_us, gap)
    res = ReplayResult(str(path), "recorded" if schedule is not None else "tau-grid",
                       reader.stats, segments, max_gap_s=gap)
    res.injected = len(inject)
    allrec = merge(records, inject)
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(allrec), unit="msg", file=sys.stderr, leave=False,
                   desc=Path(path).name[:30])
    try:
        replay_records(allrec, segments, cfg, res, schedule=schedule,
                       progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    return res
