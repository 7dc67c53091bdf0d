"""The bridge's message handlers: one ``_on_*`` method per MAVLink message type it handles.

``MessageHandlers`` is that part of ``bridge.MavlinkBridge`` (a mixin; the bridge's
constructor maps message types to these methods). Each checks the target (``_for_us``),
decodes with ``inbound``, goes to the flight controller through ``_call`` and answers on
the link the message came from; the parameter protocol is ``params``'s ``ParamServer``,
the mission protocol ``missions.MissionServer``.
"""
from __future__ import annotations

import logging
import math

from fc.commands import Result
from fc.params import ParamError
from mavlink_bridge import inbound
from mavlink_bridge.dialect import mavlink as ml
from mavlink_bridge.params import _name as param_name
from mavlink_bridge.streams import GROUP_PARAM, MAX_RATE_HZ, PARAM_GROUP, STREAM_GROUPS
from mavlink_bridge.telemetry import ENCODERS, mission_current_message

log = logging.getLogger(__name__)

PARAM_TYPES = frozenset(k for k, v in ml.enums["MAV_PARAM_TYPE"].items()
                        if not v.name.endswith("_ENUM_END"))
MAV_TYPES = frozenset(k for k, v in ml.enums["MAV_TYPE"].items() if not v.name.endswith("_ENUM_END"))


class MessageHandlers:
    """The message handlers (``_on_<message>``) of a ``MavlinkBridge``, and their helpers."""

    def _on_heartbeat(self, link, msg, now_s, status) -> None:
        if msg.type not in MAV_TYPES:
            self.stats["invalid_values"] += 1
            self._refused("HEARTBEAT", f"unknown MAV_TYPE {msg.type} from {msg.get_srcSystem()}")
            return
        self._gcs_seen(msg, now_s)

    def _gcs_seen(self, msg, now_s: float) -> None:
        """ArduCopter's "GCS seen": a HEARTBEAT (any type), MANUAL_CONTROL or
        RC_CHANNELS_OVERRIDE from the system id SYSID_MYGCS (255, what ground stations use)."""
        if msg.get_srcSystem() == int(self.params.get("SYSID_MYGCS")):
            self.last_gcs_heartbeat_s = now_s
            self.stats["gcs_heartbeats"] += 1

    def _ack(self, link, msg, command: int, result: int) -> None:
        self._send(link, self._mav.command_ack_encode(command, int(result), 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_command(self, link, msg, now_s, status) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.stats["commands"] += 1
        try:
            result, after = self._command(link, msg, status)
        except Exception:                     # a bug must still be answered
            self.stats["errors"] += 1
            log.exception("COMMAND %s failed", getattr(msg, "command", "?"))
            result, after = Result.FAILED, None
        self._ack(link, msg, msg.command, result)
        self._send(link, after)

    def _command(self, link, msg, status):
        args = inbound.command_args(msg)
        d = inbound.decode_command(args, status, self.home_lla, self.params)
        after = None                          # a message to send after the ACK
        if isinstance(d, inbound.Refused):
            self._refused(f"command {args.command}", d.reason)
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
            else:
                self._answer_refusal("MISSION_SET_CURRENT", res)
        elif isinstance(d, inbound.RequestMessage):
            if d.msg_id not in ENCODERS:
                result = Result.DENIED           # valid command, message id we cannot send
            else:
                after = self._encode(d.msg_id, status)
                result = Result.ACCEPTED if after is not None else Result.TEMPORARILY_REJECTED
        else:
            res = self._call(d)
            result = res.result
            if not res.ok:
                self._answer_refusal(f"command {args.command}", res)
        return result, after

    def _on_mission(self, link, msg, now_s, status) -> None:
        """Every MISSION_* message: routing here, the protocol in ``missions.MissionServer``."""
        if self._for_us(msg.target_system, msg.target_component):
            try:
                self.missions.handle(link, msg, status)
            except Exception:                 # answered all the same
                self.stats["errors"] += 1
                log.exception("%s failed", msg.get_type())
                self._send(link, self._mav.mission_ack_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), ml.MAV_MISSION_ERROR,
                    getattr(msg, "mission_type", 0) if getattr(msg, "mission_type", 0) in
                    ml.enums["MAV_MISSION_TYPE"] else 0))

    def _on_log(self, link, msg, now_s, status) -> None:
        """LOG_REQUEST_LIST / _DATA / _END, LOG_ERASE: the log server (mavlink_bridge.logs)."""
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.logs.handle(link, msg)

    def _on_set_mode(self, link, msg, now_s, status) -> None:
        """Legacy SET_MODE: ArduPilot answers with a COMMAND_ACK whose command is 11 (the message id)."""
        if not self._for_us(msg.target_system, None):
            return
        d = inbound.decode_set_mode(msg)
        if isinstance(d, inbound.Refused):
            self._refused("SET_MODE", d.reason)
            result = d.result
        else:
            res = self._call(d)
            result = res.result
            if not res.ok:
                self._answer_refusal("SET_MODE", res)
        self._ack(link, msg, ml.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_setpoint(self, link, msg, now_s, status) -> None:
        mtype = msg.get_type()
        if mtype == "MANUAL_CONTROL":
            if not self._for_us(msg.target, None):
                return
            self._gcs_seen(msg, now_s)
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
            self._refused(mtype, d.reason)
            self._warn(d.reason)
            return
        res = self._call(d)
        if not res.ok:
            self._answer_refusal(mtype, res)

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
        if msg.param_type not in PARAM_TYPES:
            name = param_name(msg.param_id)
            self.stats["invalid_values"] += 1
            self._refused("PARAM_SET", f"{name}: unknown param_type {msg.param_type}")
            if name in self.params.names:     # the unchanged value: the set did not take
                self._send(link, self._params.value_message(self._mav, name))
            self._warn(f"Param refused: {name}: bad param_type")
            return
        reply = self._params.set(self._mav, msg)
        if reply.broadcast:
            self._stream_param_set(reply.name)
        for m in reply.messages:
            if reply.broadcast:
                self._send_all(m)
            else:
                self._send(link, m)
        if reply.text is not None:
            self._refused("PARAM_SET", reply.text.text)
            self._warn(reply.text.text, reply.text.severity)

    def _on_request_data_stream(self, link, msg, now_s, status) -> None:
        """Legacy REQUEST_DATA_STREAM: a rate in Hz for one of ArduPilot's stream groups (no
        ACK); ALL sets every group. As ArduCopter, the link's SRn_* value changes in RAM
        (a parameter read shows it) but is not saved."""
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if msg.req_stream_id not in STREAM_GROUPS or msg.start_stop not in (0, 1):
            self.stats["invalid_values"] += 1
            self._refused("REQUEST_DATA_STREAM", f"unknown stream {msg.req_stream_id}")
            return
        rate = min(float(msg.req_message_rate), MAX_RATE_HZ) if msg.start_stop else 0.0
        groups = (GROUP_PARAM if msg.req_stream_id == ml.MAV_DATA_STREAM_ALL
                  else (msg.req_stream_id,))
        n = min(self._links.index(link), 6)
        for group in groups:
            link.streams.set_group_rate(group, rate)
            try:
                self._params.store.set(f"SR{n}_{GROUP_PARAM[group]}", round(rate))
            except ParamError:
                pass

    def _stream_param_set(self, name: str) -> None:
        """An SRn_* value set over MAVLink takes effect on link n at once."""
        link_no, _, group = name[2:].partition("_")
        if name.startswith("SR") and link_no.isdigit() and group in PARAM_GROUP:
            for i, link in enumerate(self._links):
                if min(i, 6) == int(link_no):
                    link.streams.set_group_rate(PARAM_GROUP[group], self._params.store.get(name))

    def _on_timesync(self, link, msg, now_s, status) -> None:
        """TIMESYNC request (tc1 == 0): answer tc1 = our time in ns, ts1 echoed."""
        if msg.tc1 == 0 and math.isfinite(now_s):
            self._send(link, self._mav.timesync_encode(int(now_s * 1e9), msg.ts1))
        else:                                 # a reply to someone's request: nothing to do
            self.stats["unhandled"] += 1
