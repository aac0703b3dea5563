"""``evoguard demo``: the mock vehicle and the daemon over real UDP on 127.0.0.1.

The mock (``python -m sitl_mock``) runs as its own process, as users run it, sped up by
``--speedup``; the daemon runs here on a clock sped up by the same factor. The result is scored
on the mock's ground truth (its truth file), not on what the daemon believed.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import signal
import socket
import subprocess
import sys
import tempfile
from collections import defaultdict
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from companion import config as config_mod
from companion.errors import EvoguardError
from evo.ellipse import shape_matrix
from evo.overlap import separation_margin_m
from evoguard import scenario as scenario_mod
from evoguard.scenario import Scenario, to_paper_heading


@dataclass
class DemoResult:
    scenario: str
    autopilot: str
    resolved: bool
    intrusion: bool
    min_separation_m: float
    min_domain_gap_m: float
    max_cross_track_m: float
    time_in_control_s: float
    setpoints_sent: int
    handed_back: bool
    took_control: bool
    collisions_sent: int
    decisions_logged: int
    sim_time_s: float


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def swarm_sysids(scn: Scenario) -> list[int]:
    """System ids the mock gives the scenario's MAVLink-transport intruders."""
    from sitl_mock.traffic import mavlink_sysid

    return [mavlink_sysid(v, k) for k, v in enumerate(scn.intruders) if v.transport == "mavlink"]


def daemon_config(scn: Scenario, port: int, decisions: str,
                  overrides: dict[str, dict[str, Any]] | None = None) -> config_mod.Config:
    """The daemon's config for a scenario: its turn rate and the paper's domain sizes
    (``overrides``: section -> key -> value, applied last)."""
    from evoguard.sim import domain_for

    dom = domain_for(scn, "ellipse")
    own = scn.ownship
    raw: dict[str, dict[str, Any]] = {
        "link": {"connect": f"udpin:127.0.0.1:{port}"},
        "avoid": {"turn_rate_deg_s": own.turn_rate_deg_s, "tau_s": scn.tau_s,
                  "own_a_m": dom.a_m, "own_b_m": dom.b_m,
                  "intruder_a_m": dom.a_m, "intruder_b_m": dom.b_m},
        "log": {"decisions": decisions},
        # The scenario's swarm vehicles report themselves over MAVLink (GLOBAL_POSITION_INT
        # from their own system id): an integrator lists those ids; the demo lists the mock's.
        "traffic": {"trusted_sysids": swarm_sysids(scn)},
    }
    for section, values in (overrides or {}).items():
        raw.setdefault(section, {}).update(values)
    return config_mod.from_mapping(raw, f"(demo: {scn.name})")


def duration_s(scn: Scenario) -> float:
    """Long enough for the own-ship to fly to its goal and a little beyond."""
    own = scn.ownship
    if own.goal_x_east_m is None:
        return 60.0
    dist = math.hypot(own.goal_x_east_m - own.x_east_m, own.goal_y_north_m - own.y_north_m)
    return dist / own.speed_m_s * 1.5 + 10.0


def score(truth: Path, scn: Scenario, dom_a: float, dom_b: float) -> dict[str, Any]:
    """Separation and intrusion from the mock's ground truth, with the daemon's domains."""
    by_t: dict[float, dict[str, dict[str, Any]]] = defaultdict(dict)
    for line in truth.read_text().splitlines():
        r = json.loads(line)
        by_t[r["t_s"]][r["id"]] = r
    own_id = scn.ownship.id
    q_of = lambda r: shape_matrix(dom_a, dom_b, to_paper_heading(r["course_deg"]))  # noqa: E731
    min_sep = min_gap = math.inf
    cross = 0.0
    own0 = scn.ownship
    for _t, rows in sorted(by_t.items()):
        a = rows.get(own_id)
        if a is None:
            continue
        cross = max(cross, _cross_track(a, own0))
        for vid, b in rows.items():
            if vid == own_id:
                continue
            rel = (b["x_east_m"] - a["x_east_m"], b["y_north_m"] - a["y_north_m"])
            min_sep = min(min_sep, math.hypot(*rel))
            if abs(b["alt_m"] - a["alt_m"]) < 30.0:
                min_gap = min(min_gap, separation_margin_m(rel, [q_of(a), q_of(b)]))
    t_end = max(by_t) if by_t else 0.0
    return {"min_separation_m": min_sep, "min_domain_gap_m": min_gap,
            "max_cross_track_m": cross, "sim_time_s": t_end}


def _cross_track(a: dict[str, Any], own: Any) -> float:
    if own.goal_x_east_m is None:
        return 0.0
    dx, dy = own.goal_x_east_m - own.x_east_m, own.goal_y_north_m - own.y_north_m
    n = math.hypot(dx, dy) or 1.0
    px, py = a["x_east_m"] - own.x_east_m, a["y_north_m"] - own.y_north_m
    return abs(px * dy - py * dx) / n


class DemoError(EvoguardError):
    """The demo could not be flown (the mock vehicle died, or wrote no ground truth)."""


async def _fly(cfg: config_mod.Config, speedup: float, wall_s: float,
               start_vehicle: Callable[[], subprocess.Popen[str]],
               during: Callable[[Any], Awaitable[None]] | None = None,
               tlog: str | None = None) -> dict[str, Any]:
    """Make the daemon ready (kernels compiled or loaded, socket bound), then start the vehicle
    and fly until ``wall_s`` has passed or the vehicle dies (issue 14: a cold first run compiled
    the kernels while the mock already flew, and the daemon's first decision came after the
    encounter)."""
    from companion.clock import Clock
    from companion.command import Control
    from companion.daemon import Daemon
    from companion.recording import MicrosecondClock, Recorder

    daemon = await Daemon.create(cfg, clock=(MicrosecondClock if tlog else Clock)(speedup))
    rec = Recorder.attach(tlog, daemon) if tlog else None
    mock = start_vehicle()
    control_s = 0.0
    died: int | None = None

    async def watch() -> None:
        nonlocal control_s, died
        step = 0.05
        t_end = asyncio.get_running_loop().time() + wall_s
        while asyncio.get_running_loop().time() < t_end:
            await asyncio.sleep(step)
            if mock.poll() is not None:  # a dead vehicle ends the demo at once
                died = mock.returncode
                break
            c = daemon.commander
            if c is not None and c.state is Control.ACTIVE:
                control_s += step * speedup
        daemon.stop()

    watcher = asyncio.ensure_future(watch())
    extra = asyncio.ensure_future(during(daemon)) if during is not None else None
    try:
        await daemon.run(install_signals=False)
    finally:
        if rec is not None:
            rec.close()
    await watcher
    if extra is not None:
        if not extra.done():
            extra.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await extra
    c = daemon.commander
    return {"took_control": c is not None and c.takeovers > 0,
            "handed_back": c is not None and c.handbacks > 0 and c.state is Control.IDLE,
            "setpoints_sent": 0 if c is None else c.setpoints_sent,
            "time_in_control_s": control_s, "collisions_sent": daemon.collisions_sent,
            "decisions_logged": 0 if daemon.decisions is None else daemon.decisions.lines,
            "autopilot": "-" if c is None else c.flavour.kind.value, "daemon": daemon,
            "mock_died": died}


def run_demo(name: str, speedup: float, autopilot: str | None = None,
             workdir: str | None = None, *, mock_args: Sequence[str] = (),
             overrides: dict[str, dict[str, Any]] | None = None,
             during: Callable[[Any], Awaitable[None]] | None = None,
             sim_s: float | None = None, keep: dict[str, Any] | None = None,
             tlog: str | None = None) -> DemoResult:
    """Fly ``name`` with the mock (a subprocess) and the daemon (here); score on truth.

    Test hooks: ``mock_args`` extra mock flags (faults, a GCS endpoint...), ``overrides`` of the
    daemon config, ``during(daemon)`` a coroutine run alongside, ``keep`` receives the daemon.
    ``tlog``: record the daemon's link to this file (see companion.recording).
    """
    scn = scenario_mod.load(name)
    tmp = Path(workdir or tempfile.mkdtemp(prefix="evoguard-demo-"))
    tmp.mkdir(parents=True, exist_ok=True)
    truth, decisions = tmp / "truth.jsonl", tmp / "decisions.jsonl"
    for old in (truth, decisions):  # a reused workdir: this run's files only (the log appends)
        old.unlink(missing_ok=True)
    port = free_udp_port()
    cfg = daemon_config(scn, port, str(decisions), overrides)
    sim_s = sim_s or duration_s(scn)
    # The mock outlives the daemon (stopped below once the daemon is done): the daemon's
    # shutdown hand-back reaches a live vehicle, and the end of the run is not a link loss.
    # ``-P``: the working directory is not put on sys.path, so a folder named like one of our
    # packages there (the parent of a clone holds ``evoguard/``) cannot shadow it (issue 14).
    cmd = [sys.executable, "-P", "-m", "sitl_mock", "--scenario", name,
           "--speedup", str(speedup),
           "--duration", f"{sim_s + 30.0 * max(speedup, 1.0):.1f}",
           "--endpoint", f"udpout:127.0.0.1:{port}",
           "--truth", str(truth), *mock_args]
    if autopilot:
        cmd += ["--autopilot", autopilot]
    mock_log = (tmp / "mock.log").open("w")
    procs: list[subprocess.Popen[str]] = []

    def start_vehicle() -> subprocess.Popen[str]:
        procs.append(subprocess.Popen(cmd, stdout=mock_log, stderr=subprocess.STDOUT,
                                      text=True))
        return procs[0]

    try:
        flown = asyncio.run(_fly(cfg, speedup, sim_s / speedup + 0.5, start_vehicle, during,
                                 tlog))
        if keep is not None:
            keep["daemon"] = flown["daemon"]
            keep["truth"] = truth
            keep["decisions"] = decisions
        for mock in procs:
            if mock.poll() is None:
                mock.send_signal(signal.SIGTERM)  # stops cleanly and closes its truth file
            mock.wait(timeout=30)
    finally:
        for mock in procs:
            if mock.poll() is None:
                mock.terminate()
                mock.wait(timeout=10)
        mock_log.close()
    said = _last_words(tmp / "mock.log")
    if flown["mock_died"] is not None:
        raise DemoError(f"the mock vehicle exited (code {flown['mock_died']}) before the end of "
                        f"the run: {said or 'no output'} (log: {tmp / 'mock.log'})")
    if not truth.exists() or not truth.stat().st_size:
        raise DemoError(f"the mock wrote no ground truth; it said: {said or 'nothing'}")
    s = score(truth, scn, cfg.avoid["own_a_m"], cfg.avoid["own_b_m"])
    intrusion = s["min_domain_gap_m"] < 0.0
    resolved = (not intrusion and flown["took_control"] and flown["handed_back"])
    return DemoResult(scn.name, flown["autopilot"], resolved, intrusion, s["min_separation_m"],
                      s["min_domain_gap_m"], s["max_cross_track_m"], flown["time_in_control_s"],
                      flown["setpoints_sent"], flown["handed_back"], flown["took_control"],
                      flown["collisions_sent"], flown["decisions_logged"], s["sim_time_s"])


def _last_words(log_file: Path) -> str:
    """The mock's last meaningful output line (its one-line error, or a traceback's last)."""
    lines = [ln.strip() for ln in log_file.read_text(errors="replace").splitlines() if ln.strip()]
    return lines[-1][-300:] if lines else ""


def format_result(r: DemoResult) -> str:
    rows = [("scenario", r.scenario), ("autopilot", r.autopilot),
            ("resolved", "yes" if r.resolved else "NO"),
            ("domain intrusion", "YES" if r.intrusion else "no"),
            ("min separation (m)", f"{r.min_separation_m:.1f}"),
            ("min domain gap (m)", f"{r.min_domain_gap_m:.1f}"),
            ("max cross-track (m)", f"{r.max_cross_track_m:.1f}"),
            ("time in control (s)", f"{r.time_in_control_s:.1f}"),
            ("setpoints sent", str(r.setpoints_sent)),
            ("handed back", "yes" if r.handed_back else "no"),
            ("COLLISION reports", str(r.collisions_sent)),
            ("decision log lines", str(r.decisions_logged)),
            ("simulated time (s)", f"{r.sim_time_s:.1f}")]
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k.ljust(w)}  {v}" for k, v in rows)


def as_json(r: DemoResult) -> str:
    return json.dumps(asdict(r), indent=2)
