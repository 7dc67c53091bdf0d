"""What the bridge sends unasked: the streams that are due, HOME_POSITION when home moves,
a HEARTBEAT at a mode change, MISSION_ITEM_REACHED and STATUSTEXT.

``TelemetrySender`` is that part of ``bridge.MavlinkBridge`` (a mixin: it uses the bridge's
links, ``_mav``, ``_ctx``, ``missions``, ``stats`` and ``_send``/``_send_all``); the
messages are built by the pure encoders of ``telemetry``.
"""
from __future__ import annotations

import logging

from fc.status import FlightStatus, StatusText
from mavlink_bridge.dialect import mavlink as ml
from mavlink_bridge.telemetry import ENCODERS, STATUSTEXT_LEN, encode_statustext

log = logging.getLogger(__name__)


class TelemetrySender:
    """Telemetry and announcements of a ``MavlinkBridge``, in simulation time."""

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
