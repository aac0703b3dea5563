"""The avoidance daemon: :class:`~companion.core.Core` driven by sockets and the clock.

One TaskGroup owns the reader, the decision ticker, the setpoint streamer and our heartbeat.
SIGINT/SIGTERM stop it in order: hand control back, flush the decision log, close the link.
Every time comes from the injected :class:`~companion.clock.Clock`.

Issue 11 (docs/daemon.md, "Lifecycle rules (issue 11)"): stopping hands back (to the hold mode
while a conflict is active) and keeps reading until the autopilot's HEARTBEAT confirms it,
retrying, for at most ``command.handback_timeout_s``; a tcp:/serial link that closes is reopened
with backoff, and after ``link.reconnect_timeout_s`` without it the daemon stops with
:attr:`Daemon.exit_code` 1 (systemd's Restart=on-failure starts it again).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import signal
import time
from collections import Counter, deque
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.clock import Clock
from companion.config import Config
from companion.core import Core, LinkState
from companion.decision_log import DecisionLog
from companion.errors import LinkLost
from companion.report import statustext
from companion.handback_state import HandbackStore
from companion.link import Link, LinkGone, MavlinkLink
from companion.sdnotify import Notifier, Watchdog, watchdog_period_s
from companion.security import SourceFilter, load_key, setup_signing

log = logging.getLogger("evoguard")
#: How often the counts of rejected input are summarised (when anything new was refused).
REJECTS_EVERY_S = 60.0

__all__ = ["Daemon", "LinkState"]


def _warm_up_kernels() -> None:
    """Compile (or load from numba's cache) evo's kernels before the first tick, not in it:
    a first compile takes seconds, far longer than tau. Says which path decisions take."""
    from evo import kernels

    t0 = time.perf_counter()
    kernels.warm_up()
    if kernels.AVAILABLE:
        log.info("evo kernels ready (compiled, %.1f s)", time.perf_counter() - t0)
    else:
        log.warning("evo kernels off, decisions use the Python path (3-10x slower): %s",
                    kernels.WHY_NOT)


class Daemon:
    """Build with :meth:`create`; run with :meth:`run`; stop with :meth:`stop`."""

    def __init__(self, cfg: Config, link: Link, clock: Clock) -> None:
        self.cfg, self.link, self.clock = cfg, link, clock
        decisions = (DecisionLog(cfg.log["decisions"], cfg.log["max_bytes"], cfg.log["backups"])
                     if cfg.log["decisions"] else None)
        store = (HandbackStore(cfg.log["state_dir"], cfg.log["state_max_age_s"])
                 if cfg.log["state_dir"] else None)
        self.core = Core(cfg, decisions, store)
        self._stop = asyncio.Event()
        #: 0 after a stop by signal or stop(); 1 when the link could not come back (issue 11).
        self.exit_code = 0
        self._handed_back = False
        #: Wall-clock seconds each tick took (compute + sends), the last 10,000 (benchmarks).
        self.tick_seconds: deque[float] = deque(maxlen=10_000)
        # Issue 7: who may talk to us (companion/security.py) and systemd's notify/watchdog.
        sec = cfg.security
        self.filter = SourceFilter(target_sysid=cfg.link["target_sysid"],
                                   adsb_sysids=frozenset(sec["adsb_sysids"]),
                                   traffic_sysids=frozenset(cfg.traffic["trusted_sysids"]),
                                   allowed_peers=tuple(sec["allowed_peers"]))
        self._rejects_next_s = -math.inf
        self._rejects_said: Counter[str] = Counter()
        self.notifier = Notifier()
        self.watchdog = Watchdog(self.notifier, watchdog_period_s(), cfg.tau_s)
        self._notified: tuple[str, str] | None = None
        if hasattr(link, "lock_peer"):
            link.lock_peer = True
        if sec["signing_key_file"] and hasattr(link, "encoder"):
            setup_signing(link.encoder, link.parser, load_key(sec["signing_key_file"]),
                          required=sec["require_signing"], link_id=sec["link_id"],
                          rejects=self.filter.rejects)

    def __repr__(self) -> str:
        c = self.core
        hb = "-" if c.last_heartbeat_s is None else f"{self.clock() - c.last_heartbeat_s:.1f}s"
        ctl = "-" if c.commander is None else c.commander.state.value
        return (f"<Daemon link={c.state.value} heartbeat_age={hb} control={ctl} "
                f"tracks={len(c.tracks)} ticks={c.ticks}>")

    # Views of the core that callers and tests read.
    commander = property(lambda self: self.core.commander)
    state = property(lambda self: self.core.state)
    tracks = property(lambda self: self.core.tracks)
    ticks = property(lambda self: self.core.ticks)
    collisions_sent = property(lambda self: self.core.collisions_sent)
    link_changes = property(lambda self: self.core.link_changes)
    decisions = property(lambda self: self.core.decisions)
    last_tick = property(lambda self: self.core.last_tick)

    @classmethod
    async def create(cls, cfg: Config, link: Link | None = None,
                     clock: Clock | None = None) -> Daemon:
        clock = clock or Clock()
        _warm_up_kernels()
        if link is None:
            kw = {"clock": clock, "sysid": cfg.link["sysid"] or 1, "compid": cfg.link["compid"]}
            ml = MavlinkLink.unopened(cfg.link["connect"], **kw)
            if not ml.reopenable:  # UDP: a bind either works now or is a config error
                ml = await MavlinkLink.create(cfg.link["connect"], **kw)
            link = ml
        daemon = cls(cfg, link, clock)
        if getattr(link, "reopenable", False) and not link.is_open:
            # Issue 11: a peer not there yet (SITL or router still starting) is waited for,
            # as a closed one is; LinkGone after link.reconnect_timeout_s.
            await daemon._reconnect(first=True)
        return daemon

    # -- lifecycle ------------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop.set()

    def _on_signal(self, sig: int) -> None:
        log.warning("%s received: stopping (%s)", signal.Signals(sig).name, self._status_text())
        self.stop()

    async def run(self, *, install_signals: bool = True) -> None:
        loop = asyncio.get_running_loop()
        if install_signals:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.add_signal_handler(sig, self._on_signal, sig)
        try:
            async with asyncio.TaskGroup() as tg:
                reader, beat = tg.create_task(self._reader()), tg.create_task(self._heartbeat())
                deciding = [tg.create_task(self._ticker()), tg.create_task(self._streamer())]
                await self._stop.wait()
                for t in deciding:
                    t.cancel()
                self.notifier.stopping(f"stopping: {self._status_text()}")
                # Issue 11: the reader keeps running, so the HEARTBEAT can confirm the mode.
                await self._hand_back()
                reader.cancel()
                beat.cancel()
        finally:
            await asyncio.shield(self._shutdown())
            if install_signals:
                for sig in (signal.SIGINT, signal.SIGTERM):
                    loop.remove_signal_handler(sig)

    async def _hand_back(self) -> None:
        """Request the hand-back (Core.shutdown_messages picks the mode) and wait for the
        autopilot's HEARTBEAT to show it, retrying, at most command.handback_timeout_s."""
        self._handed_back = True
        for m in self.core.shutdown_messages(self.clock()):
            await self.link.send(m)
        c = self.core.commander
        if not self.core.handing_back or c is None:
            return
        mode = c.flavour.mode_name(c.handing_to) if c.handing_to is not None else "-"
        limit = self.cfg.command["handback_timeout_s"]
        t0 = self.clock()
        while self.core.handing_back and self.clock() - t0 < limit:
            if getattr(self.link, "is_open", True) is False:
                break  # nobody to tell: the autopilot's own failsafe applies
            await self.clock.sleep(0.05)
            for m in self.core.shutdown_retry(self.clock()):
                await self.link.send(m)
        if self.core.handing_back:
            text = f"evoguard: stopping, {mode} not confirmed within {limit:.0f} s"
            log.error("%s; closing the link", text)
            with contextlib.suppress(Exception):
                await self.link.send(statustext(M.MAV_SEVERITY_CRITICAL, text))
        else:
            log.info("stopping: %s confirmed by the autopilot after %.1f s", mode,
                     self.clock() - t0)
        with contextlib.suppress(Exception):
            await self._flush()

    async def _shutdown(self) -> None:
        """Flush logs, close the link (after :meth:`_hand_back`; if the task group failed
        before it, the hand-back request still goes out once)."""
        if not self._handed_back:
            self.notifier.stopping(f"stopping: {self._status_text()}")
            with contextlib.suppress(Exception):
                for m in self.core.shutdown_messages(self.clock()):
                    await self.link.send(m)
        if self.core.decisions is not None:
            self.core.decisions.close()
        await self.link.close()
        self.notifier.close()

    async def _reconnect(self, first: bool = False) -> None:
        """Reopen a tcp:/serial link with backoff (0.5 s doubling to 5 s). One line when it
        starts, one per 10 s of failures, one when it is back; LinkGone after
        link.reconnect_timeout_s."""
        ep = getattr(self.link, "endpoint", self.link)
        limit = self.cfg.link["reconnect_timeout_s"]
        if first:
            log.info("connecting to %s (for up to %.0f s)", ep, limit)
        else:
            log.error("link %s closed by the peer; reconnecting for up to %.0f s", ep, limit)
        t0 = self.clock()
        delay, attempts, said, why = 0.5, 0, -math.inf, ""
        while True:
            attempts += 1
            try:
                await asyncio.wait_for(self.link.reopen(), timeout=5.0)
                break
            except (OSError, asyncio.TimeoutError) as exc:
                errno = getattr(exc, "errno", None)
                why = os.strerror(errno) if errno else (str(exc) or type(exc).__name__)
            now = self.clock()
            if now - t0 + delay > limit:
                raise LinkGone(str(ep), limit, f"{attempts} attempts, last: {why}")
            if now - said >= 10.0:
                log.warning("link %s: not up yet (%s; %d attempt(s) in %.0f s)", ep, why,
                            attempts, now - t0)
                said = now
            await self.clock.sleep(delay)
            delay = min(2 * delay, 5.0)
        log.info("link %s %s after %.1f s (%d attempt(s))", ep,
                 "connected" if first else "reconnected", self.clock() - t0, attempts)
        if not first:
            self.core.link_reset(self.clock())

    # -- systemd (issue 7) ----------------------------------------------------------------------
    def _status_text(self) -> str:
        c = self.core
        ctl = "-" if c.commander is None else c.commander.state.value
        return (f"link {c.state.value}, control {ctl}, {len(c.tracks)} tracks, "
                f"{self.filter.rejects.total()} rejected")

    def _notify_tick(self, tick_wall_s: float) -> None:
        """READY=1 once the autopilot link is up, STATUS= on a state change, WATCHDOG=1 while
        the decision loop keeps ticking on time (called by the ticker, in the event loop)."""
        c = self.core
        key = (c.state.value, "-" if c.commander is None else c.commander.state.value)
        if key != self._notified:
            if self._notified is None or self._notified[0] == LinkState.WAITING.value:
                if c.state is LinkState.CONNECTED:
                    self.notifier.ready(self._status_text())
                else:
                    self.notifier.status(self._status_text())
            else:
                self.notifier.status(self._status_text())
            self._notified = key
        self.watchdog.on_tick(time.monotonic(), c.ticks, tick_wall_s)

    def _accept(self, r: Any) -> bool:
        """The source filter (companion/security.py); the autopilot's address becomes our
        reply address only from a message that passed it."""
        addr = getattr(r, "addr", None)
        if self.filter.check(r.msg, addr, self.core.autopilot,
                             self.core.state is LinkState.CONNECTED) is not None:
            return False
        return True

    def _follow_autopilot(self, r: Any) -> None:
        addr = getattr(r, "addr", None)
        src = (r.msg.get_srcSystem(), r.msg.get_srcComponent())
        if addr is not None and src == self.core.autopilot and hasattr(self.link, "set_peer"):
            self.link.set_peer(addr)

    async def _flush(self) -> None:
        enc = getattr(self.link, "encoder", None)
        hint = self.core.srcsystem_hint
        if enc is not None and hint is not None and not self.cfg.link["sysid"]:
            enc.srcSystem = hint
        for m in self.core.take_outbox():
            await self.link.send(m)

    # -- tasks ----------------------------------------------------------------------------------
    async def _reader(self) -> None:
        while True:
            try:
                r = await self.link.recv()
            except LinkLost:
                if self._stop.is_set():
                    return
                if not getattr(self.link, "reopenable", False):
                    log.error("link %s closed", getattr(self.link, "endpoint", "?"))
                    await self.clock.sleep(1.0)
                    continue
                try:
                    await self._reconnect()
                except LinkGone as exc:
                    # Issue 11: exit non-zero so systemd's Restart=on-failure acts.
                    log.error("%s; exiting (exit code 1) for a restart", exc)
                    self.exit_code = 1
                    self.stop()
                    return
                continue
            if not self._accept(r):
                continue
            try:
                self.core.on_message(r.msg, r.t_rx_s)
            except Exception:  # noqa: BLE001 - one bad message never stops the reader
                log.exception("message %s dropped", r.msg.get_type())
            self._follow_autopilot(r)
            await self._flush()

    async def _ticker(self) -> None:
        tau = self.cfg.tau_s
        next_t = self.clock()
        while True:
            next_t += tau
            await self.clock.sleep_until(next_t)
            now = self.clock()
            if now - next_t > tau:  # we fell behind (loaded CPU): skip, never burst
                next_t = now
            t0 = time.perf_counter()
            self.core.tick(now)
            await self._flush()
            self.tick_seconds.append(time.perf_counter() - t0)
            self._notify_tick(self.tick_seconds[-1])
            self._summarise_rejects(now)

    def _summarise_rejects(self, now: float) -> None:
        """Issue 14: what was refused (bad frames, strangers, invalid reports) is counted
        everywhere but was never said: one line per REJECTS_EVERY_S when anything new."""
        if now < self._rejects_next_s:
            return
        self._rejects_next_s = now + REJECTS_EVERY_S
        counts: Counter[str] = Counter(self.filter.rejects.by_reason())
        counts.update(self.core.tracks.rejects.counter.by_reason())
        stats = getattr(self.link, "stats", None)
        if stats is not None and stats.bad_data:
            counts["undecodable frames"] = stats.bad_data
        new = counts - self._rejects_said
        self._rejects_said = counts
        if new:
            parts = ", ".join(f"{k} {n}" for k, n in new.most_common())
            log.warning("rejected in the last %.0f s: %d (%s)", REJECTS_EVERY_S,
                        sum(new.values()), parts)

    async def _streamer(self) -> None:
        """Setpoints at command.setpoint_rate_hz on an absolute schedule (issue 14: sleeping a
        period after each send ran ~25 % slow at 10x, and a replay's count of the setpoints
        the daemon would send did not match the recording); behind by more than a period
        (loaded CPU), it skips ahead rather than bursting."""
        period = 1.0 / self.cfg.command["setpoint_rate_hz"]
        next_t = self.clock()
        while True:
            next_t += period
            await self.clock.sleep_until(next_t)
            now = self.clock()
            if now - next_t > period:
                next_t = now
            sp = self.core.setpoint(now)
            if sp is not None:
                await self.link.send(sp)

    async def _heartbeat(self) -> None:
        while True:
            await self.link.send(M.MAVLink_heartbeat_message(
                M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0,
                M.MAV_STATE_ACTIVE, 3))
            await self.clock.sleep(1.0)


