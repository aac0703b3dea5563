"""ESCAPE (evo.escape): already inside a domain, weigh every active intruder, do not chatter."""

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import evo.decision_rules as rules
from evo import kinematics
from evo.angles import TWO_PI, wrap_pi
from evo.cones_batch import domain_gaps, support
from evo.decide import Phase
from evo.decision import Action, Aircraft, Config, Memory, Snapshot, decide
from evo.detect import detect
from evo.domain import Ellipse
from evo.escape import MARGIN, choose_escape, depths
from evo.orientation import Orientation

UAS = Ellipse(70.6, 47.0)              # the demo's own-ship domain
WELL_CLEAR = Ellipse.circle(609.6)     # 2000 ft, what the daemon gives manned traffic
DOM = Ellipse(20.0, 10.0)


def _old_escape(snap, det, cfg, memory):
    """The replaced rule, for comparison: ``-n*`` of the deepest overlap, turn-limited."""
    own, reach = snap.own, cfg.max_turn_rad
    rows = np.flatnonzero(det.inside)
    best_depth, want = math.inf, own.heading_rad
    grid = np.linspace(0.0, TWO_PI, 128, endpoint=False)
    nx, ny = np.cos(grid), np.sin(grid)
    for r in rows:
        c = det.center[r]
        g = nx * c[0] + ny * c[1] - support(np.repeat(det.forms[r:r + 1], grid.size, 0), nx, ny)
        k = int(np.argmax(g))
        if g[k] < best_depth and (c[0] or c[1]):
            best_depth, want = float(g[k]), math.atan2(-ny[k], -nx[k])
    x = max(-reach, min(reach, wrap_pi(want - own.heading_rad)))
    ids = memory.avoided | {snap.intruders[int(det.index[r])].id for r in rows}
    mem = Memory(Phase.AVOIDING, memory.side or (-1 if x <= 0 else 1), frozenset(ids))
    return rules._finish(snap, det, cfg, own.heading_rad + x, own.speed_m_s, 0.0, Action.ESCAPE,
                         Phase.AVOIDING, False, mem, ("already in conflict: escaping",))


def _at(b: Aircraft, t: float) -> Aircraft:
    return Aircraft(b.x_m + b.speed_m_s * math.cos(b.heading_rad) * t,
                    b.y_m + b.speed_m_s * math.sin(b.heading_rad) * t, b.heading_rad,
                    b.speed_m_s, b.domain, id=b.id, inflation_m=b.inflation_m)


def _fly(own: Aircraft, intruders, cfg: Config, seconds: float):
    """Closed loop: A steps with each decision (turn-rate limited), intruders fly straight.
    Returns per tick (t, A's heading, decision, exact domain gaps per intruder)."""
    s = kinematics.State(own.x_m, own.y_m, own.heading_rad, own.speed_m_s)
    lim = kinematics.Limits(cfg.turn_rate_rad_s)
    mem, out = Memory(), []
    for k in range(int(round(seconds / cfg.tau_s))):
        t = k * cfg.tau_s
        a = Aircraft(s.x_m, s.y_m, s.heading_rad, s.speed_m_s, own.domain, id="A")
        snap = Snapshot(a, tuple(_at(b, t) for b in intruders),
                        s.x_m + 1e4 * math.cos(own.heading_rad),
                        s.y_m + 1e4 * math.sin(own.heading_rad))
        det = detect(snap, cfg)
        dec = decide(snap, mem, cfg)
        out.append((t, s.heading_rad, dec, domain_gaps(det.center, det.forms)))
        mem = dec.memory
        s = kinematics.step(s, dec.heading_rad, s.speed_m_s, lim, cfg.tau_s)
    return out


def _overtaking():
    """A at 15 m/s inside the well-clear domain of a 25 m/s rotorcraft 300 m behind on its
    track (the demo's intruder D, 10 m to A's left)."""
    own = Aircraft(0.0, 0.0, 0.0, 15.0, UAS, id="A")
    d = Aircraft(-300.0, 10.0, 0.0, 25.0, WELL_CLEAR, id="D", inflation_m=30.0)
    return own, d, Config(turn_rate_rad_s=math.radians(30.0), horizon_s=60.0)


def test_overtaken_by_a_faster_intruder_the_escape_turns_across_its_track():
    """Over successive decisions the heading change grows, well away from straight ahead,
    one way only; the old rule flew on (almost) straight ahead, where the intruder follows."""
    own, d, cfg = _overtaking()
    out = _fly(own, [d], cfg, 6.0)
    assert all(o[2].rule == Action.ESCAPE.value for o in out)
    change = [abs(wrap_pi(o[1] - own.heading_rad)) for o in out]
    assert all(b >= a - 1e-9 for a, b in zip(change, change[1:], strict=False))
    assert math.radians(45.0) <= change[-1] <= math.radians(135.0)
    first = choose_escape(Snapshot(own, (d,), 1e4, 0.0), detect(Snapshot(own, (d,), 1e4, 0.0),
                                                                 cfg), cfg, 0)
    assert abs(first.target_rad) >= math.radians(45.0)   # the whole turn it heads for
    assert abs(first.offset_rad) == pytest.approx(cfg.max_turn_rad)  # at the turn-rate limit


def test_overtaken_closed_loop_passes_wider_and_gets_out_sooner_than_the_old_rule(monkeypatch):
    own, d, cfg = _overtaking()
    new = _fly(own, [d], cfg, 60.0)
    monkeypatch.setattr(rules, "_escape", _old_escape)
    old = _fly(own, [d], cfg, 60.0)
    gap_new = min(o[3][0] for o in new)
    gap_old = min(o[3][0] for o in old)
    assert gap_new > gap_old + 60.0  # measured: -521 m vs -613 m (D passes 179 m vs 87 m off)
    out_new = next(o[0] for o in new if o[3][0] > 0.0)
    out_old = next((o[0] for o in old if o[3][0] > 0.0), math.inf)
    assert out_new < out_old  # measured: out after 31.4 s vs 44 s


def _pair_in_line():
    """Inside a slower intruder just behind (circles: ``-n*`` is exactly straight ahead), and
    a second one coming head-on 200 m ahead."""
    disc = Ellipse.circle(15.0)
    own = Aircraft(0.0, 0.0, 0.0, 20.0, disc, id="A")
    b1 = Aircraft(-5.0, 0.0, 0.0, 15.0, disc, id="B1")
    b2 = Aircraft(200.0, 0.0, math.pi, 20.0, disc, id="B2")
    return own, (b1, b2), Config(turn_rate_rad_s=math.pi / 3)


def test_straight_away_from_the_overlap_would_meet_a_second_intruder(monkeypatch):
    """``-n*`` of the overlap points at the second intruder. The escape turns off that line
    at once and creates no new overlap; the old rule flew on into the second one's domain."""
    own, (b1, b2), cfg = _pair_in_line()
    snap = Snapshot(own, (b1, b2), 1e4, 0.0)
    det = detect(snap, cfg)
    assert det.inside.tolist() == [True, False]
    assert abs(_old_escape(snap, det, cfg, Memory()).heading_rad) < 1e-9  # straight at B2
    choice = choose_escape(snap, det, cfg, 0)
    assert abs(choice.target_rad) >= math.radians(60.0)
    assert abs(choice.offset_rad) == pytest.approx(cfg.max_turn_rad)
    new = _fly(own, [b1, b2], cfg, 15.0)
    assert min(o[3][1] for o in new) > 10.0           # measured: 20.1 m
    escaping = [o[0] for o in new if o[2].rule == Action.ESCAPE.value]
    monkeypatch.setattr(rules, "_escape", _old_escape)
    old = _fly(own, [b1, b2], cfg, 15.0)
    assert min(o[3][1] for o in old) < 0.0            # measured: -25 m
    assert len(escaping) < sum(o[2].rule == Action.ESCAPE.value for o in old)  # 10 vs 29


@pytest.mark.parametrize("make", ["overtaking", "two"])
def test_the_escape_does_not_flip_side_between_ticks(make):
    if make == "overtaking":
        own, d, cfg = _overtaking()
        out = _fly(own, [d], cfg, 40.0)
    else:
        own, intruders, cfg = _pair_in_line()
        out = _fly(own, list(intruders), cfg, 10.0)
    turns = [np.sign(wrap_pi(o[2].heading_rad - o[1])) for o in out
             if o[2].rule == Action.ESCAPE.value]
    signs = [s for s in turns if s]
    assert len(signs) >= 3 and len(set(signs)) == 1


def test_a_symmetric_overtake_keeps_the_committed_side():
    """Intruder dead astern: both sides equal; the committed side is taken and kept."""
    own = Aircraft(0.0, 0.0, 0.0, 15.0, UAS, id="A")
    d = Aircraft(-300.0, 0.0, 0.0, 25.0, WELL_CLEAR, id="D", inflation_m=30.0)
    cfg = Config(turn_rate_rad_s=math.radians(30.0), horizon_s=60.0)
    snap = Snapshot(own, (d,), 1e4, 0.0)
    for side in (-1, 1):
        dec = decide(snap, Memory(Phase.AVOIDING, side), cfg)
        assert dec.rule == Action.ESCAPE.value and np.sign(dec.heading_rad) == side
    first = decide(snap, Memory(), cfg)
    assert first.memory.side == np.sign(first.heading_rad) != 0
    out = _fly(own, [d], cfg, 20.0)
    signs = {np.sign(wrap_pi(o[2].heading_rad - o[1])) for o in out
             if o[2].rule == Action.ESCAPE.value} - {0.0}
    assert len(signs) == 1


def test_escape_keeps_its_outward_contract():
    own, d, cfg = _overtaking()
    snap = Snapshot(own, (d,), 1e4, 0.0)
    dec = decide(snap, Memory(), cfg)
    assert dec.rule == Action.ESCAPE.value and dec.already_in_conflict and not dec.feasible
    assert dec.notes == ("already in conflict: escaping",)
    assert dec.memory.phase is Phase.AVOIDING and dec.memory.avoided == frozenset({"D"})
    assert dec.memory.side == dec.side == (-1 if dec.heading_rad <= 0 else 1)
    kept = decide(snap, Memory(Phase.AVOIDING, 1, frozenset({"X"})), cfg)
    assert kept.memory.side == 1 and kept.memory.avoided == frozenset({"X", "D"})
    assert abs(wrap_pi(dec.heading_rad - own.heading_rad)) <= cfg.max_turn_rad + 1e-12


@pytest.mark.parametrize("speed,heading", [(20.0, 0.0), (5.0, math.pi / 2), (0.0, 0.0)])
def test_coincident_positions_give_a_defined_decision(speed, heading):
    own = Aircraft(0.0, 0.0, 0.0, 20.0, DOM, id="A")
    snap = Snapshot(own, (Aircraft(0.0, 0.0, heading, speed, DOM, id="B"),), 600.0, 0.0)
    dec = decide(snap, Memory(), Config(turn_rate_rad_s=math.pi / 3))
    assert dec.rule == Action.ESCAPE.value and math.isfinite(dec.heading_rad)
    det = detect(snap, Config(turn_rate_rad_s=math.pi / 3))
    peak, integ = depths(snap, det, Config(turn_rate_rad_s=math.pi / 3), np.linspace(-3, 3, 7))
    assert np.all(np.isfinite(peak)) and np.all(np.isfinite(integ))
    assert peak.max() == pytest.approx(1.0 + MARGIN)  # centres coincide at t = 0: full depth


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60), st.floats(-4, 4),
                          st.floats(0, 40), st.booleans()), min_size=1, max_size=6),
       st.sampled_from([Orientation.VELOCITY, Orientation.CONFLICT]),
       st.sampled_from([math.inf, 30.0]), st.integers(-1, 1))
def test_escape_is_finite_and_turn_limited(rows, orientation, horizon, side):
    """Random overlapping encounters (some inflated, mixed domains): finite, within reach."""
    own = Aircraft(0.0, 0.0, 0.3, 18.0, DOM, id="A")
    intr = tuple(Aircraft(x, y, h, v, UAS if big else DOM, id=f"I{i}",
                          inflation_m=5.0 if big else 0.0)
                 for i, (x, y, h, v, big) in enumerate(rows))
    cfg = Config(turn_rate_rad_s=math.pi / 4, horizon_s=horizon, orientation=orientation)
    snap = Snapshot(own, intr, 500.0, 0.0)
    det = detect(snap, cfg)
    if not det.inside.any():
        return
    dec = decide(snap, Memory(Phase.AVOIDING, side), cfg)
    assert dec.rule == Action.ESCAPE.value
    assert math.isfinite(dec.heading_rad)
    assert abs(wrap_pi(dec.heading_rad - own.heading_rad)) <= cfg.max_turn_rad + 1e-9


def test_the_escape_is_fast_for_five_intruders():
    """The daemon escapes every 0.2 s: well under a millisecond or so for five intruders
    (the bound here is loose for slow CI machines)."""
    own = Aircraft(0.0, 0.0, 0.0, 15.0, UAS, id="A")
    intr = (Aircraft(-300, 10, 0, 25, WELL_CLEAR, id="D", inflation_m=30),
            Aircraft(600, -600, math.pi / 2, 20, WELL_CLEAR, id="C", inflation_m=30),
            Aircraft(900, 0, math.pi, 15, UAS, id="B", inflation_m=30),
            Aircraft(1200, 400, -math.pi / 2, 12, UAS, id="E", inflation_m=30),
            Aircraft(300, 300, -math.pi / 4, 8, UAS, id="F", inflation_m=30))
    cfg = Config(turn_rate_rad_s=math.radians(60), horizon_s=60.0)
    snap = Snapshot(own, intr, 1e4, 0.0)
    det = detect(snap, cfg)
    assert det.inside.any() and det.active.sum() == 5
    choose_escape(snap, det, cfg, 0)
    runs = []
    for _ in range(15):
        t0 = time.perf_counter()
        choose_escape(snap, det, cfg, 0)
        runs.append(time.perf_counter() - t0)
    assert float(np.median(runs)) < 5e-3
