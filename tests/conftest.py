"""Suite-wide test configuration.

Tests that run the daemon and the mock on the wall clock (sped up) are marked ``realtime``:
they judge timing-dependent behaviour (who turned when, whether domains touched), so `make
test` runs them on their own after the rest, which runs in parallel (pytest-xdist).
"""

from __future__ import annotations

import pytest

REALTIME_FILES = {
    "tests/companion/test_daemon_e2e.py",
    "tests/companion/test_faults.py",
    "tests/companion/test_fuzz.py",
    "tests/companion/test_sdnotify.py",
    "tests/replay/test_live_and_golden.py",
    "tests/sitl_mock/test_mavsdk.py",
    "tests/sitl_mock/test_mavproxy.py",
    "tests/sitl_mock/test_speed.py",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    root = config.rootpath
    for item in items:
        rel = item.path.relative_to(root).as_posix() if item.path.is_relative_to(root) else ""
        if rel in REALTIME_FILES:
            item.add_marker(pytest.mark.realtime)
