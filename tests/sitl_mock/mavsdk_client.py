"""A real MAVSDK (gRPC, mavsdk_server) client flying the mock: run as its own process.

Usage: python mavsdk_client.py MOCK_PORT GRPC_PORT px4|ardupilot
Prints one JSON object per line: {"step": ..., ...}; exits 0 when every step passed.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time

from mavsdk_grpc import System
from mavsdk_grpc.offboard import VelocityNedYaw

T0 = time.monotonic()


def report(step: str, **kw) -> None:
    print(json.dumps({"step": step, "t": round(time.monotonic() - T0, 3), **kw}), flush=True)


async def first(gen, pred=lambda _: True, timeout_s: float = 10.0):
    async def scan():
        async for x in gen:
            if pred(x):
                return x
    return await asyncio.wait_for(scan(), timeout_s)


async def main(port: int, grpc_port: int, autopilot: str) -> None:
    drone = System(port=grpc_port)
    await asyncio.wait_for(drone.connect(system_address=f"udpout://127.0.0.1:{port}"), 20)
    await first(drone.core.connection_state(), lambda s: s.is_connected)
    report("connected")
    pos = await first(drone.telemetry.position())
    report("position", lat_deg=pos.latitude_deg, lon_deg=pos.longitude_deg,
           rel_alt_m=pos.relative_altitude_m)
    health = await first(drone.telemetry.health(),
                         lambda h: h.is_global_position_ok and h.is_home_position_ok, 15)
    report("health", armable=health.is_armable)
    version = await drone.info.get_version()
    name = "NAV_TRAFF_AVOID" if autopilot == "px4" else "SYSID_THISMAV"
    report("info", flight_sw_major=version.flight_sw_major,
           flight_sw_minor=version.flight_sw_minor, param=name,
           param_value=await drone.param.get_param_int(name))
    await drone.action.arm()
    armed = await first(drone.telemetry.armed(), lambda a: a, 5)
    report("armed", armed=armed)
    down_m_s = -1.0
    if autopilot == "ardupilot":
        await drone.action.set_takeoff_altitude(8.0)
        await drone.action.takeoff()
        await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 7.5, 15)
        report("took_off")
        down_m_s = 0.0
    await drone.offboard.set_velocity_ned(VelocityNedYaw(3.0, -2.0, down_m_s, 0.0))
    await drone.offboard.start()
    report("offboard_started", down_m_s=down_m_s)
    mode = await first(drone.telemetry.flight_mode(), lambda m: m.name == "OFFBOARD", 5)
    report("flight_mode", mode=mode.name)
    await asyncio.sleep(5.0)
    v = await first(drone.telemetry.velocity_ned())
    active = await drone.offboard.is_active()
    report("velocity", north_m_s=v.north_m_s, east_m_s=v.east_m_s, down_m_s=v.down_m_s,
           active=active)
    await drone.offboard.stop()
    report("done")


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]))
