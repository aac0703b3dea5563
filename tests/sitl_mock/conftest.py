"""Fixtures for the sitl_mock tests (see helpers.py for the machinery)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from tests.sitl_mock.helpers import Client, RunningMock, make_config, mavutil


@pytest.fixture
def run_mock() -> Iterator[Callable[..., RunningMock]]:
    started: list[RunningMock] = []

    def start(scenario: str = "paper-s1", **kw: Any) -> RunningMock:
        rm = RunningMock(make_config(scenario, **kw))
        started.append(rm)
        return rm

    yield start
    for rm in started:
        rm.stop()
    # A handler that raised is a mock bug even when the test's own checks passed.
    errors = [rm.mock.bad.counts.get("handler error", 0) for rm in started if rm.mock]
    assert not any(errors), f"handler errors in the mock: {errors}"


@pytest.fixture
def client() -> Iterator[Callable[[int], Client]]:
    made: list[Client] = []

    def connect(port: int, sysid: int = 250, compid: int = 191) -> Client:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                          source_component=compid, dialect="ardupilotmega")
        c = Client(conn)
        made.append(c)
        c.hello()
        assert c.recv(None, 3.0) is not None, "nothing from the mock"
        return c

    yield connect
    for c in made:
        c.close()


