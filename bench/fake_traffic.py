"""An autopilot and N ADS-B intruders on UDP, for bench_daemon.py (pymavlink, real frames).

    python bench/fake_traffic.py PORT N SECONDS
"""

import math
import socket
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as M

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0
M_PER_DEG = 111_320.0


def main() -> None:
    port, n, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    addr = ("127.0.0.1", port)
    t0 = time.monotonic()
    k = 0
    while (t := time.monotonic() - t0) < seconds:
        own_x = 10.0 * t  # east at 10 m/s
        if k % 10 == 0:
            sock.sendto(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                    M.MAV_MODE_FLAG_SAFETY_ARMED
                                                    | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                    (4 << 16) | (4 << 24), 4, 3).pack(mav), addr)
            sock.sendto(M.MAVLink_gps_raw_int_message(int(t * 1e6), 3, int(LAT0 * 1e7),
                                                      int(LON0 * 1e7), 0, 100, 100, 1000, 9000,
                                                      12).pack(mav), addr)
        lat = LAT0
        lon = LON0 + own_x / (M_PER_DEG * math.cos(math.radians(LAT0)))
        sock.sendto(M.MAVLink_global_position_int_message(
            int(t * 1000), int(lat * 1e7), int(lon * 1e7), int((ALT0 + 50) * 1000), 50_000,
            0, 1000, 0, 9000).pack(mav), addr)
        if k % 5 == 0:  # 2 Hz ADS-B per intruder
            for i in range(n):
                ang = 2 * math.pi * i / max(n, 1)
                r = 800.0 + 5.0 * i
                x = own_x + r * math.cos(ang) - (20.0 * t if i == 0 else 0.0)
                y = r * math.sin(ang) if i else 0.0
                heading_cdeg = 27000 if i == 0 else int((math.degrees(ang) * 100) % 36000)
                sock.sendto(M.MAVLink_adsb_vehicle_message(
                    0x100000 + i, int((LAT0 + y / M_PER_DEG) * 1e7),
                    int((LON0 + x / (M_PER_DEG * math.cos(math.radians(LAT0)))) * 1e7),
                    M.ADSB_ALTITUDE_TYPE_GEOMETRIC, int((ALT0 + 50) * 1000), heading_cdeg,
                    1000 if i == 0 else 500, 0, f"T{i:05d}".encode(), M.ADSB_EMITTER_TYPE_UAV, 0,
                    0x1F, 1200).pack(mav), addr)
        k += 1
        time.sleep(max(0.0, t0 + k * 0.1 - time.monotonic()))


if __name__ == "__main__":
    main()
