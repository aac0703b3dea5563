"""The side of the first avoiding decision: right for a head-on and for traffic on the right,
whatever a few degrees of heading jitter at detection say (issue 11: against SITL an own
course of 359.924 instead of 0.000 degrees turned 3 of 5 head-ons and both right-crossings
left, because the first decision broke the tie with no preference and no hysteresis)."""

import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st

from evo.decision import Aircraft, Config, Memory, Snapshot, decide
from evo.domain import Ellipse

#: As the daemon configures evo by default (companion/planner.py, companion/config.py).
CFG = Config(turn_rate_rad_s=math.radians(30.0), tau_s=0.2, horizon_s=60.0,
             side_hysteresis_rad=math.radians(45.0), speed_options_m_s=(10.0,))
DOM = Ellipse(30.0, 15.0)
NORTH = math.pi / 2  # paper frame: headings CCW from +x (east)

jitter = st.floats(-5.0, 5.0, allow_nan=False)
ranges = st.floats(250.0, 600.0)
speeds = st.floats(5.0, 12.0)
inflation = st.sampled_from([0.0, 30.0])


def _first_side(own_heading, intruder):
    own = Aircraft(0.0, 0.0, own_heading, 8.0, DOM, id="own")
    dec = decide(Snapshot(own, (intruder,), 0.0, 10_000.0), Memory(), CFG)
    assume(dec.rule in ("avoid", "avoid-max-turn"))  # a grazing course may need no turn
    return dec.side, dec.heading_rad - own_heading


@settings(max_examples=60, deadline=None)
@given(jitter, ranges, speeds, inflation)
def test_head_on_turns_right_whatever_the_jitter(jit_deg, rng_m, b_speed, infl):
    """Own north with its course off by up to 5 degrees, B straight ahead flying south."""
    b = Aircraft(0.0, rng_m, -NORTH, b_speed, DOM, id="B", inflation_m=infl)
    side, turn = _first_side(NORTH + math.radians(jit_deg), b)
    assert side == -1 and turn < 0.0


@settings(max_examples=60, deadline=None)
@given(jitter, ranges, speeds, inflation)
def test_crossing_from_the_right_turns_right_whatever_the_jitter(jit_deg, rng_m, b_speed, infl):
    """Own north, B from the right (east) flying west on a collision course at 90 degrees:
    the give-way turn is right, behind B (a left turn ends beside B on its course)."""
    t_s = rng_m / 8.0
    b = Aircraft(b_speed * t_s, 8.0 * t_s, math.pi, b_speed, DOM, id="B", inflation_m=infl)
    side, turn = _first_side(NORTH + math.radians(jit_deg), b)
    assert side == -1 and turn < 0.0
