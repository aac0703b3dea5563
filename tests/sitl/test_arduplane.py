"""evoguard against ArduPlane SITL: the fixed-wing path (heading commands in GUIDED, issue 11).

One SITL plane per module: an AUTO take-off, then each test flies a fresh 4 km AUTO leg at
the cruise airspeed (22 m/s, plane.parm) with its own ``evoguard run``; the encounter comes
during the leg. A plane cannot hover: the daemon must steer it by heading and hand it back to
AUTO. Skips when ../shared/sitl (or EVOGUARD_SITL_DIR) has no ``arduplane``.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.sitl import ardupilot as ap
from tests.sitl import flight as fl
from tests.sitl import verdicts as vd
from tests.sitl.flight import Flight, Geometry

pytestmark = [pytest.mark.sitl, pytest.mark.realtime, pytest.mark.slow, pytest.mark.timeout(300)]

PLANE_HEAD_ON = Geometry(30.0, -15.0, 0.0)  # a 15 m/s UAS, 1.1 km ahead
PLANE_CROSSING_FROM_RIGHT = Geometry(30.0, 0.0, -15.0)


@pytest.fixture(scope="module")
def plane(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    with fl.airborne("plane", tmp_path_factory.mktemp("arduplane")) as flight:
        yield flight


def test_plane_head_on_in_auto_mission(plane: Flight) -> None:
    """Head-on during an AUTO leg: GUIDED heading commands turn it right, no domain intrusion
    on SITL's positions, airspeed held, back in AUTO within 30 s of the closest approach."""
    enc = plane.encounter("plane-head-on", [PLANE_HEAD_ON], after_s=35.0)
    vd.assert_resolved(enc, cruise_m_s=enc.cruise_m_s, auto_mode=ap.PLANE["AUTO"],
                       side="right")


def test_plane_crossing_from_the_right_in_auto_mission(plane: Flight) -> None:
    """A UAS crossing from the right (it has the way): the plane gives way to the right,
    resolves within 60 s and resumes its AUTO mission."""
    enc = plane.encounter("plane-crossing-right", [PLANE_CROSSING_FROM_RIGHT], after_s=35.0)
    vd.assert_resolved(enc, cruise_m_s=enc.cruise_m_s, auto_mode=ap.PLANE["AUTO"],
                       side="right")
