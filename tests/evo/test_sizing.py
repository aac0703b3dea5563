"""General domain sizing: reduces to the paper's head-on closed form, invariant, honest."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evo.domain import Ellipse, size_head_on
from evo.sizing import Mover, size_encounter


@pytest.mark.parametrize("d0,phi", [(500.0, math.pi / 3), (200.0, math.pi / 2),
                                    (100.0, math.pi / 2), (80.0, math.pi / 2)])
def test_head_on_reduces_to_the_paper_within_5_cm(d0, phi):
    """Head-on, the numerical sizing equals size_head_on (paper Section 3.4) within 0.05 m."""
    got = size_encounter(Mover(0, 0, 0, 20, phi), Mover(d0, 0, math.pi, 20, phi), 0.2).domain
    ref = size_head_on(d0, 20.0, 0.2, phi)
    assert got.a_m == pytest.approx(ref.a_m, abs=0.05)
    assert got.b_m == pytest.approx(ref.b_m, abs=0.05)


@settings(max_examples=30, deadline=None)
@given(phi=st.floats(-math.pi, math.pi), dx=st.floats(-500, 500), dy=st.floats(-500, 500),
       rel=st.floats(-math.pi, math.pi), d0=st.floats(100, 600))
def test_sizing_is_invariant_under_rotation_and_translation(phi, dx, dy, rel, d0):
    """Moving and turning the whole encounter does not change the domain."""
    own, intr = Mover(0, 0, 0, 20, 1.0), Mover(d0, 30.0, rel, 15, 1.2)
    c, s = math.cos(phi), math.sin(phi)
    own2 = Mover(dx, dy, phi, 20, 1.0)
    intr2 = Mover(dx + c * d0 - s * 30.0, dy + s * d0 + c * 30.0, rel + phi, 15, 1.2)
    a = size_encounter(own, intr, 0.2).domain
    b = size_encounter(own2, intr2, 0.2).domain
    assert a.a_m == pytest.approx(b.a_m, rel=1e-9, abs=1e-9)
    assert a.b_m == pytest.approx(b.b_m, rel=1e-9, abs=1e-9)


def test_crossing_tracks_never_give_a_domain_longer_than_1_5_b():
    """For crossing geometries a is capped at 1.5 b (the only ratio the paper realises)."""
    for ang in (45, 90, 135):
        h = math.radians(ang)
        intr = Mover(300 - 300 * math.cos(h), -300 * math.sin(h), h, 20, math.pi / 3)
        dom = size_encounter(Mover(0, 0, 0, 20, math.pi / 3), intr, 0.2).domain
        assert dom.a_m <= 1.5 * dom.b_m + 1e-9


def test_degenerate_crossing_falls_back_to_the_floor_and_says_so():
    """A 90-degree crossing barely separates across A's track: the floor takes over, flagged."""
    intr = Mover(300, -300, math.pi / 2, 20, math.pi / 3)
    sized = size_encounter(Mover(0, 0, 0, 20, math.pi / 3), intr, 0.2, floor=Ellipse(20, 10))
    assert sized.degenerate and sized.domain.b_m == 10.0 and sized.domain.a_m >= 20.0


def test_bad_sizing_input_raises_naming_the_argument():
    """Non-positive speed or turn rate, NaN positions are caller bugs."""
    with pytest.raises(ValueError, match="speed_m_s"):
        Mover(0, 0, 0, 0.0, 1.0)
    with pytest.raises(ValueError, match="turn_rate_rad_s"):
        Mover(0, 0, 0, 10.0, -1.0)
    with pytest.raises(ValueError, match="x_m"):
        Mover(math.nan, 0, 0, 10.0, 1.0)
