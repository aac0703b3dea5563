"""The avoidance daemon: one TaskGroup owning the reader, the decision ticker, the setpoint
streamer and our heartbeat. SIGINT/SIGTERM stop it in order: hand control back, flush the
decision log, close the link.

State is explicit (:class:`LinkState`, the commander's :class:`~companion.command.Control`) and
shown by ``repr``. Every time comes from the injected :class:`~companion.clock.Clock`.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import math
import signal
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.clock import Clock
from companion.command import Commander, Control, Target
from companion.config import Config
from companion.decision_log import DecisionLog
from companion.errors import LinkLost
from companion.flavours import identify
from companion.link import Link, MavlinkLink
from companion.planner import Planner, Tick
from companion.report import Throttle, closest_approach, collision_message, statustext
from companion.tracks import TrackConfig, TrackTable

log = logging.getLogger("evoguard")


class LinkState(str, enum.Enum):
    WAITING = "waiting"      # no autopilot heartbeat yet
    CONNECTED = "connected"
    LOST = "lost"            # heartbeats stopped; waiting for them to return


class Daemon:
    """Build with :meth:`create`; run with :meth:`run`; stop with :meth:`stop`."""

    def __init__(self, cfg: Config, link: Link, clock: Clock) -> None:
        self.cfg, self.link, self.clock = cfg, link, clock
        tr = cfg.traffic
        self.tracks = TrackTable(TrackConfig(
            own_icaos=frozenset({tr["own_icao"]} - {0}), max_tracks=tr["max_tracks"],
            expiry_s=tr["expiry_s"], max_speed_m_s=tr["max_speed_m_s"],
            traffic_sysids=frozenset(tr["trusted_sysids"]) or None,
            adsb_position_bound_m=tr["adsb_position_bound_m"],
            adsb_velocity_bound_m_s=tr["adsb_velocity_bound_m_s"]))
        self.planner = Planner(cfg)
        self.state = LinkState.WAITING
        self.commander: Commander | None = None
        self.autopilot: tuple[int, int] | None = None
        self.last_heartbeat_s: float | None = None
        self.last_tick: Tick | None = None
        self.ticks = 0
        self.collisions_sent = 0
        self.link_changes: list[tuple[float, str]] = []
        self._stop = asyncio.Event()
        self._outbox: list[Any] = []
        self._collision_th = Throttle(1.0 / cfg.report["collision_rate_hz"])
        self._text_th = Throttle(cfg.report["statustext_min_interval_s"])
        self.decisions = (DecisionLog(cfg.log["decisions"], cfg.log["max_bytes"],
                                      cfg.log["backups"]) if cfg.log["decisions"] else None)

    def __repr__(self) -> str:
        hb = "-" if self.last_heartbeat_s is None else f"{self.clock() - self.last_heartbeat_s:.1f}s"
        ctl = "-" if self.commander is None else self.commander.state.value
        return (f"<Daemon link={self.state.value} heartbeat_age={hb} control={ctl} "
                f"tracks={len(self.tracks)} ticks={self.ticks}>")

    @classmethod
    async def create(cls, cfg: Config, link: Link | None = None,
                     clock: Clock | None = None) -> Daemon:
        clock = clock or Clock()
        if link is None:
            link = await MavlinkLink.create(cfg.link["connect"], clock=clock,
                                            sysid=cfg.link["sysid"] or 1,
                                            compid=cfg.link["compid"])
        return cls(cfg, link, clock)

    # -- lifecycle ------------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop.set()

    async def run(self, *, install_signals: bool = True) -> None:
        loop = asyncio.get_running_loop()
        if install_signals:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.add_signal_handler(sig, self.stop)
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [tg.create_task(self._reader()), tg.create_task(self._ticker()),
                         tg.create_task(self._streamer()), tg.create_task(self._heartbeat())]
                await self._stop.wait()
                for t in tasks:
                    t.cancel()
        finally:
            await self._shutdown()
            if install_signals:
                for sig in (signal.SIGINT, signal.SIGTERM):
                    loop.remove_signal_handler(sig)

    async def _shutdown(self) -> None:
        """Hand control back, flush logs, close the link (shielded from cancellation)."""
        c = self.commander
        with contextlib.suppress(Exception):
            if c is not None and c.state in (Control.ACTIVE, Control.TAKING_OVER,
                                             Control.PRESTREAM) and c.handback_mode is not None:
                await self.link.send(c.set_mode(c.handback_mode))
                await self.link.send(statustext(M.MAV_SEVERITY_WARNING,
                                                "evoguard: stopping, control handed back"))
                log.warning("stopping while in control: requested %s",
                            c.flavour.mode_name(c.handback_mode))
        if self.decisions is not None:
            self.decisions.close()
        await self.link.close()

    # -- tasks ----------------------------------------------------------------------------------
    async def _reader(self) -> None:
        while True:
            try:
                r = await self.link.recv()
            except LinkLost:
                log.error("link closed: %s", self.link)
                await self.clock.sleep(1.0)
                continue
            try:
                self._on_message(r.msg, r.t_rx_s)
            except Exception:  # noqa: BLE001 - one bad message never stops the reader
                log.exception("message %s dropped", r.msg.get_type())
            await self._flush()

    def _on_message(self, msg: Any, t: float) -> None:
        self.tracks.on_message(msg, t)
        if msg.get_type() != "HEARTBEAT":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.autopilot is None:
            self._maybe_adopt(msg, src, t)
        if src == self.autopilot:
            self.last_heartbeat_s = t
            if self.state is not LinkState.CONNECTED:
                self._connected(t)
            assert self.commander is not None
            self.commander.on_heartbeat(msg.custom_mode, t)
            self._emit_events(t)

    def _maybe_adopt(self, msg: Any, src: tuple[int, int], t: float) -> None:
        want = self.cfg.link["target_sysid"]
        flavour = identify(msg.autopilot, msg.type)
        if flavour is None or (want and src[0] != want):
            return
        self.autopilot = src
        self.tracks.set_autopilot(*src)
        enc = getattr(self.link, "encoder", None)
        if enc is not None and not self.cfg.link["sysid"]:
            enc.srcSystem = src[0]
        cmd_cfg = dict(self.cfg.command, clear_hold_s=self.cfg.avoid["clear_hold_s"])
        self.commander = Commander(flavour, src[0], src[1], cmd_cfg)
        log.info("autopilot %s/%s: %s", src[0], src[1], flavour.kind.value)

    def _connected(self, t: float) -> None:
        was = self.state
        self.state = LinkState.CONNECTED
        log.info("link %s (was %s)", self.state.value, was.value)
        if was is LinkState.LOST and self.commander is not None:
            self.commander.link_restored(t)
        self.link_changes.append((t, self.state.value))
        rate = self.cfg.link["position_rate_hz"]
        assert self.autopilot is not None
        for msg_id, hz in ((M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, rate),
                           (M.MAVLINK_MSG_ID_ADSB_VEHICLE, 0.0)):
            interval = 0.0 if hz == 0 else 1e6 / hz  # 0: the autopilot's default rate
            self._send_soon(M.MAVLink_command_long_message(
                *self.autopilot, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval,
                0, 0, 0, 0, 0))

    async def _ticker(self) -> None:
        tau = self.cfg.tau_s
        next_t = self.clock()
        while True:
            next_t += tau
            await self.clock.sleep_until(next_t)
            now = self.clock()
            if now - next_t > tau:  # we fell behind (loaded CPU): skip, never burst
                next_t = now
            self._check_link(now)
            await self._tick(now)
            await self._flush()

    def _check_link(self, now: float) -> None:
        if self.state is not LinkState.CONNECTED or self.last_heartbeat_s is None:
            return
        if now - self.last_heartbeat_s > self.cfg.link["heartbeat_timeout_s"]:
            self.state = LinkState.LOST
            self.link_changes.append((now, self.state.value))
            log.error("link lost: no heartbeat for %.1f s", now - self.last_heartbeat_s)
            if self.commander is not None:
                self.commander.link_lost(now)
                self._emit_events(now)

    async def _tick(self, now: float) -> None:
        self.tracks.expire(now)
        tick = self.planner.tick(self.tracks.snapshot(now))
        self.last_tick = tick
        self.ticks += 1
        c = self.commander
        active = self.cfg.avoid["mode"] == "active" and self.state is LinkState.CONNECTED
        if c is not None and active:
            target = None
            if tick.decision is not None:
                d = tick.decision
                target = Target(d.heading_rad, d.speed_m_s, d.climb_m_s)
            for m in c.update(tick.want_control, target, now):
                await self.link.send(m)
            self._emit_events(now)
        await self._report(tick, now)
        if self.decisions is not None and tick.near:
            rec = tick.record()
            rec["control"] = None if c is None else c.state.value
            rec["link"] = self.state.value
            self.decisions.write(rec)

    async def _report(self, tick: Tick, now: float) -> None:
        if tick.own is None or self.state is not LinkState.CONNECTED:
            return
        own = tick.own
        commanding = (self.commander is not None and self.commander.state is Control.ACTIVE)
        for t in tick.near:
            entry = tick.entry_s.get(t.id, math.inf)
            if not math.isfinite(entry) or not self._collision_th.allow(t.id, now):
                continue
            cpa = closest_approach((t.x_m - own.x_m, t.y_m - own.y_m),
                                   (t.east_m_s - own.east_m_s, t.north_m_s - own.north_m_s),
                                   t.z_m - own.z_m, t.up_m_s - own.climb_m_s)
            row = tick.right_of_way.get(t.id)
            action = (M.MAV_COLLISION_ACTION_MOVE_HORIZONTALLY
                      if commanding and row is not None and row.own_yields
                      else M.MAV_COLLISION_ACTION_REPORT)
            threat = (M.MAV_COLLISION_THREAT_LEVEL_HIGH if entry < 30.0
                      else M.MAV_COLLISION_THREAT_LEVEL_LOW)
            await self.link.send(collision_message(t.id, cpa, action, threat))
            self.collisions_sent += 1

    def _emit_events(self, now: float) -> None:
        if self.commander is None:
            return
        for ev in self.commander.events:
            log.warning("%s", ev.text)
            if self._text_th.allow(ev.text, now):
                self._send_soon(statustext(ev.severity, ev.text))
        self.commander.events.clear()

    def _send_soon(self, msg: Any) -> None:
        """Queue a message from synchronous code; the next :meth:`_flush` sends it."""
        self._outbox.append(msg)

    async def _flush(self) -> None:
        while self._outbox:
            await self.link.send(self._outbox.pop(0))

    async def _streamer(self) -> None:
        period = 1.0 / self.cfg.command["setpoint_rate_hz"]
        while True:
            await self.clock.sleep(period)
            c = self.commander
            if c is None or self.state is not LinkState.CONNECTED:
                continue
            sp = c.setpoint(int(self.clock() * 1000))
            if sp is not None:
                await self.link.send(sp)

    async def _heartbeat(self) -> None:
        while True:
            await self.link.send(M.MAVLink_heartbeat_message(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0,
                M.MAV_STATE_ACTIVE, 3))
            await self.clock.sleep(1.0)
