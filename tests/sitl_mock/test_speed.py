"""Faster than real time: one vehicle and five intruders run >= 20x per CPU second."""

from __future__ import annotations

import asyncio
import time

import pytest

from tests.sitl_mock.helpers import make_config


@pytest.mark.slow
def test_five_intruders_run_at_least_20x_real_time_per_cpu_second(tmp_path):
    from sitl_mock.mock import Mock

    cfg = make_config("mock-five-intruders", speedup=0.0, duration_s=30.0,
                      truth_path=str(tmp_path / "t.jsonl"))
    mock = Mock(cfg)
    c0 = time.process_time()
    asyncio.run(mock.run())
    cpu_s = time.process_time() - c0
    assert mock.t_s == pytest.approx(30.0)
    assert 30.0 / cpu_s >= 20.0, f"{30.0 / cpu_s:.1f}x"
