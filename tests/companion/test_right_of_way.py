"""Right-of-way policy: each rule of the air, priority classes, and the last-resort yield."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.errors import ConfigError
from companion.geo import course_deg_to_heading_rad
from companion.right_of_way import (
    Party,
    RightOfWay,
    RightOfWayConfig,
    Rule,
    classify,
    parse_priorities,
    right_of_way,
)

CFG = RightOfWayConfig()


def uav(x_m: float, y_m: float, course_deg: float, speed_m_s: float = 15.0, **ident) -> Party:
    """A drone at (x east, y north) flying a compass course."""
    return Party(x_m, y_m, course_deg_to_heading_rad(course_deg), speed_m_s,
                 emitter_type=ident.pop("emitter_type", 14), **ident)


OWN = uav(0, 0, 0)  # flying north


@pytest.mark.parametrize("squawk", [7500, 7600, 7700])
def test_emergency_squawk_has_right_of_way(squawk: int) -> None:
    """A drone squawking 7500/7600/7700 has the right of way even where geometry would give it
    to us (it is on our left)."""
    other = uav(-500, 500, 90, squawk=squawk)
    r = right_of_way(OWN, other, CFG)
    assert r == RightOfWay(True, Rule.EMERGENCY.value, r.reason, False)


def test_emergency_flag_has_right_of_way() -> None:
    """An explicit emergency status has the right of way."""
    assert right_of_way(OWN, uav(-500, 500, 90, emergency=True), CFG).rule == "emergency"


@pytest.mark.parametrize("emitter", [1, 2, 3, 5, 7, 9, 12])
def test_manned_traffic_has_right_of_way(emitter: int) -> None:
    """Every non-UAV emitter (light, small, large, heavy, rotorcraft, glider, ultralight) has
    the right of way over the drone, even from our left."""
    r = right_of_way(OWN, uav(-500, 500, 90, emitter_type=emitter), CFG)
    assert r.own_yields and r.rule == Rule.MANNED.value and not r.last_resort


def test_unknown_emitter_counts_as_manned_unless_configured() -> None:
    """Emitter NO_INFO (0) or unknown (None) is treated as manned by default; with
    unknown_is_manned False it falls through to the geometric rules."""
    for emitter in (0, None):
        other = Party(-500, 500, 0.0, 15.0, emitter_type=emitter)
        assert right_of_way(OWN, other, CFG).rule == "manned"
        relaxed = RightOfWayConfig(unknown_is_manned=False)
        assert right_of_way(OWN, other, relaxed).rule == "converging-stand-on"


def test_head_on_both_turn_right() -> None:
    """Opposite headings within head_on_deg, each ahead of the other: both yield by turning
    right, from either side's point of view."""
    own, other = uav(0, 0, 0), uav(20, 1000, 185)
    for a, b in ((own, other), (other, own)):
        r = right_of_way(a, b, CFG)
        assert r.own_yields and r.rule == "head-on" and r.turn_right


def test_head_on_angle_is_configurable() -> None:
    """Twenty degrees off reciprocal is not head-on at 15 deg, but is at 25 deg."""
    other = uav(0, 1000, 200)
    assert classify(OWN, other, CFG)[0] is not Rule.HEAD_ON
    assert classify(OWN, other, RightOfWayConfig(head_on_deg=25))[0] is Rule.HEAD_ON


def test_converging_the_one_with_the_other_on_its_right_yields() -> None:
    """Crossing: the other is ahead on our right flying west, so we give way and it stands on;
    exactly one of the two yields."""
    own, other = uav(0, 0, 0), uav(500, 500, 270)
    mine, theirs = right_of_way(own, other, CFG), right_of_way(other, own, CFG)
    assert mine.own_yields and mine.rule == "converging-give-way" and not mine.turn_right
    assert not theirs.own_yields and theirs.rule == "converging-stand-on"


def test_each_on_the_others_left_the_one_pointing_at_the_other_yields() -> None:
    """We fly north; the other comes east at us from just abaft our left beam (outside the
    overtaking sector). Each has the other on its left, so the plain rule gives no one; the
    other, which has us nearly dead ahead, yields and we stand on."""
    own, other = uav(0, 0, 0, 10.0), uav(-60, -1, 90, 10.0)
    assert right_of_way(other, own, CFG).rule == "converging-give-way"
    assert right_of_way(own, other, CFG).rule == "converging-stand-on"


def test_overtaker_yields_and_overtaken_holds() -> None:
    """Same course, we are behind and faster: we overtake and yield; the other holds."""
    own, other = uav(0, 0, 0, 20.0), uav(0, 300, 0, 10.0)
    assert right_of_way(own, other, CFG).rule == "overtaking"
    assert right_of_way(own, other, CFG).own_yields
    r = right_of_way(other, own, CFG)
    assert not r.own_yields and r.rule == "overtaken"


@pytest.mark.parametrize("off_tail_deg, overtaking", [(0, True), (60, True), (69, True),
                                                     (75, False), (85, False)])
def test_overtaking_sector_is_70_deg_off_the_tail(off_tail_deg: float, overtaking: bool) -> None:
    """Approaching from within 70 deg of the other's tail is overtaking; from farther round it is
    converging. The other flies north from the origin; we come at it from that angle."""
    other = uav(0, 0, 0, 5.0)
    bearing = math.radians(-90 - off_tail_deg)  # paper frame: south is -90 deg
    x, y = 300 * math.cos(bearing), 300 * math.sin(bearing)
    own = Party(x, y, math.atan2(-y, -x), 20.0, emitter_type=14)
    rule, _ = classify(own, other, CFG)
    assert (rule is Rule.OVERTAKING) is overtaking


def test_being_behind_but_slower_is_not_overtaking() -> None:
    """Behind the other but falling back (not closing): not overtaking."""
    assert classify(uav(0, 0, 0, 5.0), uav(0, 300, 0, 10.0), CFG)[0] is not Rule.OVERTAKING


@pytest.mark.parametrize("other", [uav(300, 300, 0, 0.0),
                                   Party(300, 300, 0.0, 12.0, emitter_type=14,
                                         velocity_known=False)])
def test_stationary_or_unknown_velocity_other_means_we_yield(other: Party) -> None:
    """A hovering drone, or one whose velocity is unknown, cannot be relied on to give way."""
    r = right_of_way(OWN, other, CFG)
    assert r.own_yields and r.rule == "stationary"


def test_priority_class_outranks_geometry() -> None:
    """The paper's example: a delivery flight (DLV, priority 2) outranks a returning one (RTB,
    1) even when geometry says the delivery flight should give way."""
    cfg = RightOfWayConfig(priorities=parse_priorities({"callsign:DLV": 2, "callsign:rtb": 1}))
    delivery, returning = uav(0, 0, 0, callsign="DLV42"), uav(500, 500, 270, callsign="RTB7")
    assert classify(delivery, returning, cfg)[0] is Rule.CONVERGING_GIVE_WAY
    r = right_of_way(delivery, returning, cfg)
    assert not r.own_yields and r.rule == "priority-stand-on"
    r = right_of_way(returning, delivery, cfg)
    assert r.own_yields and r.rule == "priority-yield"


def test_priority_by_sysid_and_icao_and_own_override() -> None:
    """Classes match sysid and ICAO too; own_priority overrides the own-ship's identity."""
    classes = parse_priorities({"sysid:12": 5, "icao:A1B2C3": 4})
    by_sysid = uav(-500, 500, 90, sysid=12)
    by_icao = uav(-500, 500, 90, icao=0xA1B2C3)
    assert right_of_way(OWN, by_sysid, RightOfWayConfig(priorities=classes)).rule == \
        "priority-yield"
    assert right_of_way(OWN, by_icao, RightOfWayConfig(priorities=classes)).rule == \
        "priority-yield"
    top = RightOfWayConfig(priorities=classes, own_priority=9)
    assert right_of_way(OWN, by_sysid, top).rule == "priority-stand-on"


@pytest.mark.parametrize("table, key", [({"colour:red": 1}, "right_of_way.priority.colour:red"),
                                        ({"sysid:x": 1}, "right_of_way.priority.sysid:x"),
                                        ({"icao:zz": 1}, "right_of_way.priority.icao:zz"),
                                        ({"callsign:": 1}, "right_of_way.priority.callsign:"),
                                        ({"sysid:3": True}, "right_of_way.priority.sysid:3")])
def test_bad_priority_entries_name_the_key(table: dict, key: str) -> None:
    """A malformed priority entry raises ConfigError naming it."""
    with pytest.raises(ConfigError) as err:
        parse_priorities(table)
    assert err.value.key == key


# ---------------------------------------------------------------- stand-on and last resort

STAND_ON_OTHER = uav(-500, 500, 90)  # ahead on our left, flying east: we are on its right


def test_stand_on_holds_while_time_remains() -> None:
    """With the right of way and time to spare, own-ship holds course (and says it watches)."""
    r = right_of_way(OWN, STAND_ON_OTHER, CFG, time_to_intrusion_s=20.0)
    assert not r.own_yields and not r.last_resort and "watching" in r.reason


def test_last_resort_yield_when_other_does_not_give_way() -> None:
    """Below last_resort_time_s with the other not manoeuvring, own-ship yields anyway, flagged
    last_resort, keeping the rule that gave it the right of way."""
    r = right_of_way(OWN, STAND_ON_OTHER, CFG, time_to_intrusion_s=5.0)
    assert r.own_yields and r.last_resort and r.rule == "converging-stand-on"


def test_last_resort_by_range() -> None:
    """Inside last_resort_range_m the same last-resort yield happens whatever the time."""
    close = uav(-30, 30, 90)
    r = right_of_way(OWN, close, CFG, time_to_intrusion_s=30.0)
    assert r.own_yields and r.last_resort


def test_manoeuvring_other_is_trusted_until_the_hard_floor() -> None:
    """If the other is seen giving way, own-ship keeps holding below last_resort_time_s, but
    yields below hard_floor_time_s whatever the other does."""
    r = right_of_way(OWN, STAND_ON_OTHER, CFG, time_to_intrusion_s=5.0, other_manoeuvring=True)
    assert not r.own_yields
    r = right_of_way(OWN, STAND_ON_OTHER, CFG, time_to_intrusion_s=2.0, other_manoeuvring=True)
    assert r.own_yields and r.last_resort


def test_last_resort_applies_to_overtaken_and_priority_stand_on() -> None:
    """Every stand-on outcome (overtaken, higher priority) has the same last-resort yield."""
    overtaker = uav(0, -200, 0, 25.0)
    assert right_of_way(uav(0, 0, 0, 10.0), overtaker, CFG, time_to_intrusion_s=4.0).last_resort
    cfg = RightOfWayConfig(own_priority=3)
    assert right_of_way(OWN, uav(500, 500, 270), cfg, time_to_intrusion_s=4.0).last_resort


def test_yielding_outcomes_are_never_last_resort() -> None:
    """When the rules already make own-ship yield, last_resort stays False."""
    r = right_of_way(OWN, uav(500, 500, 270), CFG, time_to_intrusion_s=1.0)
    assert r.own_yields and not r.last_resort


@pytest.mark.parametrize("kwargs, key", [(dict(head_on_deg=100), "right_of_way.head_on_deg"),
                                         (dict(overtaking_deg=float("nan")),
                                          "right_of_way.overtaking_deg"),
                                         (dict(last_resort_time_s=-1),
                                          "right_of_way.last_resort_time_s"),
                                         (dict(hard_floor_time_s=9.0),
                                          "right_of_way.hard_floor_time_s")])
def test_config_refuses_bad_values(kwargs: dict, key: str) -> None:
    """Bad right-of-way settings raise ConfigError naming the key."""
    with pytest.raises(ConfigError) as err:
        RightOfWayConfig(**kwargs)
    assert err.value.key == key


# ---------------------------------------------------------------- properties

coord = st.floats(-5000, 5000, allow_nan=False)
course = st.floats(0, 360, allow_nan=False, exclude_max=True)
speed = st.floats(1.0, 40.0)


@settings(max_examples=400, deadline=None)
@given(x=coord, y=coord, c1=course, c2=course, s1=speed, s2=speed,
       tti=st.floats(0, 100) | st.just(math.inf))
def test_two_equal_drones_closing_never_both_stand_on(x, y, c1, c2, s1, s2, tti) -> None:
    """For two drones of equal priority that are closing, at least one of them yields: the
    rules never leave both holding course."""
    a, b = uav(0, 0, c1, s1), uav(x, y, c2, s2)
    if math.hypot(x, y) < 1.0:
        return
    dvx = b.speed_m_s * math.cos(b.heading_rad) - a.speed_m_s * math.cos(a.heading_rad)
    dvy = b.speed_m_s * math.sin(b.heading_rad) - a.speed_m_s * math.sin(a.heading_rad)
    if x * dvx + y * dvy >= 0:
        return
    ra = right_of_way(a, b, CFG, time_to_intrusion_s=tti)
    rb = right_of_way(b, a, CFG, time_to_intrusion_s=tti)
    assert ra.own_yields or rb.own_yields, (ra, rb)


@settings(max_examples=300, deadline=None)
@given(x=coord, y=coord, c=course, s=st.floats(0, 400), emitter=st.integers(0, 19) | st.none(),
       squawk=st.integers(0, 7777) | st.none(), tti=st.floats(0, 1e6) | st.just(math.inf))
def test_any_geometry_gives_a_named_rule_and_manned_always_wins(x, y, c, s, emitter, squawk,
                                                                tti) -> None:
    """Any finite input gives a rule from Rule; manned or emergency traffic always makes
    own-ship yield."""
    other = Party(x, y, course_deg_to_heading_rad(c), s, emitter_type=emitter, squawk=squawk)
    r = right_of_way(OWN, other, CFG, time_to_intrusion_s=tti)
    assert r.rule in {m.value for m in Rule}
    if emitter != 14 or squawk in (7500, 7600, 7700):
        assert r.own_yields
