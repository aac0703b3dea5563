"""Track table: own-ship and traffic from real MAVLink bytes (packed, then parsed back)."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

from companion.errors import ConfigError
from companion.geo import Origin
from companion.tracks import (
    AltitudeType,
    Source,
    TrackConfig,
    TrackTable,
    isa_pressure_altitude_m,
)
from evo.decision import Aircraft
from evo.domain import Ellipse
from evo.uncertainty import FT_M

HOME = Origin(47.397742, 8.545594, 488.0)
ALL_FLAGS = (M.ADSB_FLAGS_VALID_COORDS | M.ADSB_FLAGS_VALID_ALTITUDE | M.ADSB_FLAGS_VALID_HEADING
             | M.ADSB_FLAGS_VALID_VELOCITY | M.ADSB_FLAGS_VALID_CALLSIGN
             | M.ADSB_FLAGS_VALID_SQUAWK | M.ADSB_FLAGS_VERTICAL_VELOCITY_VALID)


def wire(msg: M.MAVLink_message, sysid: int = 1, compid: int = 1) -> M.MAVLink_message:
    """Pack ``msg`` as MAVLink2 bytes from (sysid, compid) and parse it back."""
    buf = msg.pack(M.MAVLink(None, srcSystem=sysid, srcComponent=compid))
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    out = parser.parse_buffer(buf)
    assert out is not None and len(out) == 1
    return out[0]


def at(east_m: float, north_m: float, up_m: float = 0.0) -> tuple[int, int, int]:
    """(lat degE7, lon degE7, alt mm AMSL) of a point in HOME's local plane."""
    lat, lon, alt = HOME.to_geodetic(east_m, north_m, up_m)
    return round(lat * 1e7), round(lon * 1e7), round(alt * 1000)


def own_fix(east_m: float = 0.0, north_m: float = 0.0, up_m: float = 0.0, vn: int = 0,
            ve: int = 0, vd: int = 0, boot_ms: int = 1000, hdg: int = 65535,
            sysid: int = 1) -> M.MAVLink_message:
    lat, lon, alt = at(east_m, north_m, up_m)
    return wire(M.MAVLink_global_position_int_message(boot_ms, lat, lon, alt, int(up_m * 1000),
                                                      vn, ve, vd, hdg), sysid=sysid)


def adsb(icao: int = 0xA1B2C3, east_m: float = 500.0, north_m: float = 0.0, up_m: float = 0.0,
         course_cdeg: int = 27000, speed_cm_s: int = 2000, climb_cm_s: int = 0,
         flags: int = ALL_FLAGS, tslc: int = 0, emitter: int = 14, alt_type: int = 1,
         callsign: bytes = b"DLV123", squawk: int = 1200, **override: int) -> M.MAVLink_message:
    lat, lon, alt = (0, 0, round(HOME.alt_m * 1000)) if {"lat", "lon"} <= set(override) else at(
        east_m, north_m, up_m)
    fields = dict(ICAO_address=icao, lat=lat, lon=lon, altitude_type=alt_type, altitude=alt,
                  heading=course_cdeg, hor_velocity=speed_cm_s, ver_velocity=climb_cm_s,
                  callsign=callsign, emitter_type=emitter, tslc=tslc, flags=flags, squawk=squawk)
    fields.update(override)
    return wire(M.MAVLink_adsb_vehicle_message(**fields), sysid=200, compid=156)


def table(**cfg: object) -> TrackTable:
    t = TrackTable(TrackConfig(**cfg))  # type: ignore[arg-type]
    t.on_message(own_fix(), 0.0)
    return t


# ---------------------------------------------------------------- own-ship

def test_own_ship_sets_origin_and_maps_ned_velocity_to_enu() -> None:
    """The first own fix is the origin (0, 0, 0); vx north / vy east / vz down become east,
    north, up m/s, and the heading is the course over ground in the paper frame."""
    t = TrackTable()
    t.on_message(own_fix(vn=300, ve=400, vd=-100), 5.0)
    own = t.snapshot(5.0).own
    assert own is not None and own.valid
    assert (own.x_m, own.y_m, own.z_m) == pytest.approx((0.0, 0.0, 0.0), abs=0.05)
    assert (own.east_m_s, own.north_m_s, own.climb_m_s) == pytest.approx((4.0, 3.0, 1.0))
    assert own.speed_m_s == pytest.approx(5.0)
    assert own.heading_rad == pytest.approx(math.atan2(3.0, 4.0))


def test_own_ship_projected_to_decision_time() -> None:
    """Own-ship is dead-reckoned at constant velocity from its fix to the snapshot time."""
    t = TrackTable()
    t.on_message(own_fix(ve=1000), 1.0)
    own = t.snapshot(2.5).own
    assert own is not None
    assert own.x_m == pytest.approx(15.0, abs=0.05) and own.age_s == pytest.approx(1.5)


def test_own_ship_heading_falls_back_to_hdg_then_attitude_when_hovering() -> None:
    """Hovering (no ground speed): heading comes from GLOBAL_POSITION_INT hdg, else ATTITUDE
    yaw (NED, clockwise from north) converted to the paper frame."""
    t = TrackTable()
    t.on_message(own_fix(hdg=9000), 0.0)  # course east
    own = t.snapshot(0.0).own
    assert own is not None and own.heading_rad == pytest.approx(0.0, abs=1e-9)
    t2 = TrackTable()
    t2.on_message(own_fix(), 0.0)
    t2.on_message(wire(M.MAVLink_attitude_message(1, 0, 0, math.pi, 0, 0, 0)), 0.0)
    own2 = t2.snapshot(0.0).own
    assert own2 is not None and abs(own2.heading_rad) == pytest.approx(math.pi / 2)


def test_own_messages_only_from_the_autopilot_component() -> None:
    """GLOBAL_POSITION_INT from another component of our own system is neither own-ship nor
    traffic (a camera or the companion itself)."""
    t = TrackTable()
    lat, lon, alt = at(0, 0)
    t.on_message(wire(M.MAVLink_global_position_int_message(1, lat, lon, alt, 0, 0, 0, 0, 0),
                      sysid=1, compid=154), 0.0)
    snap = t.snapshot(0.0)
    assert snap.own is None and len(t) == 0


def test_heartbeat_vfr_hud_and_repr_show_state() -> None:
    """HEARTBEAT armed bit, modes, type and autopilot are kept; VFR_HUD groundspeed/heading; the
    repr shows the number of tracks, own-ship validity and heartbeat age."""
    t = TrackTable()
    assert "own=invalid(no_position)" in repr(t) and "heartbeat_age=never" in repr(t)
    t.on_message(wire(M.MAVLink_heartbeat_message(2, 12, 128 | 1, 393216, 4, 3)), 1.0)
    t.on_message(wire(M.MAVLink_vfr_hud_message(10.0, 9.5, 270, 50, 500.0, 0.0)), 1.0)
    t.on_message(own_fix(), 1.5)
    t.on_message(adsb(), 2.0)
    o = t.own
    assert o.armed and o.custom_mode == 393216 and o.mav_type == 2 and o.autopilot == 12
    assert o.groundspeed_m_s == pytest.approx(9.5) and o.hud_heading_deg == 270
    r = repr(t)
    assert "tracks=1/" in r and "own=valid" in r and "heartbeat_age=1.0s" in r


@pytest.mark.parametrize("fix_type, valid", [(0, False), (1, False), (2, False), (3, True),
                                             (6, True)])
def test_gps_fix_type_below_3_makes_own_ship_invalid(fix_type: int, valid: bool) -> None:
    """GPS_RAW_INT fix_type < 3 (no 3-D fix) marks the own-ship invalid ("no_gps_fix")."""
    t = table()
    t.on_message(wire(M.MAVLink_gps_raw_int_message(0, fix_type, 0, 0, 0, 0, 0, 0, 0, 0)), 0.5)
    own = t.snapshot(0.5).own
    assert own is not None and own.valid is valid
    assert own.invalid_reason == (None if valid else "no_gps_fix")


def test_own_ship_without_fix_does_not_set_origin() -> None:
    """While GPS_RAW_INT reports no fix, no origin is taken (so the plane is not anchored on a
    bad position) and the snapshot has no own-ship."""
    t = TrackTable()
    t.on_message(wire(M.MAVLink_gps_raw_int_message(0, 1, 0, 0, 0, 0, 0, 0, 0, 0)), 0.0)
    t.on_message(own_fix(), 0.1)
    assert t.origin is None and t.snapshot(0.1).own is None


def test_own_ship_goes_stale() -> None:
    """An own-ship fix older than own_max_age_s is invalid ("stale_position")."""
    t = table(own_max_age_s=2.0)
    assert t.snapshot(1.9).own.valid  # type: ignore[union-attr]
    own = t.snapshot(2.1).own
    assert own is not None and not own.valid and own.invalid_reason == "stale_position"


def test_no_snapshot_tracks_before_own_fix() -> None:
    """Traffic heard before the first own fix is kept but cannot be placed: the snapshot has
    no own-ship, no tracks and counts them as pending."""
    t = TrackTable()
    t.on_message(adsb(), 0.0)
    snap = t.snapshot(0.0)
    assert snap.own is None and snap.tracks == () and snap.pending == 1


# ---------------------------------------------------------------- ADS-B ingest

def test_adsb_track_position_velocity_and_identity() -> None:
    """A fully valid ADSB_VEHICLE becomes a track at its local position, with ENU velocity from
    course and speed, climb, callsign, squawk, emitter and altitude type; id is the ICAO hex."""
    t = table()
    t.on_message(adsb(east_m=500, north_m=200, up_m=30, course_cdeg=18000, speed_cm_s=1500,
                      climb_cm_s=-250), 1.0)
    (tr,) = t.snapshot(1.0).tracks
    assert tr.id == "A1B2C3" and tr.icao == 0xA1B2C3 and tr.source is Source.ADSB
    assert (tr.x_m, tr.y_m, tr.z_m) == pytest.approx((500, 200, 30), abs=0.2)
    assert (tr.east_m_s, tr.north_m_s, tr.up_m_s) == pytest.approx((0.0, -15.0, -2.5), abs=1e-9)
    assert tr.heading_rad == pytest.approx(-math.pi / 2)
    assert tr.callsign == "DLV123" and tr.squawk == 1200 and tr.emitter_type == 14
    assert tr.altitude_type is AltitudeType.GEOMETRIC and tr.velocity_known


def test_missing_coords_flag_rejects_the_report() -> None:
    """Without VALID_COORDS the report is refused ("no_coords") and nothing is stored."""
    t = table()
    t.on_message(adsb(flags=ALL_FLAGS & ~M.ADSB_FLAGS_VALID_COORDS), 1.0)
    assert len(t) == 0 and t.rejects.counter["no_coords", "ADSB_VEHICLE"] == 1


def test_missing_altitude_flag_assumes_co_altitude() -> None:
    """Without VALID_ALTITUDE the track is kept at the own-ship's altitude (worst case) with an
    unknown altitude type and an infinite vertical bound."""
    t = TrackTable()
    t.on_message(own_fix(up_m=40.0, vd=-200), 0.0)
    t.on_message(adsb(up_m=300.0, flags=ALL_FLAGS & ~M.ADSB_FLAGS_VALID_ALTITUDE), 0.0)
    snap = t.snapshot(1.0)
    (tr,) = snap.tracks
    assert tr.altitude_type is AltitudeType.UNKNOWN and math.isinf(tr.vertical_bound_m)
    assert snap.own is not None and tr.z_m == pytest.approx(snap.own.z_m)


@pytest.mark.parametrize("dropped", [M.ADSB_FLAGS_VALID_HEADING, M.ADSB_FLAGS_VALID_VELOCITY])
def test_missing_heading_or_velocity_gives_stationary_unknown_velocity_track(dropped: int) -> None:
    """Without VALID_HEADING or VALID_VELOCITY the track is stationary (velocity unknown): it does
    not move under projection, its velocity bound is larger and so is its inflation."""
    t = table()
    t.on_message(adsb(icao=1, east_m=500), 0.0)
    t.on_message(adsb(icao=2, east_m=500, flags=ALL_FLAGS & ~dropped), 0.0)
    known, unknown = sorted(t.snapshot(2.0).tracks, key=lambda s: s.id)
    assert known.velocity_known and not unknown.velocity_known
    assert (unknown.x_m, unknown.east_m_s, unknown.north_m_s) == pytest.approx((500, 0, 0),
                                                                                abs=0.2)
    assert known.x_m == pytest.approx(500 - 20 * 2, abs=0.2)
    assert unknown.velocity_bound_m_s > known.velocity_bound_m_s
    assert unknown.inflation_m > known.inflation_m


def test_speed_without_heading_bounds_the_unknown_velocity() -> None:
    """A reported speed with no heading caps the velocity bound at speed + the source's bound
    (a 2 m/s target is not given the 25 m/s UAS default)."""
    t = table()
    t.on_message(adsb(speed_cm_s=200, flags=ALL_FLAGS & ~M.ADSB_FLAGS_VALID_HEADING), 0.0)
    (tr,) = t.snapshot(0.0).tracks
    assert tr.velocity_bound_m_s == pytest.approx(2.0 + 10.0)


def test_missing_vertical_velocity_flag_means_level() -> None:
    """Without VERTICAL_VELOCITY_VALID the climb rate is 0 whatever the field holds."""
    t = table()
    t.on_message(adsb(climb_cm_s=500, flags=ALL_FLAGS & ~M.ADSB_FLAGS_VERTICAL_VELOCITY_VALID),
                 0.0)
    (tr,) = t.snapshot(2.0).tracks
    assert tr.up_m_s == 0.0 and tr.z_m == pytest.approx(0.0, abs=0.1)


def test_callsign_and_squawk_only_when_flagged() -> None:
    """Callsign and squawk are read only with VALID_CALLSIGN / VALID_SQUAWK."""
    t = table()
    t.on_message(adsb(flags=ALL_FLAGS & ~(M.ADSB_FLAGS_VALID_CALLSIGN
                                          | M.ADSB_FLAGS_VALID_SQUAWK), squawk=7700), 0.0)
    (tr,) = t.snapshot(0.0).tracks
    assert tr.callsign == "" and tr.squawk is None and not tr.emergency


def test_emergency_squawk_marks_track() -> None:
    """Squawk 7700 (digits read as decimal) with VALID_SQUAWK marks the track as emergency."""
    t = table()
    t.on_message(adsb(squawk=7700), 0.0)
    assert t.snapshot(0.0).tracks[0].emergency


def test_simulated_flag_is_kept() -> None:
    """The SIMULATED flag is carried on the track so logs can tell test traffic apart."""
    t = table()
    t.on_message(adsb(flags=ALL_FLAGS | M.ADSB_FLAGS_SIMULATED), 0.0)
    assert t.snapshot(0.0).tracks[0].simulated


def test_tslc_back_dates_the_sample() -> None:
    """tslc = 3 received at 10 s means the report was true at 7 s: age 3 s at 10 s, and the
    projection moves it 3 s further along its velocity than a fresh report of the same place."""
    fresh, late = table(), table()
    fresh.on_message(adsb(east_m=500, course_cdeg=9000, speed_cm_s=1000), 10.0)
    late.on_message(adsb(east_m=500, course_cdeg=9000, speed_cm_s=1000, tslc=3), 10.0)
    (f,), (lt,) = fresh.snapshot(10.0).tracks, late.snapshot(10.0).tracks
    assert f.age_s == pytest.approx(0.0) and lt.age_s == pytest.approx(3.0)
    assert lt.x_m - f.x_m == pytest.approx(30.0, abs=1e-6)
    assert lt.inflation_m > f.inflation_m


def test_tslc_beyond_expiry_is_stale() -> None:
    """A report whose tslc already exceeds expiry_s is refused as stale."""
    t = table(expiry_s=5.0)
    t.on_message(adsb(tslc=6), 10.0)
    assert len(t) == 0 and t.rejects.counter["stale"] == 1


def test_projection_and_inflation_grow_with_age() -> None:
    """Projected constant velocity to the decision time; inflation never shrinks with age and
    equals the ADS-B position bound at age 0."""
    t = table()
    t.on_message(adsb(east_m=1000, course_cdeg=27000, speed_cm_s=2000), 1.0)
    states = [t.snapshot(1.0 + dt).tracks[0] for dt in (0.0, 0.5, 1.0, 2.0)]
    assert [s.x_m for s in states] == pytest.approx([1000, 990, 980, 960], abs=0.2)
    assert states[0].inflation_m == pytest.approx(92.6)
    infl = [s.inflation_m for s in states]
    assert infl == sorted(infl) and infl[-1] > infl[0]


def test_expiry_drops_silent_tracks() -> None:
    """A track not updated for more than expiry_s disappears from the snapshot and the table."""
    t = table(expiry_s=5.0)
    t.on_message(adsb(icao=1), 0.0)
    t.on_message(adsb(icao=2), 3.0)
    assert {s.id for s in t.snapshot(5.0).tracks} == {"000001", "000002"}
    assert {s.id for s in t.snapshot(5.5).tracks} == {"000002"}
    assert len(t) == 1 and t.expired == 1


# ---------------------------------------------------------------- time order

def test_older_sample_is_dropped() -> None:
    """A report that describes an earlier time than the stored one (here through tslc) is
    dropped as time_backwards; the stored sample stays."""
    t = table()
    t.on_message(adsb(east_m=500), 10.0)
    t.on_message(adsb(east_m=900, tslc=1), 10.5)  # true at 9.5 s < 10 s
    (tr,) = t.snapshot(10.5).tracks
    assert tr.x_m == pytest.approx(500 - 20 * 0.5, abs=0.2)
    assert t.rejects.counter["time_backwards", "ADSB_VEHICLE"] == 1


def test_same_time_sample_is_a_duplicate() -> None:
    """A second report for the same instant is dropped as a duplicate."""
    t = table()
    t.on_message(adsb(), 10.0)
    t.on_message(adsb(east_m=900, tslc=1), 11.0)
    assert t.rejects.counter["duplicate"] == 1


def test_peer_time_boot_backwards_is_dropped_but_reboot_accepted() -> None:
    """For GLOBAL_POSITION_INT the sender's time_boot_ms orders samples: a small step back is
    dropped (reordered packet), a jump back beyond reboot_gap_s is a reboot and accepted."""
    t = table(reboot_gap_s=10.0)
    t.on_message(own_fix(east_m=100, boot_ms=60_000, sysid=42), 1.0)
    t.on_message(own_fix(east_m=200, boot_ms=59_000, sysid=42), 1.1)
    assert t.rejects.counter["time_backwards", "GLOBAL_POSITION_INT"] == 1
    t.on_message(own_fix(east_m=300, boot_ms=500, sysid=42), 1.2)
    (tr,) = t.snapshot(1.2).tracks
    assert tr.x_m == pytest.approx(300, abs=0.1)


def test_own_ship_time_boot_backwards_is_dropped() -> None:
    """A reordered own-ship fix (older time_boot_ms) does not overwrite the newer one."""
    t = TrackTable()
    t.on_message(own_fix(boot_ms=5000), 1.0)
    t.on_message(own_fix(east_m=50, boot_ms=4900), 1.1)
    assert t.snapshot(1.1).own.x_m == pytest.approx(0.0, abs=0.05)  # type: ignore[union-attr]
    assert t.rejects.counter["time_backwards"] == 1


# ---------------------------------------------------------------- filters and sources

def test_own_icao_is_filtered() -> None:
    """Our own transponder's reports (own_icaos) are never traffic."""
    t = table(own_icaos=frozenset({0xA1B2C3}))
    t.on_message(adsb(icao=0xA1B2C3), 0.0)
    t.on_message(adsb(icao=0xA1B2C4), 0.0)
    assert [s.id for s in t.snapshot(0.0).tracks] == ["A1B2C4"]
    assert t.rejects.counter["own_icao"] == 1


def test_other_sysid_global_position_int_is_a_swarm_track() -> None:
    """GLOBAL_POSITION_INT from another system id is a MAVLink track "mav:<sysid>" with its
    velocity, UAV emitter type and the MAVLink (GPS) position bound."""
    t = table()
    t.on_message(own_fix(east_m=-300, north_m=400, up_m=20, vn=-500, sysid=42), 1.0)
    (tr,) = t.snapshot(2.0).tracks
    assert tr.id == "mav:42" and tr.sysid == 42 and tr.source is Source.MAVLINK
    assert (tr.x_m, tr.y_m, tr.z_m) == pytest.approx((-300, 395, 20), abs=0.1)
    assert tr.emitter_type == 14 and not tr.manned and tr.position_bound_m == 5.0


def test_sysid_filters() -> None:
    """ignore_sysids are never traffic; with traffic_sysids set only those are."""
    t = table(ignore_sysids=frozenset({255}), traffic_sysids=frozenset({42}))
    for sysid in (255, 43, 42):
        t.on_message(own_fix(east_m=100, sysid=sysid), 1.0)
    assert [s.id for s in t.snapshot(1.0).tracks] == ["mav:42"]
    assert t.rejects.counter["sysid_not_traffic"] == 2


def test_set_autopilot_moves_own_ship_and_drops_its_track() -> None:
    """After set_autopilot(7, 1), sysid 7's positions are own-ship, no longer a track."""
    t = table()
    t.on_message(own_fix(east_m=100, sysid=7), 1.0)
    assert len(t) == 1
    t.set_autopilot(7, 1)
    assert len(t) == 0
    t.on_message(own_fix(east_m=100, sysid=7, boot_ms=2000), 2.0)
    assert t.snapshot(2.0).own.x_m == pytest.approx(100, abs=0.1)  # type: ignore[union-attr]


def test_irrelevant_messages_are_ignored_not_rejected() -> None:
    """Messages this table does not use change nothing and are not counted as rejects."""
    t = table()
    t.on_message(wire(M.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)), 1.0)
    assert t.rejects.counter.total() == 0 and len(t) == 0


# ---------------------------------------------------------------- altitude types

def test_pressure_altitude_uses_configured_offset_without_own_baro() -> None:
    """A QNH pressure-altitude track is placed at pressure altitude minus pressure_minus_msl_m
    in the own-ship's GPS frame, keeps its type, and is trusted less vertically."""
    t = table(pressure_minus_msl_m=25.0)
    t.on_message(adsb(icao=1, up_m=100.0, alt_type=0), 0.0)
    t.on_message(adsb(icao=2, up_m=100.0, alt_type=1), 0.0)
    p, g = sorted(t.snapshot(0.0).tracks, key=lambda s: s.id)
    assert p.altitude_type is AltitudeType.PRESSURE_QNH
    assert g.altitude_type is AltitudeType.GEOMETRIC
    assert p.z_m == pytest.approx(75.0, abs=0.1) and g.z_m == pytest.approx(100.0, abs=0.1)
    assert p.vertical_bound_m > g.vertical_bound_m


def test_pressure_altitude_compared_with_own_pressure_altitude() -> None:
    """With own-ship SCALED_PRESSURE, the offset is measured (own pressure alt - own GPS alt),
    so a traffic pressure altitude equal to ours is placed at our height."""
    t = table(qnh_hpa=1013.25)  # origin at up 0
    t.on_message(own_fix(up_m=50.0, boot_ms=2000), 0.0)
    press_hpa = 950.0
    own_press_alt = isa_pressure_altitude_m(press_hpa, 1013.25)
    t.on_message(wire(M.MAVLink_scaled_pressure_message(0, press_hpa, 0.0, 2000)), 0.0)
    alt_mm = round(own_press_alt * 1000)
    t.on_message(adsb(alt_type=0, altitude=alt_mm), 0.0)
    (tr,) = t.snapshot(0.0).tracks
    assert tr.z_m == pytest.approx(50.0, abs=0.05)


def test_isa_pressure_altitude_known_values() -> None:
    """ISA: 1013.25 hPa is 0 m, about 500 hPa is about 5574 m."""
    assert isa_pressure_altitude_m(1013.25, 1013.25) == pytest.approx(0.0)
    assert isa_pressure_altitude_m(500.0, 1013.25) == pytest.approx(5574, abs=5)


# ---------------------------------------------------------------- table bound

def _ring(t: TrackTable, n: int, start_icao: int = 1) -> None:
    for i in range(n):
        t.on_message(adsb(icao=start_icao + i, east_m=100.0 * (i + 1)), 1.0)


def test_full_table_evicts_the_farthest_for_a_closer_newcomer() -> None:
    """When full, a newcomer closer than the farthest track replaces it; the eviction is
    counted."""
    t = table(max_tracks=5)
    _ring(t, 5)
    t.on_message(adsb(icao=99, east_m=50.0), 1.0)
    ids = {s.id for s in t.snapshot(1.0).tracks}
    assert "000063" in ids and "000005" not in ids and len(ids) == 5 and t.evicted == 1


def test_full_table_refuses_a_farther_newcomer() -> None:
    """When full, a newcomer farther than every track is refused ("table_full")."""
    t = table(max_tracks=5)
    _ring(t, 5)
    t.on_message(adsb(icao=99, east_m=5000.0), 1.0)
    assert "000063" not in {s.id for s in t.snapshot(1.0).tracks}
    assert t.rejects.counter["table_full"] == 1


def test_full_table_before_own_fix_evicts_the_oldest_sample() -> None:
    """With no own-ship yet there is no distance: the track with the oldest sample goes."""
    t = TrackTable(TrackConfig(max_tracks=3))
    for i, when in enumerate((1.0, 0.5, 2.0)):
        t.on_message(adsb(icao=i + 1), when)
    t.on_message(adsb(icao=9), 2.5)
    assert set(t.tracks) == {"000001", "000003", "000009"}


def test_full_table_expires_before_evicting() -> None:
    """A full table first drops expired tracks, so a newcomer takes a dead slot even if it
    is farther than every live track."""
    t = table(max_tracks=2, expiry_s=5.0)
    t.on_message(adsb(icao=1, east_m=100), 0.0)
    t.on_message(adsb(icao=2, east_m=200), 4.0)
    t.on_message(adsb(icao=3, east_m=9000), 6.0)
    assert set(t.tracks) == {"000002", "000003"}


def test_ten_thousand_distinct_icaos_stay_bounded() -> None:
    """10,000 distinct ICAOs at random places: the table never holds more than max_tracks, and
    every report is either stored, evicted later, or refused and counted."""
    rng = random.Random(7)
    t = table(max_tracks=64)
    peak = 0
    m_per_deg = 111_320.0
    for i in range(10_000):
        # flat-earth placement: exact geodesy is not the point here, and is slow
        lat = HOME.lat_deg + rng.uniform(-20e3, 20e3) / m_per_deg
        lon = HOME.lon_deg + rng.uniform(-20e3, 20e3) / (m_per_deg * math.cos(
            math.radians(HOME.lat_deg)))
        msg = adsb(icao=0x100000 + i, lat=round(lat * 1e7), lon=round(lon * 1e7))
        t.on_message(msg, 1.0 + i * 1e-4)
        peak = max(peak, len(t))
    assert peak == 64 and len(t) == 64
    assert len(t) + t.evicted + t.rejects.counter["table_full"] == 10_000
    ranges = [s.range_m for s in t.snapshot(2.0).tracks]
    assert max(ranges) < 20e3  # the far ones were the ones evicted


# ---------------------------------------------------------------- hostile input

HOSTILE_ADSB = [
    ("icao_invalid", dict(ICAO_address=0)),
    ("icao_invalid", dict(ICAO_address=0x1000000)),
    ("icao_invalid", dict(ICAO_address=0xFFFFFFFF)),
    ("lat_invalid", dict(lat=910_000_000)),
    ("lat_invalid", dict(lat=-910_000_000)),
    ("lat_invalid", dict(lat=0x7FFFFFFF)),
    ("lon_invalid", dict(lon=1_810_000_000)),
    ("lon_invalid", dict(lon=0x7FFFFFFF)),
    ("null_position", dict(lat=0, lon=0)),
    ("altitude_invalid", dict(altitude=0x7FFFFFFF)),
    ("altitude_invalid", dict(altitude=100_000_000)),
    ("altitude_invalid", dict(altitude=-2_000_000)),
    ("heading_invalid", dict(heading=0xFFFF)),
    ("heading_invalid", dict(heading=36000)),
    ("speed_absurd", dict(hor_velocity=0xFFFF)),
    ("speed_absurd", dict(hor_velocity=50_000)),
    ("climb_absurd", dict(ver_velocity=0x7FFF)),
    ("climb_absurd", dict(ver_velocity=-20_000)),
    ("emitter_invalid", dict(emitter_type=20)),
    ("altitude_type_invalid", dict(altitude_type=2)),
    ("squawk_invalid", dict(squawk=7800)),
    ("squawk_invalid", dict(squawk=9999)),
    ("callsign_invalid", dict(callsign=b"\x07\xffBAD")),
    ("stale", dict(tslc=255)),
]


@pytest.mark.parametrize("reason, fields", HOSTILE_ADSB,
                         ids=[f"{r}-{list(f.values())[0]!r}" for r, f in HOSTILE_ADSB])
def test_hostile_adsb_field_is_rejected_and_counted(reason: str, fields: dict) -> None:
    """Each impossible or sentinel value in a field flagged valid rejects the whole report,
    counted under its reason; nothing is stored and nothing raises."""
    t = table()
    t.on_message(adsb(**fields), 1.0)
    assert len(t) == 0
    assert t.rejects.counter[reason, "ADSB_VEHICLE"] == 1, t.rejects.counter.by_reason()


HOSTILE_OWN = [
    ("not_finite", M.MAVLink_attitude_message(0, 0, 0, float("nan"), 0, 0, 0)),
    ("not_finite", M.MAVLink_attitude_message(0, 0, 0, float("inf"), 0, 0, 0)),
    ("not_finite", M.MAVLink_vfr_hud_message(0, float("nan"), 0, 0, 0, 0)),
    ("speed_absurd", M.MAVLink_vfr_hud_message(0, 1000.0, 0, 0, 0, 0)),
    ("not_finite", M.MAVLink_scaled_pressure_message(0, float("-inf"), 0, 0)),
    ("lat_invalid", M.MAVLink_global_position_int_message(2000, 0x7FFFFFFF, 0, 0, 0, 0, 0, 0, 0)),
    ("lon_invalid", M.MAVLink_global_position_int_message(2000, 1, 1_800_000_001, 0, 0, 0, 0, 0,
                                                          0)),
    ("speed_absurd", M.MAVLink_global_position_int_message(2000, 473977420, 85455940, 488000, 0,
                                                           30000, 30000, 0, 0)),
    ("climb_absurd", M.MAVLink_global_position_int_message(2000, 473977420, 85455940, 488000, 0,
                                                           0, 0, 20000, 0)),
    ("heading_invalid", M.MAVLink_global_position_int_message(2000, 473977420, 85455940, 488000,
                                                              0, 0, 0, 0, 40000)),
    ("altitude_invalid", M.MAVLink_global_position_int_message(2000, 473977420, 85455940,
                                                               488000, 0x7FFFFFFF, 0, 0, 0, 0)),
    ("altitude_invalid", M.MAVLink_global_position_int_message(2000, 473977420, 85455940,
                                                               0x7FFFFFFF, 0, 0, 0, 0, 0)),
    ("bad_field", M.MAVLink_gps_raw_int_message(0, 77, 0, 0, 0, 0, 0, 0, 0, 0)),
]


@pytest.mark.parametrize("reason, msg", HOSTILE_OWN, ids=[r for r, _ in HOSTILE_OWN])
def test_hostile_own_ship_field_is_rejected_and_keeps_old_state(reason: str, msg) -> None:
    """NaN/inf floats, sentinels, out-of-range coordinates and absurd speeds in own-ship
    messages are counted and change nothing: the previous fix stays."""
    t = table()
    before = t.snapshot(0.0).own
    t.on_message(wire(msg), 0.5)
    assert t.rejects.counter[reason] == 1, t.rejects.counter.by_reason()
    after = t.snapshot(0.0).own
    assert after == before


@pytest.mark.parametrize("name, value", [("lat", "47"), ("lat", 47.5), ("lat", None),
                                         ("ICAO_address", True), ("flags", 1.0),
                                         ("callsign", 42)])
def test_wrong_field_types_are_rejected(name: str, value: object) -> None:
    """A field of the wrong Python type (a corrupted or hand-built message) is "bad_type"."""
    t = table()
    msg = adsb()
    setattr(msg, name, value)
    t.on_message(msg, 1.0)
    assert len(t) == 0 and t.rejects.counter["bad_type"] == 1


def test_non_messages_and_bad_data_are_counted() -> None:
    """An object that is not a MAVLink message, and pymavlink's BAD_DATA for garbage bytes,
    are counted; the table is unchanged."""
    t = table()
    t.on_message(object(), 1.0)
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    garbage = parser.parse_buffer(bytes([0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + b"\x00" * 12)
    for m in garbage or []:
        t.on_message(m, 1.0)
    assert t.rejects.counter["bad_type"] == 1 and t.rejects.counter["bad_data"] >= 1
    assert len(t) == 0


def test_non_finite_receive_time_is_a_caller_bug() -> None:
    """t_rx_s comes from the daemon's clock: NaN is a programming error and raises."""
    with pytest.raises(ValueError, match="t_rx_s"):
        TrackTable().on_message(adsb(), float("nan"))


def test_config_refuses_bad_values_naming_the_key() -> None:
    """Bad TrackConfig values raise ConfigError naming tracks.<field>."""
    for kwargs, key in ((dict(max_tracks=0), "tracks.max_tracks"),
                        (dict(expiry_s=float("nan")), "tracks.expiry_s"),
                        (dict(max_speed_m_s=-1.0), "tracks.max_speed_m_s"),
                        (dict(min_altitude_m=10.0, max_altitude_m=5.0), "tracks.min_altitude_m")):
        with pytest.raises(ConfigError) as err:
            TrackConfig(**kwargs)  # type: ignore[arg-type]
        assert err.value.key == key


# ---------------------------------------------------------------- to evo

def test_manned_track_gets_the_nmac_domain_floor() -> None:
    """A manned emitter (here LARGE) becomes an Aircraft whose domain is at least the 500 ft
    NMAC circle, whatever small domain the caller passes; a UAV keeps the caller's domain."""
    t = table()
    t.on_message(adsb(icao=1, emitter=3), 0.0)
    t.on_message(adsb(icao=2, emitter=14), 0.0)
    manned, uav = sorted(t.snapshot(0.0).intruders(Ellipse(30.0, 20.0)), key=lambda a: a.id)
    assert isinstance(manned, Aircraft)
    assert min(manned.domain.a_m, manned.domain.b_m) >= 500 * FT_M - 1e-9
    assert (uav.domain.a_m, uav.domain.b_m) == (30.0, 20.0)


def test_aircraft_carries_id_kinematics_and_inflation() -> None:
    """to_aircraft keeps the id, position, heading, speed, climb and inflation of the track."""
    t = table()
    t.on_message(adsb(icao=0xABC, course_cdeg=0, speed_cm_s=1000, climb_cm_s=100), 0.0)
    (tr,) = t.snapshot(1.0).tracks
    a = tr.to_aircraft()
    assert a.id == "000ABC" and a.inflation_m == tr.inflation_m
    assert (a.x_m, a.y_m, a.z_m) == (tr.x_m, tr.y_m, tr.z_m)
    assert a.heading_rad == pytest.approx(math.pi / 2) and a.speed_m_s == pytest.approx(10.0)
    assert a.climb_m_s == pytest.approx(1.0)


def test_unknown_velocity_track_gets_a_circular_domain() -> None:
    """With its heading unknown, an ellipse's orientation means nothing: the domain is the
    circle of its larger semi-axis."""
    t = table()
    t.on_message(adsb(flags=ALL_FLAGS & ~M.ADSB_FLAGS_VALID_HEADING), 0.0)
    a = t.snapshot(0.0).tracks[0].to_aircraft(Ellipse(30.0, 20.0))
    assert (a.domain.a_m, a.domain.b_m) == (30.0, 30.0) and a.speed_m_s == 0.0


def test_domain_may_be_chosen_per_track() -> None:
    """intruders() accepts a function of the track for its domain."""
    t = table()
    t.on_message(adsb(icao=1), 0.0)
    t.on_message(own_fix(east_m=50, sysid=9), 0.0)
    out = t.snapshot(0.0).intruders(lambda s: Ellipse(9.0, 9.0) if s.sysid else Ellipse(4, 3))
    assert {a.id: a.domain.a_m for a in out} == {"mav:9": 9.0, "000001": 4.0}


# ---------------------------------------------------------------- properties

u8, u16 = st.integers(0, 255), st.integers(0, 0xFFFF)
i16, u32 = st.integers(-(2**15), 2**15 - 1), st.integers(0, 2**32 - 1)
i32 = st.integers(-(2**31), 2**31 - 1)
near_lat = st.integers(473_000_000, 474_999_999) | i32
near_lon = st.integers(85_000_000, 86_000_000) | i32


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(icao=u32, lat=near_lat, lon=near_lon, alt_type=u8, alt=i32, hdg=u16, hv=u16, vv=i16,
       cs=st.binary(max_size=9), emitter=u8, tslc=u8, flags=u16, squawk=u16)
def test_random_adsb_never_raises_and_stored_tracks_are_sane(icao, lat, lon, alt_type, alt, hdg,
                                                             hv, vv, cs, emitter, tslc, flags,
                                                             squawk) -> None:
    """Any field values that fit the wire types never raise, and whatever is stored projects
    to finite positions and velocities within the configured limits."""
    t = table()
    msg = wire(M.MAVLink_adsb_vehicle_message(icao, lat, lon, alt_type, alt, hdg, hv, vv, cs,
                                              emitter, tslc, flags, squawk))
    t.on_message(msg, 20.0)
    cfg = t.config
    for s in t.snapshot(20.0).tracks:
        vals = (s.x_m, s.y_m, s.z_m, s.east_m_s, s.north_m_s, s.up_m_s, s.inflation_m)
        assert all(math.isfinite(v) for v in vals)
        assert s.speed_m_s <= cfg.max_speed_m_s and abs(s.up_m_s) <= cfg.max_climb_m_s
        assert 0 < (s.icao or 0) <= 0xFFFFFF and 0 <= s.age_s <= cfg.expiry_s
        assert s.inflation_m >= s.position_bound_m
    tr = next(iter(t.tracks.values()), None)
    if tr is not None:
        assert -90 <= tr.sample.lat_deg <= 90 and -180 <= tr.sample.lon_deg <= 180


@settings(max_examples=200, deadline=None)
@given(boot=u32, lat=near_lat, lon=near_lon, alt=i32, rel=i32, vx=i16, vy=i16, vz=i16, hdg=u16,
       sysid=st.integers(1, 255))
def test_random_global_position_int_never_raises(boot, lat, lon, alt, rel, vx, vy, vz, hdg,
                                                 sysid) -> None:
    """Random GLOBAL_POSITION_INT, own or peer, never raises; an accepted own fix is finite."""
    t = table()
    t.on_message(wire(M.MAVLink_global_position_int_message(boot, lat, lon, alt, rel, vx, vy, vz,
                                                            hdg), sysid=sysid), 1.0)
    snap = t.snapshot(1.0)
    assert snap.own is not None
    assert all(math.isfinite(v) for v in (snap.own.x_m, snap.own.y_m, snap.own.z_m,
                                          snap.own.speed_m_s, snap.own.heading_rad))
    for s in snap.tracks:
        assert s.speed_m_s <= t.config.max_speed_m_s


def test_a_boot_ms_zero_amid_the_stream_is_no_reboot() -> None:
    """A frame claiming time_boot_ms = 0 from the autopilot's ids, 0.1 s after a fix, is not a
    reboot (no autopilot boots that fast): refused, the own-ship stays. After a real silence
    (3 s) the same frame is a reboot and accepted. (The fuzz flood found the first case: the
    own-ship jumped 22 km for seconds.)"""
    t = TrackTable()
    t.on_message(own_fix(boot_ms=5000), 10.0)
    t.on_message(own_fix(north_m=20_000.0, boot_ms=0), 10.1)
    own = t.snapshot(10.1).own
    assert own is not None and abs(own.y_m) < 5.0
    assert t.rejects.counter.by_reason().get("time_backwards", 0) == 1
    t.on_message(own_fix(north_m=20_000.0, boot_ms=0), 13.1)
    own = t.snapshot(13.1).own
    assert own is not None and own.y_m == pytest.approx(20_000.0, abs=5.0)
