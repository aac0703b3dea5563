"""Benchmark: one avoidance decision with 1 / 10 / 100 intruders, exact vs the paper's polygons.

Prints, per intruder count:

- ``exact decision``: :func:`evo.decision.decide` (general rules, exact batched cones), median
  over seeded random snapshots (intruders 150-800 m away, random courses 5-30 m/s), each
  timed as the best of 3 runs of 5 calls (fresh memory: the worst case, side not committed);
- ``exact, side committed``: the same snapshots with a committed avoidance side (a tick in the
  middle of an avoidance, what the daemon mostly runs);
- ``detection only``: :func:`evo.detect.detect` (exact cones and entry times of all intruders);
- ``Method 1`` / ``Method 2``: the paper's polygon cones (discretised ellipses at
  theta_m = pi/360, Minkowski sum by convex hull of all m*n sums / by edge merge, extreme-bearing
  tangents) for every intruder, via :func:`evo.decide.relative_cone`; fewer repetitions;
- peak memory of one decision (tracemalloc), exact and Method 1.

Targets (issue 4, this 2-core machine): 50 us / 300 us / 2 ms; Method 1 ratio > 1000x.
Run: ``.venv/bin/python bench/bench_multi.py [--quick]``. The exact path runs through evo's
compiled kernels (evo/kernels.py, numba), compiled or loaded from numba's cache before timing;
``NUMBA_DISABLE_JIT=1`` measures the Python/numpy fallback instead. The first line printed says
which one ran.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import tracemalloc

import numpy as np

from evo import kernels
from evo.decide import (
    ConeMethod,
    MinkowskiMethod,
    PairConfig,
    PairSnapshot,
    Phase,
    Vehicle,
    relative_cone,
)
from evo.decision import Aircraft, Config, Memory, Snapshot, decide
from evo.detect import detect
from evo.domain import Ellipse

DOM = Ellipse(20.0, 10.0)
CFG = Config(turn_rate_rad_s=math.pi / 3, paper_head_on=False)
THETA_M = math.pi / 360


def snapshot(n: int, seed: int) -> Snapshot:
    rng = np.random.default_rng(seed)
    own = Aircraft(0.0, 0.0, 0.0, 20.0, DOM, id="A")
    intr = []
    for k in range(n):
        d, b = rng.uniform(150, 800), rng.uniform(-math.pi, math.pi)
        intr.append(Aircraft(d * math.cos(b), d * math.sin(b), rng.uniform(-math.pi, math.pi),
                             rng.uniform(5, 30), DOM, id=f"I{k}"))
    return Snapshot(own, tuple(intr), 600.0, 0.0)


def best_of(fn, number: int = 5, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def _polygon_cones(snap: Snapshot, method: MinkowskiMethod):
    own = snap.own
    va = Vehicle(own.x_m, own.y_m, own.heading_rad, own.speed_m_s, DOM)
    cfg = PairConfig(turn_rate_rad_s=math.pi / 3, cone=ConeMethod.POLYGON, minkowski=method,
                     theta_m_rad=THETA_M)
    for b in snap.intruders:
        relative_cone(PairSnapshot(va, Vehicle(b.x_m, b.y_m, b.heading_rad, b.speed_m_s, DOM),
                                   600.0, 0.0), cfg)


def peak_bytes(fn) -> int:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def bench(n: int, seeds: int, poly_seeds: int) -> dict:
    snaps = [snapshot(n, s) for s in range(seeds)]
    committed = Memory(Phase.AVOIDING, -1, frozenset({"I0"}))
    out = {
        "exact decision": statistics.median(best_of(lambda s=s: decide(s, Memory(), CFG))
                                            for s in snaps),
        "exact, side committed": statistics.median(
            best_of(lambda s=s: decide(s, committed, CFG)) for s in snaps),
        "detection only": statistics.median(best_of(lambda s=s: detect(s, CFG)) for s in snaps),
    }
    reps = max(1, 3 if n <= 10 else 1)
    for name, method in (("Method 2 (merge)", MinkowskiMethod.MERGE),
                         ("Method 1 (hull)", MinkowskiMethod.HULL)):
        out[name] = statistics.median(
            best_of(lambda s=s, m=method: _polygon_cones(s, m), number=1, repeat=reps)
            for s in snaps[:poly_seeds])
    out["peak memory exact (kB)"] = peak_bytes(lambda: decide(snaps[0], Memory(), CFG)) / 1e3
    out["peak memory Method 1 (kB)"] = peak_bytes(
        lambda: _polygon_cones(snapshot(min(n, 1), 0), MinkowskiMethod.HULL)) / 1e3
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer snapshots")
    args = ap.parse_args()
    t0 = time.perf_counter()
    kernels.warm_up()
    print(f"evo kernels: compiled ({time.perf_counter() - t0:.1f} s to compile or load)"
          if kernels.AVAILABLE else f"evo kernels: off ({kernels.WHY_NOT}), Python/numpy path")
    seeds = 8 if args.quick else 30
    rows = {}
    for n, poly in ((1, 5), (10, 2), (100, 1)):
        rows[n] = bench(n, seeds, 1 if args.quick else poly)
    names = list(rows[1])
    print(f"{'median per decision':32s}" + "".join(f"{n:>14d}" for n in rows))
    for name in names:
        cells = []
        for n in rows:
            val = rows[n][name]
            cells.append(f"{val:14.1f}" if "memory" in name else f"{val * 1e6:12.1f}us")
        print(f"{name:32s}" + "".join(cells))
    for n in rows:
        r = rows[n]
        print(f"{n:4d} intruders: Method 1 / exact decision = "
              f"{r['Method 1 (hull)'] / r['exact decision']:8.0f}x, "
              f"Method 2 / exact decision = {r['Method 2 (merge)'] / r['exact decision']:6.0f}x")
    print("targets: 50 us / 300 us / 2000 us for 1 / 10 / 100 intruders (exact decision)")


if __name__ == "__main__":
    main()
