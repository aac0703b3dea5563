"""The mission protocol (mission_type 0): upload, download, clear, set current.

Upload: MISSION_COUNT -> we request each item (MISSION_REQUEST_INT) -> MISSION_ACK. Download:
MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_ITEM_INT per request. Fence and rally lists are
empty. Items are kept both as sent (for download) and in the local plane (for flying).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sitl_mock.geo import Origin
from sitl_mock.vehicle import MissionItem
from sitl_mock.wire import M

_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
             M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}


@dataclass
class Upload:
    count: int
    peer: tuple[int, int]
    items: list[Any] = field(default_factory=list)


@dataclass
class MissionStore:
    origin: Origin
    raw: list[Any] = field(default_factory=list)     # MISSION_ITEM_INT messages, as uploaded
    upload: Upload | None = None

    def to_local(self, item, home_up_m: float) -> MissionItem:
        scale = 1e7 if item.get_type() == "MISSION_ITEM_INT" else 1.0
        lat, lon = item.x / scale, item.y / scale
        if item.frame == M.MAV_FRAME_MISSION or (lat == 0 and lon == 0):
            return MissionItem(int(item.command), float("nan"), float("nan"), float(item.z))
        alt = item.z + (self.origin.alt_m + home_up_m if item.frame in _RELATIVE else 0.0)
        e, n, u = self.origin.to_local(lat, lon, alt)
        return MissionItem(int(item.command), e, n, u)

    def item_int(self, seq: int, target: tuple[int, int]) -> M.MAVLink_mission_item_int_message:
        r = self.raw[seq]
        x, y = (int(r.x), int(r.y)) if r.get_type() == "MISSION_ITEM_INT" else \
            (int(r.x * 1e7), int(r.y * 1e7))
        return M.MAVLink_mission_item_int_message(
            target[0], target[1], seq, r.frame, r.command, 0, r.autocontinue, r.param1, r.param2,
            r.param3, r.param4, x, y, r.z, 0)
