"""Shared fixtures: the seven public tlogs in ../shared/data/tlogs (relative to the repo)."""

from __future__ import annotations

from pathlib import Path

import pytest

TLOGS = Path(__file__).resolve().parents[3] / "shared" / "data" / "tlogs"

#: Decoded messages and BAD_DATA chunks per file, as the folder's README counts them.
EXPECTED = {
    "ardupilot-copter_brasilia_2021-12-02_mission.tlog": (27520, 2),
    "apm-copter_2013-10-13_18-50-10_mission.tlog": (19359, 0),
    "ardupilot-copter_cmac_2015-07-05_dronekit-flight.tlog": (75477, 1314),
    "ardupilot-rover_2025-06-07_dronedash-mav1.tlog": (47398, 0),
    "ardupilot-quadplane_sitl_2018-08-08_vtol.tlog": (23894, 0),
    "ardusub_qgc_2023-05-04_small.tlog": (35912, 4),
    "px4-fixedwing_sitl_2023-02-25_supervisor.tlog": (4441, 0),
}


def tlog(name: str) -> Path:
    p = TLOGS / name
    if not p.exists():
        pytest.skip(f"public tlogs not found at {TLOGS} (the shared data folder beside the repo)")
    return p
