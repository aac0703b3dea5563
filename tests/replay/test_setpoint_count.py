"""Issue 14: replay counted 838 setpoints where the daemon's own tlog held 635. The daemon's
streamer slept one period after each send and ran ~25 % slow at 10x; it now keeps an absolute
schedule, and replay's report gives the recorded count beside its own."""

from __future__ import annotations

import pytest

from companion import config as config_mod
from companion.replay import load_schedule, replay
from evoguard.demo import run_demo

pytestmark = [pytest.mark.realtime, pytest.mark.slow]


def test_replayed_setpoints_match_what_the_daemon_sent(tmp_path) -> None:
    tl = tmp_path / "run.tlog"
    res = run_demo("paper-s1", 10.0, workdir=str(tmp_path), tlog=str(tl), sim_s=45.0)
    assert res.took_control
    epoch_us, cfg_map, schedule = load_schedule(tl)
    rep = replay(tl, config_mod.from_mapping(cfg_map), schedule=schedule, epoch_us=epoch_us)
    sp = rep.summary()["setpoints"]
    assert sp["recorded"] > 50
    assert abs(sp["count"] - sp["recorded"]) <= max(5, 0.05 * sp["recorded"]), sp
