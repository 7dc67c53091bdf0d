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

The class is put together from parts, a module each: ``links.LinkIO`` (reading and
sending on the connections), ``routing.Routing`` (dispatch, target checks, the gate in
front of ``handler``, refusals), ``handlers.MessageHandlers`` (a method per message type
handled) and ``outbound.TelemetrySender`` (streams and announcements); this module has
the constructor, ``poll``, ``feed`` and ``close``.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import replace
from typing import Callable

from fc.commands import Command, CommandResult
from fc.params import ParamStore
from fc.status import FlightStatus
from mavlink_bridge import signing as sg
from mavlink_bridge.dialect import connect, mavutil, packer, split_serial
from mavlink_bridge.handlers import MessageHandlers
from mavlink_bridge.link_budget import budget_for
from mavlink_bridge.links import LinkIO, _Link
from mavlink_bridge.logs import LogServer
from mavlink_bridge.missions import MissionServer
from mavlink_bridge.outbound import TelemetrySender
from mavlink_bridge.params import ParamServer
from mavlink_bridge.routing import Routing
from mavlink_bridge.streams import StreamScheduler, link_rates
from mavlink_bridge.telemetry import TelemetryContext, encode_statustext

log = logging.getLogger(__name__)

POLL_INTERVAL_S = 0.0005          # wall time between two looks at the sockets, at least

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


class MavlinkBridge(LinkIO, TelemetrySender, Routing, MessageHandlers):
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
    nothing to do costs almost nothing (``fc.runtime.loop.FlightLoop`` works that way).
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
                 poll_interval_s: float = POLL_INTERVAL_S,
                 connections: list | None = None, logs=None) -> None:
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
            if connections is not None and len(connections) != len(endpoints):
                raise ValueError("one open connection per endpoint")
            for i, ep in enumerate(endpoints):
                # opened already (mavlink_bridge.boot.BootLinks, fc-sim), or opened here
                conn = connections[i] if connections is not None else connect(ep, sysid, compid)
                link = _Link(ep, conn, StreamScheduler(link_rates(params, i)),
                             budget=budget_for(split_serial(ep)[1]),
                             datagram=isinstance(conn, mavutil.mavudp), link_id=i + 1)
                if self.verifier is not None:
                    # never below what a boot HEARTBEAT on this link was signed with
                    self.verifier.timestamp = max(self.verifier.timestamp,
                                                  conn.mav.signing.timestamp)
                    sg.setup_outgoing(conn.mav, self.verifier.key, link.link_id,
                                      self.verifier.local_timestamp())
                self._links.append(link)
        except Exception:
            self.close()
            for conn in (connections or [])[len(self._links):]:   # handed over: ours to close
                conn.close()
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
        # log download (mavlink_bridge.logs): the DataFlash logs of ``logs`` (a
        # dataflash.logger.FlightLogger; None: the vehicle has none to list)
        self.logs = LogServer(self._mav, self._send, logs, self.stats,
                              lambda lk, sev, text: self._send(
                                  lk, encode_statustext(self._mav, sev, text)))
        for mtype in LogServer.MESSAGE_TYPES:
            self._dispatch_table[mtype] = self._on_log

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
        try:
            self.logs.update()
        except Exception:
            self.stats["errors"] += 1
            log.exception("log download failed")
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

    def close(self) -> None:
        for link in self._links:
            try:
                link.conn.close()
            except Exception:               # already closed, or the OS refused
                pass
        self._links = []
        if self.tlog is not None:
            self.tlog.close()
