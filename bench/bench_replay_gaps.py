"""Replay wall time of damaged logs (issue 11): the 720 KB APM flight clean, with a two-day
forward jump in the middle, with 2,000 flipped bits (seed 11), and its first 1,000 records 50 s
apart (holes under the 60 s gap bound).

Each case runs in a child process with a wall-clock limit, so a replay that crawls through a
gap is reported as "did not finish" instead of stalling the bench. ``--repo DIR`` runs the
cases against another checkout (e.g. ``git worktree add ../before <commit>``) for a
before/after comparison; the damaged copies are built by this checkout's tests/replay/damaged.py.

Run: .venv/bin/python bench/bench_replay_gaps.py [--repo DIR] [--limit-s 300]
(figures go into docs/replay.md, "Damaged logs and time jumps")
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TLOGS = ROOT / ".." / "shared" / "data" / "tlogs"


def child(repo: Path, path: Path) -> None:
    """In the child: replay ``path`` with ``repo``'s code and print one JSON line of figures."""
    import logging

    sys.path.insert(0, str(repo))  # before anything imports companion
    from companion.config import load
    from companion.replay import replay

    logging.getLogger("evoguard").setLevel(logging.CRITICAL)  # link loss at a gap: not timed I/O
    t0 = time.perf_counter()
    res = replay(path, load(None))
    wall = time.perf_counter() - t0
    own_s = res.own_track[-1][0] if res.own_track else None
    print(json.dumps({"wall_s": wall, "log_s": res.duration_s, "ticks": res.ticks,
                      "segments": len(res.segments), "frames": res.read.frames,
                      "bad_chunks": len(res.read.bad_chunks), "own_track_end_s": own_s}))


def run(label: str, repo: Path, path: Path, limit_s: float) -> None:
    cmd = [sys.executable, __file__, "--child", str(path), "--repo", str(repo)]
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=limit_s, check=True)
    except subprocess.TimeoutExpired:
        print(f"{label:34s} did not finish in {limit_s:.0f} s")
        return
    except subprocess.CalledProcessError as exc:
        print(f"{label:34s} failed: {exc.stderr.strip().splitlines()[-1:]}")
        return
    f = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"{label:34s} {f['wall_s']:7.2f} s wall ({time.perf_counter() - t0:6.2f} s with "
          f"start-up)  {f['log_s']:10.0f} s log  {f['ticks']:8d} ticks  "
          f"{f['segments']:4d} segments  {f['frames']} frames, {f['bad_chunks']} bad chunks, "
          f"own-ship track to {f['own_track_end_s']:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=ROOT, help="checkout whose replay is timed")
    ap.add_argument("--limit-s", type=float, default=300.0, help="wall limit per case (s)")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.repo.resolve(), args.child)
        return
    sys.path.insert(0, str(ROOT))
    from tests.replay import damaged
    src = TLOGS / damaged.APM
    if not src.exists():
        sys.exit(f"missing {src} (the shared data folder beside the repo)")
    print(f"replay code: {args.repo.resolve()}")
    with tempfile.TemporaryDirectory() as d:
        jump, flip = Path(d) / "jump.tlog", Path(d) / "flipped.tlog"
        damaged.with_jump(src, jump)
        damaged.flipped(src, flip)
        run("clean (630 s flight)", args.repo, src, args.limit_s)
        run("two-day forward jump", args.repo, jump, args.limit_s)
        run("2,000 flipped bits (seed 11)", args.repo, flip, args.limit_s)
        holes = Path(d) / "holes.tlog"
        damaged.with_holes(src, holes)
        run("1,000 records 50 s apart", args.repo, holes, args.limit_s)


if __name__ == "__main__":
    main()
