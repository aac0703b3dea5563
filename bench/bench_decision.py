"""Median time of one avoidance decision (one intruder), the paper's Scenario 1 geometry.

Measures, in one run: Method 1 (convex hull of 720 x 720 sums) and Method 2 (edge merge) at
theta_m = pi/360 with the paper's slope-agreement tangents, and the exact support-function
cone. Prints a table; figures go to docs/performance.md.

    .venv/bin/python bench/bench_decision.py [--repeats N]
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import numpy as np

from evo.decide import PairConfig, PairMemory, PairSnapshot, Vehicle, decide_pair
from evo.domain import Ellipse, size_head_on


def snapshots(dom: Ellipse, n: int) -> list[PairSnapshot]:
    """Varied head-on-ish geometries (A slightly turned, B at 100..500 m)."""
    rng = np.random.default_rng(7)
    out = []
    for _ in range(n):
        d = rng.uniform(150, 500)
        a = Vehicle(0.0, 0.0, rng.uniform(-0.3, 0.0), 20.0, dom)
        b = Vehicle(d, rng.uniform(-10, 10), math.pi, 20.0, dom)
        out.append(PairSnapshot(a, b, 500.0, 0.0))
    return out


def median_time(cfg: PairConfig, snaps: list[PairSnapshot], repeats: int) -> float:
    times = []
    mem = PairMemory()
    for _ in range(repeats):
        for s in snaps:
            t0 = time.perf_counter()
            decide_pair(s, mem, cfg)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20, help="passes over the snapshots")
    args = ap.parse_args()
    dom = size_head_on(500.0, 20.0, 0.2, math.pi / 3)
    phi = math.pi / 3
    cases = [
        ("Method 1 (hull) + slope agreement, pi/360", PairConfig(phi, cone="paper",
                                                                  minkowski="hull"), 2),
        ("Method 2 (merge) + slope agreement, pi/360", PairConfig(phi, cone="paper"), None),
        ("exact (support functions)", PairConfig(phi, cone="exact"), None),
        ("circle baseline (closed form)", PairConfig(phi), None),
    ]
    snaps = snapshots(dom, 50)
    circle_snaps = [PairSnapshot(Vehicle(s.own.x_m, s.own.y_m, s.own.heading_rad, 20.0,
                                         Ellipse.circle(dom.a_m)),
                                 Vehicle(s.intruder.x_m, s.intruder.y_m, math.pi, 20.0,
                                         Ellipse.circle(dom.a_m)), 500.0, 0.0) for s in snaps]
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}, one decision = decide_pair() on one intruder")
    results = {}
    for name, cfg, reps in cases:
        use = circle_snaps if name.startswith("circle") else snaps
        results[name] = median_time(cfg, use, reps or args.repeats)
    base = results[cases[0][0]]
    print(f"{'method':45s} {'median':>12s} {'vs Method 1':>12s}")
    for name, t in results.items():
        print(f"{name:45s} {t * 1e6:10.1f} us {base / t:11.0f}x")


if __name__ == "__main__":
    main()
