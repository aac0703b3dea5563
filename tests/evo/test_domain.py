"""Paper Section 3.4: custom elliptic domain sizing for a head-on pair."""

import math

import pytest

from evo.domain import Ellipse, de_endpoint_error_m, size_head_on


@pytest.mark.parametrize(
    ("sep_m", "phi", "a_m", "b_m"),
    [(500.0, math.pi / 3, 39.20, 26.13), (200.0, math.pi / 2, 23.47, 15.64)],
    ids=["scenario-1", "scenario-2"],
)
def test_paper_table2_sizes(sep_m, phi, a_m, b_m):
    """The notes' reading of Section 3.4 reproduces Table 2's sizes to 0.05 m."""
    d = size_head_on(sep_m, 20.0, 0.2, phi)
    assert d.a_m == pytest.approx(a_m, abs=0.05)
    assert d.b_m == pytest.approx(b_m, abs=0.05)


def test_head_on_takes_the_tie_break():
    """Head-on, l_v falls to ~0 at the end of the range, so a = 1.5 b exactly."""
    d = size_head_on(500.0, 20.0, 0.2, math.pi / 3)
    assert d.a_m == pytest.approx(1.5 * d.b_m, rel=1e-12)


def test_include_de_adds_the_endpoint_error():
    """The optional 2*d_e term widens d_b by 2*d_e, so b grows by d_e (about 0.2 m here)."""
    base = size_head_on(500.0, 20.0, 0.2, math.pi / 3)
    with_de = size_head_on(500.0, 20.0, 0.2, math.pi / 3, include_de=True)
    de = de_endpoint_error_m(20.0, 0.2, math.pi / 3)
    assert de == pytest.approx(0.2094, abs=1e-3)
    assert with_de.b_m - base.b_m == pytest.approx(de, rel=1e-9)


def test_size_grows_with_separation():
    """A larger initial gap gives a larger domain (b ~ d0 sin(phi tau / 2) / 2)."""
    sizes = [size_head_on(d0, 20.0, 0.2, math.pi / 3).b_m for d0 in (200, 300, 400, 500)]
    assert sizes == sorted(sizes)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(separation_m=0.0), "separation_m"),
        (dict(separation_m=math.nan), "separation_m"),
        (dict(speed_m_s=-1.0), "speed_m_s"),
        (dict(tau_s=0.0), "tau_s"),
        (dict(turn_rate_rad_s=0.0), "turn_rate_rad_s"),
        (dict(turn_rate_rad_s=math.inf), "turn_rate_rad_s"),
        (dict(turn_rate_rad_s=20.0), "turn_rate_rad_s"),  # reaches pi/2 in under one step
        (dict(separation_m=5.0), "separation_m"),  # vehicles would already have crossed
    ],
)
def test_invalid_geometry_names_the_argument(kwargs, name):
    """Non-positive, non-finite or impossible inputs raise ValueError naming the argument."""
    args = dict(separation_m=500.0, speed_m_s=20.0, tau_s=0.2, turn_rate_rad_s=math.pi / 3)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        size_head_on(**args)


def test_ellipse_validates_and_transforms():
    """Ellipse refuses non-positive axes; swapped and floored do what they say."""
    with pytest.raises(ValueError, match="b_m"):
        Ellipse(1.0, 0.0)
    with pytest.raises(ValueError, match="a_m"):
        Ellipse(math.nan, 1.0)
    e = Ellipse(3.0, 1.0)
    assert e.swapped() == Ellipse(1.0, 3.0)
    assert e.floored(Ellipse(2.0, 2.0)) == Ellipse(3.0, 2.0)
    assert Ellipse.circle(2.0).area_m2 == pytest.approx(4 * math.pi)
