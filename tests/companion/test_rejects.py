"""Reject counters and the rate-limited log (injected clock), plus the error types."""

from __future__ import annotations

import logging

import pytest

from companion.errors import ConfigError, EvoguardError, LinkLost, ProtocolError, StaleTraffic
from companion.rejects import RateLimitedLog, RejectCounter, Rejects


class FakeClock:
    def __init__(self) -> None:
        self.t_s = 100.0

    def __call__(self) -> float:
        return self.t_s


def test_counter_by_pair_reason_and_total() -> None:
    """Counts are kept per (reason, msg_type); indexing by reason sums over types."""
    c = RejectCounter()
    c.count("lat_invalid", "ADSB_VEHICLE")
    c.count("lat_invalid", "GLOBAL_POSITION_INT")
    assert c.count("lat_invalid", "ADSB_VEHICLE") == 2
    c.count("icao_invalid", "ADSB_VEHICLE", n=5)
    assert c["lat_invalid"] == 3 and c["lat_invalid", "ADSB_VEHICLE"] == 2
    assert c["never"] == 0 and c.total() == 8
    assert c.by_reason() == {"lat_invalid": 3, "icao_invalid": 5}
    assert dict(c.items())[("icao_invalid", "ADSB_VEHICLE")] == 5 and len(c) == 3


def test_throttled_lines_never_drop_counts(caplog: pytest.LogCaptureFixture) -> None:
    """1,000 rejects in one interval: every one is counted, at most max_lines are logged."""
    clock = FakeClock()
    r = Rejects(clock, logging.getLogger("test.rejects"), max_lines=3, interval_s=10.0)
    with caplog.at_level(logging.WARNING, logger="test.rejects"):
        for _ in range(1000):
            r.reject("speed_absurd", "ADSB_VEHICLE", "hor_velocity=65535")
    assert r.counter["speed_absurd", "ADSB_VEHICLE"] == 1000
    assert len(caplog.records) == 3
    assert "speed_absurd" in caplog.records[0].getMessage()
    assert "hor_velocity=65535" in caplog.records[0].getMessage()


def test_next_window_logs_again_and_says_how_many_were_held(
        caplog: pytest.LogCaptureFixture) -> None:
    """After interval_s the reason may log again, and its first line counts what was held."""
    clock = FakeClock()
    log = RateLimitedLog(logging.getLogger("test.rl"), clock, max_lines=2, interval_s=10.0)
    with caplog.at_level(logging.WARNING, logger="test.rl"):
        sent = [log.log("bad", "x %d", i) for i in range(5)]
        assert sent == [True, True, False, False, False] and log.held_back("bad") == 3
        clock.t_s += 9.9
        assert not log.log("bad", "still held")
        clock.t_s += 0.2
        assert log.log("bad", "again")
    assert "4 similar held back" in caplog.records[-1].getMessage()


def test_reasons_are_limited_independently() -> None:
    """One noisy reason does not silence another."""
    clock = FakeClock()
    log = RateLimitedLog(logging.getLogger("test.rl2"), clock, max_lines=1, interval_s=60.0)
    assert log.log("a", "first") and not log.log("a", "second")
    assert log.log("b", "first")


def test_clock_going_back_starts_a_new_window() -> None:
    """If the injected clock is reset (a new epoch), the limiter does not stay silent."""
    clock = FakeClock()
    log = RateLimitedLog(logging.getLogger("test.rl3"), clock, max_lines=1, interval_s=60.0)
    assert log.log("a", "one") and not log.log("a", "two")
    clock.t_s = 0.0
    assert log.log("a", "three")


@pytest.mark.parametrize("kwargs, key", [(dict(max_lines=0), "rejects.max_lines"),
                                         (dict(interval_s=0.0), "rejects.interval_s")])
def test_limiter_refuses_bad_settings(kwargs: dict, key: str) -> None:
    """Bad limiter settings are a ConfigError naming the key."""
    with pytest.raises(ConfigError) as err:
        RateLimitedLog(logging.getLogger("x"), FakeClock(), **kwargs)
    assert err.value.key == key


def test_errors_share_a_base_and_expose_their_fields() -> None:
    """Every error is an EvoguardError with public fields and a one-line message."""
    errs = [ConfigError("tracks.max_tracks", "must be >= 1"), LinkLost(3.5, "udpin:0.0.0.0:14550"),
            ProtocolError("no heartbeat type", "HEARTBEAT"), StaleTraffic("A1B2C3", 12.0, 10.0)]
    assert all(isinstance(e, EvoguardError) for e in errs)
    assert str(errs[0]) == "tracks.max_tracks: must be >= 1" and errs[0].key == "tracks.max_tracks"
    assert errs[1].silent_s == 3.5 and "3.5 s" in str(errs[1])
    assert errs[2].msg_type == "HEARTBEAT" and str(errs[2]).startswith("HEARTBEAT:")
    assert errs[3].track_id == "A1B2C3" and errs[3].age_s == 12.0 and errs[3].limit_s == 10.0
    assert all("\n" not in str(e) for e in errs)
