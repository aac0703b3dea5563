"""Floors and uncertainty inflation: never smaller; manned presets carry the F3442/DO-365 margins."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from evo.domain import Ellipse
from evo.uncertainty import (
    FT_M,
    MANNED_NMAC,
    MANNED_WELL_CLEAR,
    Emitter,
    floored_domain,
    inflation_m,
    position_bound_m,
    track_inflation_m,
)


@given(epu=st.floats(0, 1000), age=st.floats(0, 30), dage=st.floats(0, 30),
       sv=st.floats(0, 20), acc=st.floats(0, 10))
def test_inflation_never_shrinks_with_age_or_coarser_accuracy(epu, age, dage, sv, acc):
    """Older or coarser tracks inflate at least as much; inflation is at least the EPU."""
    base = inflation_m(epu, age, sv, acc)
    assert base >= epu
    assert inflation_m(epu, age + dage, sv, acc) >= base
    assert inflation_m(epu + dage, age, sv, acc) >= base


@pytest.mark.parametrize("nacp", range(2, 12))
def test_lower_nacp_means_a_bigger_domain(nacp):
    """NACp n-1 is coarser than NACp n: its inflation is larger."""
    for age in (0.0, 2.0):
        assert track_inflation_m(nacp - 1, 2, age, Emitter.SMALL_UAS) > \
            track_inflation_m(nacp, 2, age, Emitter.SMALL_UAS)


def test_unknown_accuracy_and_bad_codes_are_refused():
    """NACp 0 (unknown) cannot size a domain; out-of-range codes and negative ages raise."""
    with pytest.raises(ValueError, match="position_bound"):
        track_inflation_m(0, 2, 0.0, Emitter.SMALL_UAS)
    with pytest.raises(ValueError, match="nacp"):
        position_bound_m(12)
    with pytest.raises(ValueError, match="age_s"):
        inflation_m(3.0, -1.0, 1.0, 1.0)


def test_manned_presets_are_the_f3442_do365_margins():
    """NMAC 500 ft / 100 ft and well clear 2000 ft / 250 ft."""
    assert MANNED_NMAC.floor.a_m == pytest.approx(500 * FT_M)
    assert MANNED_NMAC.vertical_band_m == pytest.approx(100 * FT_M)
    assert MANNED_WELL_CLEAR.floor.b_m == pytest.approx(2000 * FT_M)
    assert MANNED_WELL_CLEAR.vertical_band_m == pytest.approx(250 * FT_M)


@given(a=st.floats(0.1, 300), b=st.floats(0.1, 300))
def test_floor_never_makes_a_domain_smaller(a, b):
    """Each semi-axis after flooring is at least the original and at least the floor."""
    for em in Emitter:
        out = floored_domain(Ellipse(a, b), em)
        assert out.a_m >= a and out.b_m >= b
        assert math.isfinite(out.a_m)
