"""The issue 11 "Must show" as assertions on an :class:`~tests.sitl.flight.Encounter`.

Shared by the ArduCopter and ArduPlane tests; every message carries the verdict and the
decision-log evidence, so a failing SITL run says why without re-flying it.
"""

from __future__ import annotations

from tests.sitl.flight import Encounter
from tests.sitl.judge import control_periods

MAX_CONTROL_PER_INTRUDER_S = 60.0  # issue 11: at most 60 s in control for one intruder
RESUME_WITHIN_S = 30.0  # mission resumed within 30 s of the conflict's end
SPEED_TOLERANCE = 0.10  # within 10 % of cruise once settled


def assert_no_intrusion(enc: Encounter) -> None:
    v = enc.verdict
    assert v.fixes > 50, f"too few SITL positions to judge: {enc.evidence()}"
    assert not v.intrusion, f"domain intrusion (gap < 0 m) on SITL's positions: {enc.evidence()}"


def assert_resolved(enc: Encounter, *, cruise_m_s: float, auto_mode: int,
                    side: str | None = None, must_take_control: bool = True) -> None:
    """No intrusion; control bounded; back in AUTO within 30 s of the conflict's end; speed
    held; the first turn on ``side`` (None: not judged)."""
    v = enc.verdict
    assert_no_intrusion(enc)
    if must_take_control:
        assert v.took_control_s is not None, f"never took control: {enc.evidence()}"
    n = len(enc.intruders)
    assert v.control_s <= MAX_CONTROL_PER_INTRUDER_S * n, (
        f"{v.control_s:.1f} s in control for {n} intruder(s): {enc.evidence()}")
    if v.took_control_s is not None:
        end = v.conflict_end_s
        assert v.mode_after == auto_mode, (
            f"mission not resumed (mode {v.mode_after}): {enc.evidence()}")
        assert end is not None and v.handed_back_s is not None
        assert v.handed_back_s <= end + RESUME_WITHIN_S, (
            f"handed back {v.handed_back_s - end:.1f} s after the conflict's end (closest "
            f"approach): {enc.evidence()}")
        if v.speed_min_m_s is not None:
            lo, hi = (1 - SPEED_TOLERANCE) * cruise_m_s, (1 + SPEED_TOLERANCE) * cruise_m_s
            assert lo <= v.speed_min_m_s and v.speed_max_m_s <= hi, (
                f"speed {v.speed_min_m_s:.2f}..{v.speed_max_m_s:.2f} m/s in control, cruise "
                f"{cruise_m_s} m/s: {enc.evidence()}")
        if side is not None:
            assert v.first_turn == side, (
                f"first turn {v.first_turn}, rules say {side}: {enc.evidence()}")


def assert_stood_on(enc: Encounter) -> None:
    """With the right of way the daemon holds course: the first record that wants control is a
    last-resort yield (or none wanted control at all)."""
    for rec in enc.records:
        if rec.get("want_control"):
            rows = [t.get("right_of_way") or {} for t in rec.get("tracks") or []]
            assert any(r.get("last_resort") for r in rows), (
                f"took control before the last resort although it had the right of way: "
                f"t={rec.get('t_s')} {rows}: {enc.evidence()}")
            return


def assert_every_commanding_tick_logged(enc: Encounter, max_gap_s: float = 1.0) -> None:
    """While SITL shows the vehicle in the control mode, the decision log has a line at least
    every ``max_gap_s`` (issue 11: the turn back to course went on for ~20 s with no line).

    The log's clock is the daemon's; it is tied to SITL's by the first take-over record.
    """
    v = enc.verdict
    first = next((r for r in enc.records if r.get("control") == "taking-over"), None)
    assert first is not None and v.took_control_s is not None, enc.evidence()
    offset_s = v.took_control_s - float(first["t_s"])
    times = sorted(float(r["t_s"]) + offset_s for r in enc.records)
    for a, b in control_periods(enc.modes, {enc.control_mode}, enc.t0_s, enc.t1_s):
        inside = [t for t in times if a + 0.5 <= t <= b - 0.5]
        edges = [a + 0.5, *inside, b - 0.5]
        gap = max((y - x for x, y in zip(edges, edges[1:], strict=False)), default=0.0)
        assert gap <= max_gap_s, (
            f"{gap:.1f} s without a decision-log line while in control ({a:.1f}..{b:.1f} s): "
            f"{enc.evidence()}")
