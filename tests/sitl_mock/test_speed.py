"""Free-running mode (``--speedup 0``): simulated time is complete and exact, whatever the wall
clock does. How fast it runs is a benchmark (bench/bench_mock.py, docs/sitl_mock.md), not a
timed assertion here."""

from __future__ import annotations

import asyncio
import json
from collections import Counter

import pytest

from tests.sitl_mock.helpers import make_config


@pytest.mark.slow
def test_free_running_covers_every_step_of_simulated_time(tmp_path):
    """30 simulated seconds of one vehicle and five intruders: every physics step of every
    vehicle is in the ground truth, ending at t = 30 s."""
    from sitl_mock.mock import Mock

    truth = tmp_path / "t.jsonl"
    cfg = make_config("mock-five-intruders", speedup=0.0, duration_s=30.0,
                      truth_path=str(truth))
    mock = Mock(cfg)
    asyncio.run(mock.run())
    assert mock.t_s == pytest.approx(30.0)
    rows = [json.loads(x) for x in truth.read_text().splitlines()]
    per_vehicle = Counter(r["id"] for r in rows)
    assert len(per_vehicle) == 6
    steps = round(30.0 / 0.02)
    assert all(abs(n - steps) <= 1 for n in per_vehicle.values()), per_vehicle
    assert max(r["t_s"] for r in rows) == pytest.approx(30.0, abs=0.02)
