"""Daemon latency and CPU with 1, 20 and 100 tracked intruders (ADS-B at 2 Hz each).

A separate process plays the autopilot and the traffic over UDP on 127.0.0.1 (heartbeat 1 Hz,
GLOBAL_POSITION_INT 10 Hz, N ADSB_VEHICLE at 2 Hz each, a head-on one among them so the daemon
decides and streams setpoints). The daemon runs here, in real time, tau = 0.2 s. Measured:

- tick compute time: one decision period's work (snapshot, right of way, evo, commander,
  reports, sends) — the latency the code adds between the newest position and the setpoint;
- position-to-decision latency: from the newest own-ship position's arrival to the end of the
  tick that used it (includes waiting for the tick, so bounded by tau plus compute);
- CPU share of one core: this process's CPU time over wall time.

    .venv/bin/python bench/bench_daemon.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import subprocess
import sys
import time
from pathlib import Path

from companion import config
from companion.daemon import Daemon
from evoguard.demo import free_udp_port

SENDER = Path(__file__).with_name("fake_traffic.py")


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


async def measure(n: int, seconds: float) -> dict[str, float]:
    port = free_udp_port()
    cfg = config.from_mapping({"link": {"connect": f"udpin:127.0.0.1:{port}"},
                               "avoid": {"near_range_m": 20000.0}})
    daemon = await Daemon.create(cfg)
    lat: list[float] = []
    core = daemon.core
    real_tick = core.tick

    def tick(now: float):  # wraps Core.tick to time position-to-decision
        t = real_tick(now)
        own_rx = core.tracks.own.t_position_s
        if own_rx is not None:
            lat.append(daemon.clock() - own_rx)
        return t

    core.tick = tick  # type: ignore[method-assign]
    proc = subprocess.Popen([sys.executable, str(SENDER), str(port), str(n), str(seconds + 3)])
    try:
        runner = asyncio.ensure_future(daemon.run(install_signals=False))
        await asyncio.sleep(3.0)  # warm up: link up, tracks in
        daemon.tick_seconds.clear()
        lat.clear()
        c0, w0 = time.process_time(), time.perf_counter()
        await asyncio.sleep(seconds)
        cpu = (time.process_time() - c0) / (time.perf_counter() - w0)
        tracks = len(daemon.tracks)
        daemon.stop()
        await runner
    finally:
        proc.wait(timeout=30)
    ticks = list(daemon.tick_seconds)
    return {"intruders": n, "tracks_seen": tracks, "ticks": len(ticks),
            "tick_p50_ms": statistics.median(ticks) * 1e3, "tick_p99_ms": pct(ticks, 0.99) * 1e3,
            "pos_to_decision_p50_ms": statistics.median(lat) * 1e3,
            "pos_to_decision_p99_ms": pct(lat, 0.99) * 1e3, "cpu_pct": cpu * 100,
            "setpoints": daemon.commander.setpoints_sent if daemon.commander else 0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured window per case")
    args = ap.parse_args()
    print(f"{'intruders':>9} {'tracks':>6} {'ticks':>5} {'tick p50':>9} {'tick p99':>9} "
          f"{'pos->dec p50':>12} {'pos->dec p99':>12} {'CPU':>6} {'setpoints':>9}")
    for n in (1, 20, 100):
        r = asyncio.run(measure(n, args.seconds))
        print(f"{r['intruders']:9d} {r['tracks_seen']:6d} {r['ticks']:5d} "
              f"{r['tick_p50_ms']:7.2f}ms {r['tick_p99_ms']:7.2f}ms "
              f"{r['pos_to_decision_p50_ms']:10.1f}ms {r['pos_to_decision_p99_ms']:10.1f}ms "
              f"{r['cpu_pct']:5.1f}% {r['setpoints']:9d}")


if __name__ == "__main__":
    main()
