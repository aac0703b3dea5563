"""Section 4.3 heading update and Section 4.4 reback (Solution 2)."""

import math

import pytest

from evo.rules import Rule, heading_update, is_closing, reback

LIM = math.pi / 3 * 0.2  # phi * tau of Scenario 1


def test_clear_keeps_heading():
    """v_A outside EAVO: keep o_A."""
    assert heading_update(0.3, False, -1.0, LIM) == (0.3, Rule.CLEAR)


@pytest.mark.parametrize(
    ("delta", "expect_turn", "rule"),
    [
        (0.0, LIM / 2, Rule.NUDGE),
        (LIM / 4, LIM / 2, Rule.NUDGE),
        (LIM / 2, LIM / 2, Rule.NUDGE),
        (0.75 * LIM, 0.75 * LIM, Rule.TO_EDGE),
        (LIM, LIM, Rule.TO_EDGE),
        (1.01 * LIM, LIM, Rule.MAX_TURN),
        (2.0, LIM, Rule.MAX_TURN),
    ],
)
def test_three_cases(delta, expect_turn, rule):
    """In EAVO, with o_EAVO delta clockwise of o_A: nudge phi*tau/2, turn onto the edge, or turn
    phi*tau at the limit; always clockwise (heading decreases)."""
    h0 = 0.1
    h, r = heading_update(h0, True, h0 - delta, LIM)
    assert r is rule
    assert h == pytest.approx(h0 - expect_turn, abs=1e-12)


def test_no_exit_turns_at_the_limit():
    """No clockwise exit (None): turn at the limit."""
    assert heading_update(0.0, True, None, LIM) == (pytest.approx(-LIM), Rule.MAX_TURN)


def test_heading_update_wraps():
    """Headings stay in [-pi, pi) across the wrap."""
    h, _ = heading_update(-math.pi + 0.05, True, -math.pi + 0.05 - 0.15, LIM)
    assert -math.pi <= h < math.pi
    assert h == pytest.approx(math.pi - 0.1, abs=1e-12)  # -pi - 0.1 wrapped


def test_reback_reaches_goal_within_limit():
    """Separating with the goal within phi*tau: o_A := o_goal."""
    assert reback(-0.1, 0.05, LIM) == (pytest.approx(0.05), Rule.REBACK)


def test_reback_limited_turn_toward_goal():
    """Goal further than phi*tau: turn phi*tau toward it (counter-clockwise here)."""
    assert reback(-0.5, 0.3, LIM) == (pytest.approx(-0.5 + LIM), Rule.REBACK)
    assert reback(0.5, -0.3, LIM) == (pytest.approx(0.5 - LIM), Rule.REBACK)


def test_reback_on_course():
    """Already on the goal heading: nothing to do."""
    assert reback(0.2, 0.2, LIM) == (0.2, Rule.ON_COURSE)


def test_closing():
    """d_v(i) > d_v(i+1): head-on is closing, after passing it is separating."""
    assert is_closing((100.0, 0.0), (-40.0, 0.0), 0.2)
    assert not is_closing((-10.0, 5.0), (-40.0, 0.0), 0.2)


def test_bad_inputs():
    """NaN headings and non-positive limits are refused by name."""
    with pytest.raises(ValueError, match="heading_rad"):
        heading_update(math.nan, True, 0.0, LIM)
    with pytest.raises(ValueError, match="max_turn_rad"):
        reback(0.0, 1.0, 0.0)
