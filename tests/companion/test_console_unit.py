"""The console's rules without sockets (issue 14): a traffic source that goes silent is said
once (and its return), a track flapping at the edge of the near range is not announced every
tick, and every line is also a decision-log event."""

from __future__ import annotations

import logging
from types import SimpleNamespace

from companion.console import REPEAT_S, SOURCE_SILENT_S, Console
from companion.tracks import Source


def _tick(near=()):
    return SimpleNamespace(near=tuple(near), own=None, entry_s={}, right_of_way={},
                           decision=None)


def _track(tid="A1B2C3"):
    return SimpleNamespace(id=tid, range_m=900.0, x_m=900.0, y_m=0.0, z_m=0.0, manned=False,
                           source=Source.ADSB, speed_m_s=10.0, heading_rad=0.0)


def test_a_silent_traffic_source_is_said_once_and_its_return_too(caplog) -> None:
    caplog.set_level(logging.INFO, logger="evoguard")
    events: list[dict] = []
    c = Console(events.append)
    c.traffic_message(0.0, (1, 1), "ADSB_VEHICLE")
    for k in range(1, 200):  # 40 s of ticks, nothing heard after t = 0
        c.on_tick(k * 0.2, _tick(), None, False)
    silent = [e for e in events if "silent" in e["text"]]
    assert len(silent) == 1 and silent[0]["t_s"] >= SOURCE_SILENT_S
    c.traffic_message(41.0, (1, 1), "ADSB_VEHICLE")
    assert "traffic source back" in events[-1]["text"]
    assert [r.levelname for r in caplog.records if "silent" in r.getMessage()] == ["WARNING"]


def test_a_track_flapping_at_the_range_edge_is_not_announced_every_tick() -> None:
    events: list[dict] = []
    c = Console(events.append)
    t = _track()
    for k in range(50):  # in, out, in, out... every tick for 10 s
        c.on_tick(k * 0.2, _tick([t] if k % 2 == 0 else []), None, False)
    news = [e for e in events if e["event"] == "track-new"]
    gone = [e for e in events if e["event"] == "track-lost"]
    assert 1 <= len(news) <= 2 and len(gone) <= 2
    c.on_tick(10.0 + REPEAT_S, _tick([t]), None, False)
    c.on_tick(10.2 + REPEAT_S, _tick([]), None, False)
    assert all({"t_s", "event", "text"} <= set(e) for e in events)
