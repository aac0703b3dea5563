"""The mock vehicle: one simulation loop, its endpoints, and the dispatch of what arrives.

``Mock.run`` owns everything in one ``asyncio.TaskGroup``: the simulation loop (physics at
``physics_dt_s`` of simulated time, paced at ``speedup`` x wall time) and the stop watcher.
Datagrams are handled in the endpoints' callbacks, between steps; replies go out at once.
"""

from __future__ import annotations

import asyncio
import logging
import math
import random
import time
from typing import Any

from evo import kinematics
from sitl_mock import commands, mission, params, telemetry
from sitl_mock.endpoints import Channel, link_faults, make_endpoint
from sitl_mock.faults import VehicleFaults
from sitl_mock.flavours import Behaviour, Mode, flavour
from sitl_mock.geo import Origin
from sitl_mock.mission import MissionStore
from sitl_mock.params import ParamTable
from sitl_mock.setpoints import Pose, Rejected, parse_global, parse_local
from sitl_mock.streams import DEFAULT_RATES_HZ, Schedule
from sitl_mock.traffic import Intruder
from sitl_mock.truth import TruthWriter, row
from sitl_mock.vehicle import MissionItem, Vehicle
from sitl_mock.wire import M, MAVLinkMessage

log = logging.getLogger("sitl_mock")

#: Rate limit of log lines about bad input (wall seconds between lines of one kind).
LOG_EVERY_S = 5.0
COMPID = 1


class RateLimitedLog:
    """Counts events by kind; logs the first and then at most one line per ``LOG_EVERY_S``."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self._last: dict[str, float] = {}

    def __call__(self, kind: str, detail: str, level: int = logging.WARNING) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = time.monotonic()
        if now - self._last.get(kind, -math.inf) >= LOG_EVERY_S:
            self._last[kind] = now
            log.log(level, "%s (%d so far): %s", kind, self.counts[kind], detail)


class Mock:
    """A MAVLink vehicle with scripted traffic. Build from a ``MockConfig``, then ``run``."""

    def __init__(self, config) -> None:
        self.config = config
        scn = config.scenario
        self.origin = Origin(**scn.origin)
        self.rng = random.Random(config.seed)
        self.flavour = flavour(config.autopilot, config.frame)
        self.sysid = config.sysid
        self.dt_s = config.dt_s
        self.t_s = 0.0
        self.step_no = 0
        self.boot_t_s = 0.0
        self.rebooting = False
        self._reboot_until_s: float | None = None
        self.vehicle = self._make_vehicle()
        self.intruders = [Intruder.create(s, k) for k, s in enumerate(scn.intruders)]
        self.mission = MissionStore(self.origin)
        self._scenario_mission()
        self.faults = VehicleFaults.from_table(config.faults)
        self.endpoints = [make_endpoint(s, link_faults(s, config.faults, self.rng),
                                      self._on_message, lambda: self.t_s, config.speedup,
                                      self._on_bad_frame)
                          for s in config.endpoints]
        self.schedules = {ep: Schedule(config.autopilot) for ep in self.endpoints}
        self.bad = RateLimitedLog()
        self.rejected_setpoints = 0
        self._announce = False
        self._budget_steps = 0
        self._budget = asyncio.Event()
        self._spent = asyncio.Event()
        self.ready = asyncio.Event()
        self._stop = asyncio.Event()
        self._truth = TruthWriter(config.truth_path) if config.truth_path else None
        self._ctx = telemetry.Context(self.vehicle, self.origin, 0.0, 0.0, 0)

    def __repr__(self) -> str:
        v = self.vehicle
        return (f"<Mock {self.flavour.autopilot} {self.flavour.frame} t={self.t_s:.2f}s "
                f"mode={v.mode.name} armed={v.armed} intruders={len(self.intruders)}>")

    # ------------------------------------------------------------------ construction
    def _make_vehicle(self) -> Vehicle:
        scn, cfg = self.config.scenario, self.config
        own = scn.ownship
        params = ParamTable(self.flavour, self.sysid)
        self._set_cruise(params, own.speed_m_s)
        air = cfg.start == "air"
        kin = kinematics.State(own.x_east_m, own.y_north_m, own.heading_rad,
                               own.speed_m_s if air else 0.0, z_m=own.alt_m if air else 0.0)
        limits = kinematics.Limits(own.turn_rate_rad_s, own.accel_m_s2, own.climb_rate_max_m_s)
        start_mode = self.flavour.mode_for(Behaviour.HOLD)
        v = Vehicle(self.flavour, params, kin, limits, start_mode,
                    wind_east_m_s=scn.mock["wind_east_m_s"],
                    wind_north_m_s=scn.mock["wind_north_m_s"],
                    home=(own.x_east_m, own.y_north_m, 0.0),
                    yaw_rad=math.radians(own.course_deg) % (2 * math.pi))
        if own.goal_x_east_m is not None:
            v.mission = [MissionItem(M.MAV_CMD_NAV_WAYPOINT, own.goal_x_east_m,
                                     own.goal_y_north_m, own.alt_m)]
        if air:
            v.armed, v.landed = True, False
            if v.mission:
                v.mode = self.flavour.mode_for(Behaviour.MISSION)
        return v

    def _scenario_mission(self) -> None:
        """The own-ship's goal as a one-item mission, downloadable like an uploaded one."""
        for item in self.vehicle.mission:
            lat, lon, _ = self.origin.to_geodetic(item.east_m, item.north_m, 0.0)
            self.mission.raw.append(M.MAVLink_mission_item_int_message(
                0, 0, len(self.mission.raw), M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, item.command,
                0, 1, 0, 0, 0, math.nan, int(lat * 1e7), int(lon * 1e7), item.up_m, 0))

    def _set_cruise(self, params: ParamTable, speed_m_s: float) -> None:
        px4 = self.flavour.autopilot == "px4"
        plane = self.flavour.frame == "plane"
        name = ("FW_AIRSPD_TRIM" if plane else "MPC_XY_CRUISE") if px4 else \
            ("TRIM_ARSPD_CM" if plane else "WPNAV_SPEED")
        scale = 1.0 if px4 else 100.0
        i, p = params.find(name)
        p.value = float(speed_m_s * scale) if p.param_type == M.MAV_PARAM_TYPE_REAL32 else \
            float(int(speed_m_s * scale))

    # ------------------------------------------------------------------ running
    def stop(self) -> None:
        self._stop.set()

    async def run(self) -> None:
        """Open the endpoints, fly until stopped (or ``duration_s``), close everything."""
        try:
            for ep in self.endpoints:
                try:
                    await ep.open()
                except OSError as exc:    # a user error (port taken, bad host): one line
                    raise ValueError(f"endpoint {ep.spec.url}: {exc.strerror or exc}") from exc
            self.ready.set()
            async with asyncio.TaskGroup() as tg:
                sim = tg.create_task(self._sim_loop())
                watcher = tg.create_task(self._stop.wait())
                done, _ = await asyncio.wait({sim, watcher}, return_when=asyncio.FIRST_COMPLETED)
                for t in (sim, watcher):
                    if t not in done:
                        t.cancel()
        finally:
            for ep in self.endpoints:
                ep.close()
            if self._truth:
                self._truth.close()

    async def _sim_loop(self) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        speedup, duration = self.config.speedup, self.config.duration_s
        if self._truth:
            self._truth.write(self._truth_rows())     # the initial state, t = 0
        self._tick()
        while duration is None or self.t_s < duration - 1e-9:
            if self.config.lockstep:
                await self._wait_for_budget()
            self.step_no += 1
            self.t_s = self.step_no * self.dt_s
            self._step_world()
            self._tick()
            if self.config.lockstep:
                await asyncio.sleep(0)           # let replies and client tasks run per step
            elif speedup > 0:
                await asyncio.sleep(max(0.0, t0 + self.t_s / speedup - loop.time()))
            elif self.step_no % 20 == 0:
                await asyncio.sleep(0)
        if self._truth:
            self._truth.flush()

    # ------------------------------------------------------------------ lockstep
    async def advance(self, sim_s: float) -> float:
        """Lockstep only: run ``sim_s`` more simulated seconds, return the new ``t_s``.

        The clock stands still between calls (no heartbeats either), so the caller decides
        exactly what happens between two steps; a test can interleave its own logic."""
        if not self.config.lockstep:
            raise RuntimeError("advance() needs MockConfig(lockstep=True)")
        self._budget_steps += max(1, round(sim_s / self.dt_s))
        self._budget.set()
        while self._budget_steps > 0:
            self._spent.clear()
            await self._spent.wait()
        return self.t_s

    async def _wait_for_budget(self) -> None:
        while self._budget_steps <= 0:
            self._spent.set()
            self._budget.clear()
            await self._budget.wait()
        self._budget_steps -= 1
        if self._budget_steps == 0:
            self._spent.set()

    def _step_world(self) -> None:
        t, dt = self.t_s - self.dt_s, self.dt_s
        v = self.vehicle
        v.gps_ok = not self.faults.gps_lost(self.t_s)
        v.step(t, dt)
        w_e, w_n = v.wind_east_m_s, v.wind_north_m_s
        for it in self.intruders:
            it.step(t, dt, w_e, w_n)
        self._check_reboot()
        if self._truth:
            self._truth.write(self._truth_rows())

    def _truth_rows(self) -> list[dict[str, Any]]:
        v, t = self.vehicle, self.t_s
        rows = [row(t, self.config.scenario.ownship.id, "ownship", v.kin.x_m, v.kin.y_m,
                    v.kin.z_m, v.velocity_ned, v.mode.name, v.armed)]
        for it in self.intruders:
            s = it.state
            rows.append(row(t, it.spec.id, "intruder", s.x_m, s.y_m, s.z_m,
                            it.velocity_ned(s, v.wind_east_m_s, v.wind_north_m_s), "", True))
        return rows

    # ------------------------------------------------------------------ output
    def _tick(self) -> None:
        """Everything due at this step: streams, traffic, status texts."""
        if self.rebooting:
            return
        ctx = self._context()
        for ep in self.endpoints:
            for mid in self.schedules[ep].due(self.t_s):
                msg = telemetry.BUILDERS[mid](ctx)
                if msg is not None:
                    ep.send(msg, self.sysid, COMPID)
        self._send_traffic()
        for text in self.vehicle.events:
            self.statustext(text, M.MAV_SEVERITY_INFO)
            if text.split(":")[0] in {m.name for m in self.flavour.modes}:
                self.announce()
        self.vehicle.events.clear()
        self._flush_announce()

    def _context(self) -> telemetry.Context:
        c = self._ctx
        c.t_s, c.boot_t_s, c.step = self.t_s, self.boot_t_s, self.step_no
        return c

    def _send_traffic(self) -> None:
        v = self.vehicle
        for it in self.intruders:
            if it.spec.transport == "mavlink" and self.step_no % max(1, round(1 / self.dt_s)) == 0:
                for ep in self.endpoints:
                    ep.send(it.heartbeat(), it.sysid, COMPID)
            if not it.due(self.t_s):
                continue
            if it.spec.transport == "adsb":
                msg = it.adsb(self.t_s, self.origin, self.rng, v.wind_east_m_s, v.wind_north_m_s)
                sysid = self.sysid
            else:
                msg = it.global_position_int(int(self.t_s * 1000), self.origin,
                                             v.wind_east_m_s, v.wind_north_m_s)
                sysid = it.sysid
            if msg is not None:
                for ep in self.endpoints:
                    ep.send(msg, sysid, COMPID)

    def send(self, ep: Channel, msg: MAVLinkMessage) -> None:
        if not self.rebooting:
            ep.send(msg, self.sysid, COMPID)

    def send_one(self, ep: Channel, msg_id: int) -> bool:
        """Send one message by id (REQUEST_MESSAGE); False if we cannot make it."""
        builder = telemetry.BUILDERS.get(msg_id)
        if builder is None:
            return False
        msg = builder(self._context())
        if msg is None:
            return False
        self.send(ep, msg)
        return True

    def announce(self) -> None:
        """State changed: a heartbeat goes on every endpoint right after the current reply."""
        self._announce = True

    def _flush_announce(self) -> None:
        if not self._announce:
            return
        self._announce = False
        hb = telemetry.heartbeat(self._context())
        for ep in self.endpoints:
            self.send(ep, hb)

    def statustext(self, text: str, severity: int) -> None:
        msg = M.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0)
        for ep in self.endpoints:
            self.send(ep, msg)

    # ------------------------------------------------------------------ modes
    def change_mode(self, mode: Mode) -> int:
        """Enter ``mode`` if the autopilot would; returns the MAV_RESULT."""
        v = self.vehicle
        px4 = self.flavour.autopilot == "px4"
        if mode.behaviour is Behaviour.GUIDED and px4 and \
                not v.setpoints.streaming(self.t_s):
            self.statustext("Offboard: no setpoint stream (need >= 2 Hz)", M.MAV_SEVERITY_WARNING)
            return commands.TEMP_REJECTED
        if mode.behaviour is Behaviour.MISSION and not v.mission:
            return commands.TEMP_REJECTED if px4 else commands.FAILED
        if not v.gps_ok and mode.behaviour in (Behaviour.GUIDED, Behaviour.MISSION, Behaviour.RTL):
            return commands.TEMP_REJECTED if px4 else commands.FAILED
        if not px4 and mode.behaviour is Behaviour.GUIDED and v.mode != mode:
            v.target = None
            v.plane.course_rad = v.plane.speed_m_s = v.plane.up_m = None
        v.set_mode(mode)
        self.announce()
        return commands.ACCEPTED

    # ------------------------------------------------------------------ reboot
    def schedule_reboot(self, duration_s: float) -> None:
        """Go silent from the next step (after this command's ACK) for ``duration_s``."""
        self._reboot_until_s = self.t_s + duration_s

    def _check_reboot(self) -> None:
        in_window = self.faults.rebooting(self.t_s)
        until = self._reboot_until_s
        if in_window or (until is not None and self.t_s < until):
            self.rebooting = True
        if self.rebooting and not in_window and (until is None or self.t_s >= until):
            self._boot()

    def _boot(self) -> None:
        """Boot anew: time_boot_ms and sequence numbers from 0, disarmed on the ground."""
        self.rebooting = False
        self._reboot_until_s = None
        self.boot_t_s = self.t_s
        v = self.vehicle
        v.armed, v.landed, v.target = False, True, None
        v.kin = kinematics.State(v.kin.x_m, v.kin.y_m, v.kin.heading_rad, 0.0, z_m=0.0)
        v.mode = self.flavour.mode_for(Behaviour.HOLD)
        for ep in self.endpoints:
            ep.reset()
            self.schedules[ep].reset(self.t_s)
        log.info("rebooted at t=%.2f s", self.t_s)

    # ------------------------------------------------------------------ input
    def _on_message(self, ep: Channel, msg: MAVLinkMessage) -> None:
        if self.rebooting:
            return
        kind = msg.get_type()
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        handler = _HANDLERS.get(kind)
        if handler is None:
            if kind not in _EXPECTED_IGNORED:
                self.bad("unexpected message", f"{kind} from {msg.get_srcSystem()}/"
                         f"{msg.get_srcComponent()}", logging.INFO)
            return
        try:
            handler(self, msg, ep)
        except Exception as exc:         # never let one packet kill the vehicle
            self.bad("handler error", f"{kind}: {exc!r}")
        self._flush_announce()

    def _on_bad_frame(self, ep: Channel, detail: str) -> None:
        self.bad("bad frame", f"on {ep.url}: {detail}")

    def _setpoint(self, msg: MAVLinkMessage, ep: Channel) -> None:
        v = self.vehicle
        pose = Pose(v.kin.x_m, v.kin.y_m, v.kin.z_m, v.yaw_rad)
        ap = self.flavour.autopilot
        if ap == "ardupilot" and v.behaviour is not Behaviour.GUIDED:
            self._reject(f"{msg.get_type()} ignored: not in GUIDED")
            return
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            res = parse_local(msg, ap, pose, self.t_s)
        else:
            res = parse_global(msg, ap, pose, self.origin, v.home[2], self.t_s)
        if isinstance(res, Rejected):
            self._reject(res.reason)
            if ap == "ardupilot" and "yaw-only" in res.reason:
                v.target = None                # ArduPilot holds on an invalid setpoint
            return
        if v.plane_frame and ap == "ardupilot" and not res.has_position:
            self._reject("ArduPlane takes no velocity setpoints (use GUIDED_CHANGE_*)")
            return
        v.target = res
        v.setpoints.note(self.t_s)

    def _reject(self, reason: str) -> None:
        self.rejected_setpoints += 1
        self.bad("setpoint rejected", reason)
        if self.bad.counts["setpoint rejected"] % 50 == 1:
            self.statustext(f"Setpoint rejected: {reason}"[:50], M.MAV_SEVERITY_WARNING)


# -------------------------------------------------------------------- message handlers
def _set_mode_msg(mock: Mock, msg, ep: Channel) -> None:
    if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        mode = mock.flavour.by_custom_mode(int(msg.custom_mode))
        if mode is not None:
            mock.change_mode(mode)


def _request_data_stream(mock: Mock, msg, ep: Channel) -> None:
    mock.schedules[ep].request_data_stream(int(msg.req_stream_id), int(msg.req_message_rate),
                                           bool(msg.start_stop), mock.t_s)


def _ftp(mock: Mock, msg, ep: Channel) -> None:
    """MAVFTP: NAK every request with FileNotFound, so clients fall back to plain MAVLink."""
    req = bytes(msg.payload)
    seq = int.from_bytes(req[0:2], "little")
    opcode = req[3]
    payload = bytearray(251)
    payload[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    payload[2] = req[2]               # session
    payload[3] = 129                  # NAK
    payload[4] = 1                    # size
    payload[5] = opcode               # req_opcode
    payload[12] = 10                  # data[0]: FileNotFound
    mock.send(ep, M.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(),
                                                           msg.get_srcComponent(), payload))


def _ping(mock: Mock, msg, ep: Channel) -> None:
    if msg.target_system == 0:
        mock.send(ep, M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                             msg.get_srcComponent()))


def _timesync(mock: Mock, msg, ep: Channel) -> None:
    if msg.tc1 == 0:
        now_ns = int((mock.t_s - mock.boot_t_s) * 1e9)
        mock.send(ep, M.MAVLink_timesync_message(now_ns, msg.ts1))


def _command(mock: Mock, msg, ep: Channel) -> None:
    commands.handle(mock, msg, ep)


def _setpoint(mock: Mock, msg, ep: Channel) -> None:
    mock._setpoint(msg, ep)


_HANDLERS = {
    "COMMAND_LONG": _command, "COMMAND_INT": _command,
    "SET_MODE": _set_mode_msg,
    "PARAM_REQUEST_LIST": params.handle_request_list,
    "PARAM_REQUEST_READ": params.handle_request_read, "PARAM_SET": params.handle_set,
    "MISSION_COUNT": mission.handle_count, "MISSION_ITEM_INT": mission.handle_item,
    "MISSION_ITEM": mission.handle_item, "MISSION_REQUEST_LIST": mission.handle_request_list,
    "MISSION_REQUEST_INT": mission.handle_request, "MISSION_REQUEST": mission.handle_request,
    "MISSION_CLEAR_ALL": mission.handle_clear_all,
    "MISSION_SET_CURRENT": mission.handle_set_current,
    "REQUEST_DATA_STREAM": _request_data_stream,
    "FILE_TRANSFER_PROTOCOL": _ftp, "PING": _ping, "TIMESYNC": _timesync,
    "SET_POSITION_TARGET_LOCAL_NED": _setpoint, "SET_POSITION_TARGET_GLOBAL_INT": _setpoint,
}
#: Messages a vehicle hears all the time and has no reply for.
_EXPECTED_IGNORED = {"HEARTBEAT", "MISSION_ACK", "COMMAND_ACK", "STATUSTEXT", "PARAM_VALUE",
                     "SYSTEM_TIME", "RADIO_STATUS", "ADSB_VEHICLE", "GLOBAL_POSITION_INT",
                     "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"}
assert set(DEFAULT_RATES_HZ) <= set(telemetry.BUILDERS)
