"""MavlinkBridge: MAVLink endpoints <-> the flight controller's plain types.

The bridge owns the connections; it reads without blocking, decodes with
``inbound``, calls the flight controller's ``handler`` and answers on the link the
request came from; it encodes telemetry with ``telemetry`` when ``streams`` says a
message is due. It never reads a clock for behaviour: every time is the
simulation time passed in (the wall clock only anchors SYSTEM_TIME.time_unix_usec),
except the mission protocol's transfer timeouts, which are wall-clock like the
ground station's (see ``missions``).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Callable

from fc.commands import Command, CommandResult, Result
from fc.params import ParamStore
from fc.status import FlightStatus, Severity, StatusText
from mavlink_bridge import inbound
from mavlink_bridge.dialect import connect, mavlink as ml, packer, split_serial
from mavlink_bridge.link_budget import LinkBudget, budget_for
from mavlink_bridge.missions import MissionServer
from mavlink_bridge.params import ParamServer
from mavlink_bridge.streams import STREAM_GROUPS, StreamScheduler
from mavlink_bridge.telemetry import (ENCODERS, TelemetryContext, encode_statustext,
                                      mission_current_message)

log = logging.getLogger(__name__)

MAX_MESSAGES_PER_POLL = 1000      # per link, so a flood cannot stall the loop
MAX_WARN_KEYS = 64

STAT_KEYS = ("received", "handled", "bad", "ignored_other_target", "refused", "unhandled",
             "own_echo", "errors", "handler_errors", "send_errors", "warnings_sent",
             "warnings_suppressed", "gcs_heartbeats", "commands", "setpoints", "param_sets",
             "mission_messages", "missions_accepted", "missions_refused", "mission_timeouts",
             "mission_restarts", "mission_out_of_sequence", "mission_cancelled",
             "telemetry_throttled")


@dataclass
class _Link:
    endpoint: str
    conn: object                  # pymavlink mavfile
    streams: StreamScheduler
    param_cursor: int | None = None
    budget: LinkBudget | None = None   # serial links: bytes per wall second (link_budget.py)


class MavlinkBridge:
    """Translate MAVLink on ``endpoints`` to ``Command``s for ``handler`` and FlightStatus to telemetry.

    endpoints: pymavlink connection strings, e.g. ``udpout:127.0.0.1:14550`` (we send
        first; a GCS listening there hears us) or ``udpin:127.0.0.1:14551`` (we listen).
    params: the parameter table served over the parameter protocol.
    home_lla: (lat deg, lon deg, alt m AMSL) of the local NED origin.
    handler: the flight controller's command entry point; returns a CommandResult.
    on_param_set: called with (name, value in the table's unit) after an accepted PARAM_SET.
    version: flight software version reported in AUTOPILOT_VERSION.
    omega_range_rad_s: rotor speeds reported as PWM 1000 and 2000.
    warn_interval_s: minimum simulation time between two identical refusal STATUSTEXTs.
    mission_timeout_s: wall-clock seconds before a pending MISSION_REQUEST_INT is re-sent
        (mavlink.io default 1.5 s); mission_retries: re-sends before an upload is abandoned.
    mission_clock: the wall clock for those timeouts (tests may inject one).
    """

    def __init__(self, endpoints: list[str], *, sysid: int = 1, compid: int = 1,
                 params: ParamStore, home_lla: tuple[float, float, float],
                 handler: Callable[[Command], CommandResult],
                 on_param_set: Callable[[str, float], None] | None = None,
                 version: tuple[int, int, int] = (0, 1, 0),
                 omega_range_rad_s: tuple[float, float] = (0.0, 400.0),
                 warn_interval_s: float = 1.0, mission_timeout_s: float = 1.5,
                 mission_retries: int = 5,
                 mission_clock: Callable[[], float] = time.monotonic) -> None:
        if not 1 <= sysid <= 255 or not 1 <= compid <= 255:
            raise ValueError("sysid and compid must be 1..255")
        self.sysid = sysid
        self.compid = compid
        self.home_lla = tuple(float(x) for x in home_lla)
        self.handler = handler
        self.params = params
        self.stats: dict[str, int] = {k: 0 for k in STAT_KEYS}
        self.last_gcs_heartbeat_s: float | None = None
        self._mav = packer(sysid, compid)
        self._ctx = TelemetryContext(self.home_lla, tuple(omega_range_rad_s), time.time(),
                                     tuple(version))
        self._params = ParamServer(params, on_param_set)
        self._warn_interval_s = warn_interval_s
        self._last_warn_s: dict[str, float] = {}
        self._chunk_id = 0
        self._last_home: tuple[float, float, float] | None = None
        self._now_s = 0.0
        self._last_mission_current: int | None = None
        self._links: list[_Link] = []
        self.missions = MissionServer(self._mav, send=self._send, send_all=self._send_all,
                                      call=self._call, warn=self._warn, home_lla=self.home_lla,
                                      timeout_s=mission_timeout_s, retries=mission_retries,
                                      clock=mission_clock, stats=self.stats)
        try:
            for ep in endpoints:
                self._links.append(_Link(ep, connect(ep, sysid, compid), StreamScheduler(),
                                         budget=budget_for(split_serial(ep)[1])))
        except Exception:
            self.close()
            raise
        self._dispatch_table = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "SET_MODE": self._on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_setpoint,
            "SET_ATTITUDE_TARGET": self._on_setpoint,
            "MANUAL_CONTROL": self._on_setpoint,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "TIMESYNC": self._on_timesync,
        }
        for mtype in MissionServer.MESSAGE_TYPES:
            self._dispatch_table[mtype] = self._on_mission

    # ------------------------------------------------------------ public API
    @property
    def endpoints(self) -> list[str]:
        return [link.endpoint for link in self._links]

    def poll(self, now_s: float, status: FlightStatus) -> int:
        """Read everything pending on every endpoint (never blocks), answer it; returns messages handled."""
        self._now_s = now_s
        handled = 0
        for link in self._links:
            for _ in range(MAX_MESSAGES_PER_POLL):
                try:
                    msg = link.conn.recv_msg()
                except Exception as exc:            # pymavlink on garbage, socket errors
                    self.stats["bad"] += 1
                    log.debug("recv on %s failed: %s", link.endpoint, exc)
                    break
                if msg is None:
                    break
                handled += self._dispatch(link, msg, now_s, status)
            if link.param_cursor is not None:
                msgs, link.param_cursor = self._params.burst(self._mav, link.param_cursor)
                for m in msgs:
                    self._send(link, m)
        self.missions.update()
        if self._ctx.mission_count != self.missions.count:
            self._ctx = replace(self._ctx, mission_count=self.missions.count)
        self.stats["handled"] += handled
        return handled

    def send_telemetry(self, now_s: float, status: FlightStatus) -> None:
        """Send every stream that is due at simulation time now_s, and HOME_POSITION when home moved."""
        self._now_s = now_s
        cache: dict[int, object] = {}
        for link in self._links:
            for msg_id in link.streams.due(now_s):
                if link.budget is not None and msg_id != ml.MAVLINK_MSG_ID_HEARTBEAT \
                        and not link.budget.allow():
                    self.stats["telemetry_throttled"] += 1
                    continue
                if msg_id not in cache:
                    cache[msg_id] = self._encode(msg_id, status)
                if cache[msg_id] is not None:
                    self._send(link, cache[msg_id])
        home = tuple(status.home_ned_m)
        if home != self._last_home:
            self._last_home = home
            self._send_all(self._encode(ml.MAVLINK_MSG_ID_HOME_POSITION, status))
        current = getattr(status, "mission_current", None)
        if current is not None and current != self._last_mission_current:
            # mavlink.io: MISSION_CURRENT is broadcast whenever the current item changes
            if self._last_mission_current is not None:
                self._send_all(self._encode(ml.MAVLINK_MSG_ID_MISSION_CURRENT, status))
            self._last_mission_current = current

    def send_mission_item_reached(self, seq: int) -> None:
        """MISSION_ITEM_REACHED(seq) on every link; call once per reached item."""
        self._send_all(self._mav.mission_item_reached_encode(int(seq) & 0xFFFF))

    def send_statustext(self, st: StatusText) -> None:
        """Announce a text on every link (chunked with MAVLink 2 id/chunk_seq above 50 bytes)."""
        self._chunk_id = self._chunk_id % 65535 + 1
        for m in encode_statustext(self._mav, st.severity, st.text, self._chunk_id):
            self._send_all(m)

    def close(self) -> None:
        for link in self._links:
            try:
                link.conn.close()
            except Exception:               # already closed, or the OS refused
                pass
        self._links = []

    # ------------------------------------------------------------ plumbing
    def _encode(self, msg_id: int, status: FlightStatus | None):
        enc = ENCODERS.get(msg_id)
        if enc is None or (status is None and msg_id != ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
            return None
        try:
            return enc(self._mav, status, self._ctx)
        except Exception:
            self.stats["errors"] += 1
            log.exception("encoding message %d failed", msg_id)
            return None

    def _send(self, link: _Link, msg) -> None:
        if msg is None:
            return
        try:
            link.conn.mav.send(msg)
            if link.budget is not None:
                link.budget.spend(len(msg.get_msgbuf()))
        except Exception as exc:            # no peer yet, buffer full, closed port
            self.stats["send_errors"] += 1
            log.debug("send on %s failed: %s", link.endpoint, exc)

    def _send_all(self, msg) -> None:
        for link in self._links:
            self._send(link, msg)

    def _warn(self, text: str, severity: Severity = Severity.WARNING) -> None:
        """Rate-limited (per text, in simulation time) STATUSTEXT for refusals."""
        last = self._last_warn_s.get(text)
        if last is not None and 0.0 <= self._now_s - last < self._warn_interval_s:
            self.stats["warnings_suppressed"] += 1
            return
        if len(self._last_warn_s) >= MAX_WARN_KEYS:
            self._last_warn_s.clear()
        self._last_warn_s[text] = self._now_s
        self.stats["warnings_sent"] += 1
        self.send_statustext(StatusText(severity, text))

    def _for_us(self, target_system: int, target_component: int | None) -> bool:
        if inbound.addressed_to_us(target_system, target_component, self.sysid, self.compid):
            return True
        self.stats["ignored_other_target"] += 1
        return False

    def _call(self, cmd: Command) -> CommandResult:
        try:
            res = self.handler(cmd)
        except Exception as exc:
            self.stats["handler_errors"] += 1
            log.exception("handler failed on %r", cmd)
            return CommandResult(Result.FAILED, f"internal error: {exc}")
        if not isinstance(res, CommandResult):
            self.stats["handler_errors"] += 1
            return CommandResult(Result.FAILED, "handler returned no result")
        if not res.ok:
            self.stats["refused"] += 1
        return res

    def _dispatch(self, link: _Link, msg, now_s: float, status: FlightStatus) -> int:
        self.stats["received"] += 1
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.stats["bad"] += 1
            return 0
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            self.stats["own_echo"] += 1      # our own traffic looped back
            return 0
        fn = self._dispatch_table.get(mtype)
        if fn is None:
            self.stats["unhandled"] += 1
            return 1
        try:
            fn(link, msg, now_s, status)
        except Exception:
            self.stats["errors"] += 1
            log.exception("handling %s failed", mtype)
        return 1

    # ------------------------------------------------------------ handlers
    def _on_heartbeat(self, link, msg, now_s, status) -> None:
        if msg.type == ml.MAV_TYPE_GCS:
            self.last_gcs_heartbeat_s = now_s
            self.stats["gcs_heartbeats"] += 1

    def _ack(self, link, msg, command: int, result: int) -> None:
        self._send(link, self._mav.command_ack_encode(command, int(result), 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command(self, link, msg, now_s, status) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.stats["commands"] += 1
        args = inbound.command_args(msg)
        d = inbound.decode_command(args, status, self.home_lla, self.params)
        after = None                          # a message to send after the ACK
        if isinstance(d, inbound.Refused):
            self.stats["refused"] += 1
            result = d.result
            if result != Result.UNSUPPORTED:
                self._warn(d.reason)
        elif isinstance(d, inbound.NoChange):
            result = Result.ACCEPTED
        elif isinstance(d, inbound.SetMessageInterval):
            ok = link.streams.set_interval_us(d.msg_id, d.interval_us)
            result = Result.ACCEPTED if ok else Result.DENIED
        elif isinstance(d, inbound.GetMessageInterval):
            result = Result.ACCEPTED
            after = self._mav.message_interval_encode(d.msg_id, link.streams.interval_us(d.msg_id))
        elif isinstance(d, inbound.SetMissionCurrent):
            res = self.missions.set_current(d.seq)
            result = res.result
            if res.ok:
                self._send_all(mission_current_message(self._mav, status, d.seq, self.missions.count))
            elif res.reason:
                self._warn(res.reason)
        elif isinstance(d, inbound.RequestMessage):
            if d.msg_id not in ENCODERS:
                result = Result.DENIED           # valid command, message id we cannot send
            else:
                after = self._encode(d.msg_id, status)
                result = Result.ACCEPTED if after is not None else Result.TEMPORARILY_REJECTED
        else:
            res = self._call(d)
            result = res.result
            if not res.ok and res.reason:
                self._warn(res.reason)
        self._ack(link, msg, args.command, result)
        self._send(link, after)

    def _on_mission(self, link, msg, now_s, status) -> None:
        """Every MISSION_* message: routing here, the protocol in ``missions.MissionServer``."""
        if self._for_us(msg.target_system, msg.target_component):
            self.missions.handle(link, msg, status)

    def _on_set_mode(self, link, msg, now_s, status) -> None:
        """Legacy SET_MODE: ArduPilot answers with a COMMAND_ACK whose command is 11 (the message id)."""
        if not self._for_us(msg.target_system, None):
            return
        d = inbound.decode_set_mode(msg)
        if isinstance(d, inbound.Refused):
            self.stats["refused"] += 1
            result = d.result
        else:
            res = self._call(d)
            result = res.result
            if not res.ok and res.reason:
                self._warn(res.reason)
        self._ack(link, msg, ml.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_setpoint(self, link, msg, now_s, status) -> None:
        mtype = msg.get_type()
        if mtype == "MANUAL_CONTROL":
            if not self._for_us(msg.target, None):
                return
            d = inbound.decode_manual_control(msg)
        else:
            if not self._for_us(msg.target_system, msg.target_component):
                return
            if mtype == "SET_POSITION_TARGET_LOCAL_NED":
                d = inbound.decode_position_target_local(msg, status)
            elif mtype == "SET_POSITION_TARGET_GLOBAL_INT":
                d = inbound.decode_position_target_global(msg, status, self.home_lla)
            else:
                d = inbound.decode_attitude_target(msg)
        self.stats["setpoints"] += 1
        if isinstance(d, inbound.Refused):
            self.stats["refused"] += 1
            self._warn(d.reason)
            return
        res = self._call(d)
        if not res.ok:
            self._warn(res.reason or f"{mtype} refused")

    def _on_param_request_list(self, link, msg, now_s, status) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            link.param_cursor = 0

    def _on_param_request_read(self, link, msg, now_s, status) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            for m in self._params.read(self._mav, msg).messages:
                self._send(link, m)

    def _on_param_set(self, link, msg, now_s, status) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.stats["param_sets"] += 1
        reply = self._params.set(self._mav, msg)
        for m in reply.messages:
            if reply.broadcast:
                self._send_all(m)
            else:
                self._send(link, m)
        if reply.text is not None:
            self.stats["refused"] += 1
            self._warn(reply.text.text, reply.text.severity)

    def _on_request_data_stream(self, link, msg, now_s, status) -> None:
        """Legacy REQUEST_DATA_STREAM: a rate in Hz for one of ArduPilot's stream groups (no ACK)."""
        if not self._for_us(msg.target_system, msg.target_component):
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        for msg_id in STREAM_GROUPS.get(msg.req_stream_id, ()):
            link.streams.set_rate_hz(msg_id, rate)

    def _on_timesync(self, link, msg, now_s, status) -> None:
        """TIMESYNC request (tc1 == 0): answer tc1 = our time in ns, ts1 echoed."""
        if msg.tc1 == 0 and math.isfinite(now_s):
            self._send(link, self._mav.timesync_encode(int(now_s * 1e9), msg.ts1))
