"""MavlinkBridge: MAVLink endpoints <-> the flight controller's plain types.

The bridge owns the connections; it reads without blocking, decodes with
``inbound``, calls the flight controller's ``handler`` and answers on the link the
request came from; it encodes telemetry with ``telemetry`` when ``streams`` says a
message is due. It never reads a clock for behaviour: every time is the
simulation time passed in (the wall clock only anchors SYSTEM_TIME.time_unix_usec),
except the mission protocol's transfer timeouts, which are wall-clock like the
ground station's (see ``missions``).

Receive path (``poll`` and, for tests and fuzzing, ``feed``): the bridge reads raw
bytes itself (one datagram at a time on UDP) and splits them with
``dialect.FrameScanner``, so a bad datagram cannot swallow the next one; bad frames
are counted by reason (``stats['bad_*']``). With a signing key every frame passes
``signing.Verifier`` before it is dispatched. Every handled message type is validated
field by field before anything reaches ``handler``; the handler only ever sees
finite numbers (checked once more in ``_call``). See docs/safety.md.
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

from fc.commands import Command, CommandResult, Result
from fc.params import ParamError, ParamStore
from fc.status import FlightStatus, Severity, StatusText
from mavlink_bridge import inbound
from mavlink_bridge import signing as sg
from mavlink_bridge.dialect import FrameScanner, connect, mavlink as ml, mavutil, packer, split_serial
from mavlink_bridge.link_budget import LinkBudget, budget_for
from mavlink_bridge.missions import MissionServer
from mavlink_bridge.params import ParamServer, _name as param_name
from mavlink_bridge.streams import (GROUP_PARAM, MAX_RATE_HZ, PARAM_GROUP, STREAM_GROUPS,
                                    StreamScheduler, link_rates)
from mavlink_bridge.telemetry import (ENCODERS, STATUSTEXT_LEN, TelemetryContext,
                                      encode_statustext, mission_current_message)

log = logging.getLogger(__name__)

MAX_MESSAGES_PER_POLL = 20        # per link and poll, so a flood cannot stall the loop
MAX_READS_PER_POLL = 20           # datagrams / stream reads per link and poll (garbage floods)
POLL_WALL_BUDGET_S = 0.0005       # wall time per link and poll spent on input, about
POLL_INTERVAL_S = 0.0005          # wall time between two looks at the sockets, at least
MAX_PENDING = 4 * MAX_MESSAGES_PER_POLL   # decoded, not yet handled; more are dropped (counted)
STREAM_READ_BYTES = 4096
MAX_WARN_KEYS = 64
MAX_WARNINGS_PER_S = 10           # refusal STATUSTEXTs per simulated second, all texts together
LOG_INTERVAL_S = 1.0              # the same log line at most once per wall second (rest counted)

PARAM_TYPES = frozenset(k for k, v in ml.enums["MAV_PARAM_TYPE"].items()
                        if not v.name.endswith("_ENUM_END"))
MAV_TYPES = frozenset(k for k, v in ml.enums["MAV_TYPE"].items() if not v.name.endswith("_ENUM_END"))

STAT_KEYS = ("received", "handled", "bad", "ignored_other_target", "refused", "unhandled",
             "own_echo", "errors", "handler_errors", "send_errors", "warnings_sent",
             "warnings_suppressed", "gcs_heartbeats", "commands", "setpoints", "param_sets",
             "mission_messages", "missions_accepted", "missions_refused", "mission_timeouts",
             "mission_restarts", "mission_out_of_sequence", "mission_cancelled",
             "telemetry_throttled",
             # receive path (bad = sum of the bad_* reasons)
             "datagrams", "bad_prefix", "bad_crc", "bad_length", "bad_truncated", "bad_flags",
             "bad_unknown_id", "bad_frame", "bad_resync_limit", "recv_errors", "dropped_overload",
             # validation
             "invalid_values", "nonfinite_blocked", "log_suppressed",
             # signing
             "signed_ok", "unsigned_allowed", "unsigned_refused", "bad_signature",
             "replay_refused", "stale_refused",
             "tlog_records")


@dataclass
class _Link:
    endpoint: str
    conn: object                  # pymavlink mavfile
    streams: StreamScheduler
    param_cursor: int | None = None
    budget: LinkBudget | None = None   # serial links: bytes per wall second (link_budget.py)
    datagram: bool = False        # UDP: the parser is reset at every datagram boundary
    scanner: FrameScanner = field(default_factory=FrameScanner)
    pending: collections.deque = field(default_factory=collections.deque)
    link_id: int = 0              # MAVLink 2 signing link id of our outgoing frames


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
    mission_retry_s: wall-clock seconds before a pending MISSION_REQUEST is re-sent
        (ArduCopter: 1 s); mission_timeout_s: seconds without an accepted item before an
        upload is abandoned (ArduCopter: 8 s).
    mission_clock: the wall clock for those timeouts (tests may inject one).
    signing_key: 32-byte MAVLink 2 signing key (``signing.load_key_file``), or None: then
        outgoing frames are signed and incoming ones must be (see ``signing``).
    tlog: a ``tlog.TlogWriter`` receiving every frame received and sent, or None.
    poll_interval_s: wall seconds between two reads of the sockets at least (POLL_INTERVAL_S);
        ``poll`` calls in between only do the simulation-time work. 0: read at every call.

    Status: ``poll`` and ``send_telemetry`` take the FlightStatus snapshot, or None when a
    source was given with ``set_status_source``: the bridge then asks for a snapshot only
    when it needs one (a message to handle, telemetry due), so the per-tick call with
    nothing to do costs almost nothing (``fc.loop.FlightLoop`` works that way).
    """

    def __init__(self, endpoints: list[str], *, sysid: int = 1, compid: int = 1,
                 params: ParamStore, home_lla: tuple[float, float, float],
                 handler: Callable[[Command], CommandResult],
                 on_param_set: Callable[[str, float], None] | None = None,
                 version: tuple[int, int, int] = (0, 1, 0),
                 omega_range_rad_s: tuple[float, float] = (0.0, 400.0),
                 warn_interval_s: float = 1.0, mission_retry_s: float = 1.0,
                 mission_timeout_s: float = 8.0,
                 mission_clock: Callable[[], float] = time.monotonic,
                 signing_key: bytes | None = None, tlog=None,
                 poll_interval_s: float = POLL_INTERVAL_S) -> None:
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
        self._last_home: tuple[float, float, float] | None = None
        self._last_mode: int | None = None      # a mode change sends a HEARTBEAT at once
        self._now_s = 0.0
        self._links: list[_Link] = []
        self._warn_window: tuple[float, int] = (-math.inf, 0)
        self._log_last: dict[str, float] = {}
        self.tlog = tlog
        self.poll_interval_s = float(poll_interval_s)
        self._last_read_wall = -math.inf
        self._status_source: Callable[[], FlightStatus] | None = None
        # home / current mission item may have changed: look again in this many calls of
        # send_telemetry (2 after handled messages: a snapshot built while they were being
        # handled, this tick, predates their effect; the next tick's is fresh)
        self._recheck = 1
        self._reached_pending: int | None = None   # MISSION_ITEM_REACHED to send next
        self.verifier = sg.Verifier(signing_key) if signing_key is not None else None
        self.missions = MissionServer(self._mav, send=self._send, send_all=self._send_all,
                                      call=self._call, warn=self._warn, home_lla=self.home_lla,
                                      retry_s=mission_retry_s, timeout_s=mission_timeout_s,
                                      clock=mission_clock, stats=self.stats, params=params)
        try:
            for i, ep in enumerate(endpoints):
                conn = connect(ep, sysid, compid)
                link = _Link(ep, conn, StreamScheduler(link_rates(params, i)),
                             budget=budget_for(split_serial(ep)[1]),
                             datagram=isinstance(conn, mavutil.mavudp), link_id=i + 1)
                if self.verifier is not None:
                    sg.setup_outgoing(conn.mav, self.verifier.key, link.link_id,
                                      self.verifier.local_timestamp())
                self._links.append(link)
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

    def set_status_source(self, source: Callable[[], FlightStatus] | None) -> None:
        """Where ``poll``/``send_telemetry`` called with status None get the current snapshot."""
        self._status_source = source

    def _status(self, status: FlightStatus | None) -> FlightStatus:
        if status is not None:
            return status
        if self._status_source is None:
            raise ValueError("status is None and no status source is set")
        return self._status_source()

    def poll(self, now_s: float, status: FlightStatus | None = None) -> int:
        """Read what is pending on every endpoint (never blocks), answer it; returns messages handled.

        Per link and call at most MAX_MESSAGES_PER_POLL messages are handled, at most
        MAX_READS_PER_POLL reads made and about POLL_WALL_BUDGET_S of wall time spent;
        the rest waits in the socket (the OS drops what does not fit), so a flood
        cannot stall the control loop. The sockets are read (and the parameter burst,
        the mission timeouts and the tlog flush served) at most every
        ``poll_interval_s`` of wall time: at ``--speedup 0`` the loop ticks every few
        tens of µs, and a look at an empty socket would cost more than the tick.
        Messages that arrive are still handled within about that interval, and at the
        tick boundary where they are handled, as before.
        """
        if status is None and self._status_source is None:
            raise ValueError("poll needs a status, or a status source (set_status_source)")
        self._now_s = now_s
        wall = time.perf_counter()
        if wall - self._last_read_wall < self.poll_interval_s:
            return 0
        self._last_read_wall = wall
        handled = 0
        for link in self._links:
            try:
                handled += self._poll_link(link, now_s, status)
            except Exception:                  # never out of poll
                self.stats["errors"] += 1
                log.exception("poll on %s failed", link.endpoint)
            if link.param_cursor is not None:
                msgs, link.param_cursor = self._params.burst(self._mav, link.param_cursor)
                for m in msgs:
                    self._send(link, m)
        try:
            self.missions.update()
        except Exception:
            self.stats["errors"] += 1
            log.exception("mission timeouts failed")
        if self._ctx.mission_count != self.missions.count:
            self._ctx = replace(self._ctx, mission_count=self.missions.count)
        if self.tlog is not None:
            self.tlog.tick()
        self.stats["handled"] += handled
        if handled:
            self._recheck = 2
        return handled

    def feed(self, data: bytes, now_s: float, status: FlightStatus, link: int = 0,
             datagram: bool | None = None) -> int:
        """Process ``data`` as if it had arrived on link number ``link`` (tests, fuzzing).

        datagram: treat it as one datagram (default: as the link does). Everything
        decoded is handled now, without the per-poll caps. Never raises.
        """
        self._now_s = now_s
        lk = self._links[link]
        handled = 0
        self._recheck = 2
        try:
            self._ingest(lk, data, lk.datagram if datagram is None else datagram)
            while lk.pending:
                status = self._status(status)
                handled += self._dispatch(lk, lk.pending.popleft(), now_s, status)
        except Exception:
            self.stats["errors"] += 1
            log.exception("feed on %s failed", lk.endpoint)
        self.stats["handled"] += handled
        return handled

    def _poll_link(self, link: _Link, now_s: float, status: FlightStatus) -> int:
        handled = reads = 0
        deadline = time.perf_counter() + POLL_WALL_BUDGET_S
        while handled < MAX_MESSAGES_PER_POLL:
            if not link.pending:
                if reads >= MAX_READS_PER_POLL or time.perf_counter() > deadline:
                    break
                reads += 1
                if not self._read(link):
                    break
                continue
            if status is None:
                status = self._status(status)     # the snapshot, only once there is a message
            handled += self._dispatch(link, link.pending.popleft(), now_s, status)
            if time.perf_counter() > deadline:
                break
        return handled

    def _read(self, link: _Link) -> bool:
        """One read from the connection into link.pending; False if there was nothing."""
        try:
            data = link.conn.recv() if link.datagram else link.conn.recv(STREAM_READ_BYTES)
        except Exception as exc:               # socket errors, a serial port gone
            self.stats["recv_errors"] += 1
            self._log("recv:" + link.endpoint, logging.WARNING, "recv on %s failed: %s",
                      link.endpoint, exc)
            return False
        if not data:
            return False
        if isinstance(data, str):
            data = data.encode("latin-1")
        self._ingest(link, data, link.datagram)
        return True

    def _ingest(self, link: _Link, data: bytes, datagram: bool) -> None:
        if datagram:
            self.stats["datagrams"] += 1
        msgs, errors = link.scanner.feed(data, datagram=datagram)
        for reason in errors:
            key = reason if reason.startswith("bad_") else "bad_" + reason
            self.stats[key if key in self.stats else "bad_frame"] += 1
            self.stats["bad"] += 1
        if errors:
            self._log("bad:" + link.endpoint, logging.INFO, "%s: %d bad frame(s) (%s)",
                      link.endpoint, len(errors), ", ".join(sorted(set(errors))))
        for m in msgs:
            if self.tlog is not None:
                self.tlog.write(m.get_msgbuf())
                self.stats["tlog_records"] += 1
            if len(link.pending) >= MAX_PENDING:
                self.stats["dropped_overload"] += 1
                self._log("overload:" + link.endpoint, logging.WARNING,
                          "%s: input overload, message dropped", link.endpoint)
                continue
            link.pending.append(m)

    def send_telemetry(self, now_s: float, status: FlightStatus | None = None) -> None:
        """Send every stream that is due at simulation time now_s, and HOME_POSITION when home moved.

        With status None (a status source set), a call with no stream due and nothing
        handled or announced since the last look returns at once; changes of home and
        of the current mission item are looked for after every handled message (in this
        call and the next: a snapshot built while the message was being handled may
        predate its effect), STATUSTEXT and MISSION_ITEM_REACHED (every change of either
        comes with one of these), and with every due stream. So HOME_POSITION follows a
        DO_SET_HOME within one tick, as ArduCopter sends it at once, and a mode change
        (which comes with a handled command or a failsafe's text) sends a HEARTBEAT at once,
        as ArduCopter's set_mode does.
        """
        if status is None and self._status_source is None:
            raise ValueError("send_telemetry needs a status, or a status source (set_status_source)")
        self._now_s = now_s
        if self._reached_pending is not None:   # ArduCopter's one pending report per link
            self._send_all(self._mav.mission_item_reached_encode(self._reached_pending))
            self._reached_pending = None
        cache: dict[int, object] | None = None
        for link in self._links:
            due = link.streams.due(now_s)
            if not due:
                continue
            if cache is None:
                cache = {}
                status = self._status(status)
            for msg_id in due:
                if link.budget is not None and msg_id != ml.MAVLINK_MSG_ID_HEARTBEAT \
                        and not link.budget.allow():
                    self.stats["telemetry_throttled"] += 1
                    continue
                if msg_id not in cache:
                    cache[msg_id] = self._encode(msg_id, status)
                if cache[msg_id] is not None:
                    self._send(link, cache[msg_id])
        if status is not None and status.armed:   # home set by arming: MIS_TOTAL counts it
            self.missions.note_status(status)
        if status is None:
            if not self._recheck:
                return
            status = self._status(status)
        if self._recheck:
            self._recheck -= 1
        mode = int(status.mode)
        if mode != self._last_mode:            # Copter::set_mode: send_message(MSG_HEARTBEAT)
            if self._last_mode is not None and (cache is None or
                                                ml.MAVLINK_MSG_ID_HEARTBEAT not in cache):
                self._send_all(self._encode(ml.MAVLINK_MSG_ID_HEARTBEAT, status))
            self._last_mode = mode
        home = tuple(status.home_ned_m)
        if home != self._last_home:
            self._last_home = home
            self._send_all(self._encode(ml.MAVLINK_MSG_ID_HOME_POSITION, status))

    def send_mission_item_reached(self, seq: int) -> None:
        """MISSION_ITEM_REACHED(seq) on every link at the next ``send_telemetry``. As in
        ArduCopter (one ``mission_item_reached_index`` per channel, read when the message
        goes out), a report made before the previous one was sent replaces it: a TAKEOFF
        completed together with the DO_CHANGE_SPEED after it is reported as the latter."""
        self._recheck = max(self._recheck, 1)
        self._reached_pending = int(seq) & 0xFFFF

    def send_statustext(self, st: StatusText) -> None:
        """Announce a text on every link (cut to 50 bytes as ArduPilot does; logged whole)."""
        self._recheck = max(self._recheck, 1)
        if len(st.text.encode("utf-8", errors="replace")) > STATUSTEXT_LEN:
            log.info("STATUSTEXT cut to %d bytes: %s", STATUSTEXT_LEN, st.text)
        self._send_all(encode_statustext(self._mav, st.severity, st.text))

    def close(self) -> None:
        for link in self._links:
            try:
                link.conn.close()
            except Exception:               # already closed, or the OS refused
                pass
        self._links = []
        if self.tlog is not None:
            self.tlog.close()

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
            mav = link.conn.mav
            if self.verifier is not None:    # never behind the wall clock or a peer (mavlink.io)
                mav.signing.timestamp = max(mav.signing.timestamp, self.verifier.local_timestamp())
            mav.send(msg)
            buf = msg.get_msgbuf()
            if link.budget is not None:
                link.budget.spend(len(buf))
            if self.tlog is not None:
                self.tlog.write(buf)
                self.stats["tlog_records"] += 1
        except Exception as exc:            # no peer yet, buffer full, closed port
            self.stats["send_errors"] += 1
            log.debug("send on %s failed: %s", link.endpoint, exc)

    def _send_all(self, msg) -> None:
        for link in self._links:
            self._send(link, msg)

    def _log(self, key: str, level: int, fmt: str, *args) -> None:
        """Python logging, the same key at most once per LOG_INTERVAL_S of wall time."""
        now = time.monotonic()
        last = self._log_last.get(key)
        if last is not None and now - last < LOG_INTERVAL_S:
            self.stats["log_suppressed"] += 1
            return
        if len(self._log_last) >= 4 * MAX_WARN_KEYS:
            self._log_last.clear()
        self._log_last[key] = now
        log.log(level, fmt, *args)

    def _refused(self, kind: str, reason: str, level: int = logging.INFO) -> None:
        """Count and log one refusal (the answer on the wire is the caller's)."""
        self.stats["refused"] += 1
        self._log("refused:" + kind + reason, level, "refused %s: %s", kind, reason)

    def _answer_refusal(self, kind: str, res) -> None:
        """A refusal by the vehicle: a STATUSTEXT when the result says so (input ArduCopter
        would take), else only fc-sim's log, as ArduCopter refuses it silently."""
        if res.say and res.reason:
            self._warn(res.reason)
        else:
            self._refused(kind, res.reason or "refused")

    def _warn(self, text: str, severity: Severity = Severity.WARNING) -> None:
        """Rate-limited (per text, and MAX_WARNINGS_PER_S in all, in simulation time) STATUSTEXT."""
        self._log("warn:" + text, logging.WARNING, "refusal: %s", text)
        last = self._last_warn_s.get(text)
        if last is not None and 0.0 <= self._now_s - last < self._warn_interval_s:
            self.stats["warnings_suppressed"] += 1
            return
        start, n = self._warn_window
        if not 0.0 <= self._now_s - start < 1.0:
            start, n = self._now_s, 0
        if n >= MAX_WARNINGS_PER_S:
            self.stats["warnings_suppressed"] += 1
            return
        self._warn_window = (start, n + 1)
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
        bad = _nonfinite_field(cmd)
        if bad is not None:                  # a decoder let something through: never the handler
            self.stats["nonfinite_blocked"] += 1
            self.stats["refused"] += 1
            log.error("blocked %s: field %s not finite", type(cmd).__name__, bad)
            return CommandResult(Result.FAILED, f"{type(cmd).__name__}: {bad} not finite")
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
        if self.verifier is not None:
            v = self.verifier.check(msg.get_msgId(), msg.get_msgbuf())
            self.stats[v.reason] += 1
            if not v.accepted:               # not executed, not answered (docs/safety.md)
                self._log(f"sign:{v.reason}:{mtype}", logging.WARNING,
                          "%s: %s %s from %d/%d refused", link.endpoint, v.reason, mtype,
                          msg.get_srcSystem(), msg.get_srcComponent())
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


def _nonfinite_field(obj, path: str = "", depth: int = 0) -> str | None:
    """The first float (in a dataclass, tuple, list) that is inf or NaN, by path; else None.

    Mission items are the one place where MAVLink itself gives NaN a meaning ("use the
    default": acceptance radius p2, yaw p4): there NaN passes, infinity does not.
    """
    if depth > 6:
        return None
    if isinstance(obj, float):
        if math.isnan(obj) and ".params[" in path and "items[" in path:
            return None
        return None if math.isfinite(obj) else (path or "value")
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            bad = _nonfinite_field(getattr(obj, f.name), f"{path}.{f.name}".lstrip("."), depth + 1)
            if bad is not None:
                return bad
        return None
    if isinstance(obj, (tuple, list)):
        for i, x in enumerate(obj):
            bad = _nonfinite_field(x, f"{path}[{i}]", depth + 1)
            if bad is not None:
                return bad
    return None
