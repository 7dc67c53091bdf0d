"""The MAVLink mission protocol (mavlink.io "Mission Protocol") as ArduCopter answers it.

ArduCopter 4.7 (libraries/GCS_MAVLink/MissionItemProtocol.cpp, GCS_Common.cpp), measured
on its SITL (docs/mavlink.md, "Missions", lists every rule and the differences left):

* Upload: MISSION_COUNT (another GCS uploading: DENIED; the same GCS: a fresh start; more
  than MAX_ITEMS: NO_SPACE "Only 650 items are supported"; 0: the mission is cleared).
  Items are asked for with MISSION_REQUEST (the float request: ArduCopter's choice); both
  MISSION_ITEM_INT and the legacy MISSION_ITEM are taken, the latter with the warning
  "got MISSION_ITEM; GCS should send MISSION_ITEM_INT" once per transfer and the float32
  precision it carries (``mission_codec``). A wrong seq: INVALID_SEQUENCE, another sender:
  DENIED, both keep the upload going; an item that cannot be stored ends it with its
  MAV_MISSION_RESULT. The request is re-sent every RETRY_S without an answer; UPLOAD_TIMEOUT_S
  without an accepted item ends the upload ("Mission upload timeout", OPERATION_CANCELLED).
  The end: MISSION_ACK ACCEPTED, then "Flight plan received".
* Download: item 0 is the vehicle's home (frame 0, altitude AMSL); the others as stored
  (``mission_codec.StoredItem``: normalised frames and parameters). MISSION_REQUEST is
  answered with a float MISSION_ITEM and the warning "got MISSION_REQUEST; use
  MISSION_REQUEST_INT!". During an upload, MISSION_REQUEST_LIST and _REQUEST_INT are DENIED.
* MISSION_CLEAR_ALL: refused (ERROR) while armed with the mission running.
* MISSION_SET_CURRENT: answered with MISSION_CURRENT echoing the seq; no answer if refused.

Unlike ArduCopter, a failed or abandoned upload leaves the previous mission untouched
(ArduCopter truncates its store at MISSION_COUNT and keeps a mixture), and some values that
ArduCopter stores after a wrapping cast are refused here
(``mission_decode._check_params``).

The server never touches a socket: the bridge gives it ``send(link, msg)``, ``send_all(msg)``,
``call(Command)`` and ``warn(text, severity)``. Protocol timeouts are on the **wall clock**
(``clock``): a ground station retries on its own wall clock.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

from fc.commands import (ClearMission, Command, CommandResult, FlightMode, GuidedTarget,
                         LoadMission, Result, SetCurrentItem)
from fc.flight.mission_items import Mission
from fc.status import FlightStatus, Severity
from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml
from mavlink_bridge.mission_codec import ItemError, StoredItem, download_current, home_stored
from mavlink_bridge.mission_decode import decode_item, mission_result, to_mission_item
from mavlink_bridge.telemetry import mission_current_message

log = logging.getLogger(__name__)

MAX_ITEMS = 650                   # MISSION_COUNT above this (home included) -> NO_SPACE
RETRY_S = 1.0                     # ArduCopter re-sends a request after 1 s
UPLOAD_TIMEOUT_S = 8.0            # ... and gives up 8 s after the last accepted item

MISSION = ml.MAV_MISSION_TYPE_MISSION
FENCE = ml.MAV_MISSION_TYPE_FENCE
RALLY = ml.MAV_MISSION_TYPE_RALLY
ALL = ml.MAV_MISSION_TYPE_ALL
R = ml  # MAV_MISSION_RESULT names below
INFO = Severity.INFO


@dataclass
class _Upload:
    link: object
    sysid: int
    compid: int
    count: int
    started_s: float
    next_seq: int = 0
    stored: list = field(default_factory=list)
    items: list = field(default_factory=list)
    last_request_s: float = 0.0
    last_accept_s: float = 0.0
    float_warned: bool = False


class MissionServer:
    """Mission upload/download/clear/set-current for one vehicle (all links share it)."""

    MESSAGE_TYPES = ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
                     "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL",
                     "MISSION_SET_CURRENT", "MISSION_ACK")

    def __init__(self, mav, *, send: Callable[[object, object], None],
                 send_all: Callable[[object], None], call: Callable[[Command], CommandResult],
                 warn: Callable[..., None], home_lla: u.LatLonAlt, retry_s: float = RETRY_S,
                 timeout_s: float = UPLOAD_TIMEOUT_S, clock: Callable[[], float] = time.monotonic,
                 stats: dict[str, int] | None = None, max_items: int = MAX_ITEMS,
                 params=None) -> None:
        self._mav, self._send, self._send_all = mav, send, send_all
        self._call, self._warn = call, warn
        self.home_lla = home_lla
        self.retry_s, self.timeout_s = float(retry_s), float(timeout_s)
        self._clock = clock
        self.stats = stats if stats is not None else {}
        self.max_items = max_items
        self._stored: tuple[StoredItem, ...] = ()   # seq 1..N as ArduCopter keeps them
        self._home_counted = True      # MIS_TOTAL counts home (0 after a clear until armed)
        self._params = params          # a ParamStore: MIS_TOTAL kept equal to the download count
        self._publish_total(1)
        self._upload: _Upload | None = None
        self._request_warned = False   # "got MISSION_REQUEST" said since the last upload
        self._dispatch = {"MISSION_COUNT": self._on_count, "MISSION_ITEM": self._on_item,
                          "MISSION_ITEM_INT": self._on_item,
                          "MISSION_REQUEST_LIST": self._on_request_list,
                          "MISSION_REQUEST": self._on_request,
                          "MISSION_REQUEST_INT": self._on_request,
                          "MISSION_CLEAR_ALL": self._on_clear_all,
                          "MISSION_SET_CURRENT": self._on_set_current, "MISSION_ACK": self._on_ack}

    # ------------------------------------------------------------ state
    @property
    def count(self) -> int:
        """Number of stored flown items (seq 1..N)."""
        return len(self._stored)

    @property
    def stored_items(self) -> tuple[StoredItem, ...]:
        return self._stored

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def _bump(self, key: str) -> None:
        self.stats[key] = self.stats.get(key, 0) + 1

    # ------------------------------------------------------------ entry points
    def handle(self, link, msg, status: FlightStatus) -> None:
        self._bump("mission_messages")
        self._dispatch[msg.get_type()](link, msg, status)

    def update(self) -> None:
        """Re-send the pending request every retry_s; give up timeout_s after the last
        accepted item."""
        up = self._upload
        if up is None:
            return
        now = self._clock()
        if now - up.last_accept_s > self.timeout_s:
            self._upload = None
            self._bump("mission_timeouts")
            self._send(up.link, self._mav.mission_ack_encode(
                up.sysid, up.compid, R.MAV_MISSION_OPERATION_CANCELLED, MISSION))
            self._warn("Mission upload timeout")
        elif now - up.last_request_s >= self.retry_s:
            self._request(up)

    def set_current(self, seq: int) -> CommandResult:
        """Continue the mission from seq (0 means the first item, as ArduPilot)."""
        if self.count == 0:
            return CommandResult(Result.DENIED, "Mission: no mission loaded")
        if not 0 <= seq <= self.count:
            return CommandResult(Result.DENIED, f"Mission: item {seq} not in 1..{self.count}")
        return self._call(SetCurrentItem(max(1, seq)))

    # ------------------------------------------------------------ helpers
    def _ack(self, link, msg, result: int, mission_type: int = MISSION) -> None:
        self._send(link, self._mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                      result, mission_type))

    def _request(self, up: _Upload) -> None:
        up.last_request_s = self._clock()
        self._send(up.link, self._mav.mission_request_encode(up.sysid, up.compid, up.next_seq,
                                                             MISSION))

    def _from_uploader(self, msg) -> bool:
        up = self._upload
        return up is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == (up.sysid,
                                                                                   up.compid)

    def _clear(self) -> CommandResult:
        res = self._call(ClearMission())
        if res.ok:
            self._stored = ()
            self._home_counted = False
            self._publish_total(0)
        return res

    # ------------------------------------------------------------ upload
    def _on_count(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            if not self._from_uploader(msg):
                self._ack(link, msg, R.MAV_MISSION_DENIED)     # someone else is uploading
                return
            self._upload = None                                # same GCS: a fresh start
            self._bump("mission_restarts")
        if msg.count > self.max_items:
            self._ack(link, msg, R.MAV_MISSION_NO_SPACE)
            self._warn(f"Only {self.max_items} items are supported")
            return
        self._request_warned = False
        if msg.count == 0:
            res = self._clear()
            self._ack(link, msg, mission_result(res))
            if res.ok:
                self._warn("Flight plan received", INFO)
            elif res.reason:
                self._warn(res.reason)
            return
        now = self._clock()
        up = _Upload(link, msg.get_srcSystem(), msg.get_srcComponent(), msg.count, now,
                     last_accept_s=now)
        self._upload = up
        self._request(up)

    def _on_item(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        up = self._upload
        if msg.get_type() == "MISSION_ITEM" and not (up is not None and up.float_warned):
            if up is not None:
                up.float_warned = True
            self._warn("got MISSION_ITEM; GCS should send MISSION_ITEM_INT")
        if msg.current in (2, 3):                              # a guided request, not an item
            self._guided_item(link, msg, status)
            return
        if up is None:
            self._ack(link, msg, R.MAV_MISSION_ERROR)          # no upload in progress
            return
        if msg.seq != up.next_seq:
            self._bump("mission_out_of_sequence")
            self._ack(link, msg, R.MAV_MISSION_INVALID_SEQUENCE)
            return
        if not self._from_uploader(msg):
            self._ack(link, msg, R.MAV_MISSION_DENIED)
            return
        got = decode_item(msg, up.count, status, self.home_lla)
        if isinstance(got, ItemError):
            self._ack(link, msg, got.result)
            if got.say:
                self._warn(f"Item {msg.seq}: {got.reason}")
            else:
                log.info("mission item %d refused: %s", msg.seq, got.reason)
            if got.fatal:
                self._upload = None
                self._bump("missions_refused")
            return
        stored, item = got
        if item is not None:                                   # seq 0 (home) is not stored
            up.stored.append(stored)
            up.items.append(item)
        up.next_seq += 1
        up.last_accept_s = self._clock()
        if up.next_seq < up.count:
            self._request(up)
        else:
            self._complete(link, msg, up)

    def _guided_item(self, link, msg, status) -> None:
        """MISSION_ITEM(_INT) with current 2 (fly there in GUIDED) or 3 (change altitude):
        ArduCopter answers ERROR outside GUIDED for 2, and ACCEPTED for 3 (ignored here)."""
        if msg.current == 3:
            self._ack(link, msg, R.MAV_MISSION_ACCEPTED)
            return
        got = decode_item(msg, 2, status, self.home_lla)
        if isinstance(got, ItemError):
            self._ack(link, msg, got.result)
            return
        item = got[1] or to_mission_item(got[0], status, self.home_lla)
        if isinstance(item, ItemError) or item.pos_ned_m is None:
            self._ack(link, msg, R.MAV_MISSION_ERROR)
            return
        ok = status.mode == FlightMode.GUIDED and self._call(GuidedTarget(pos_ned_m=item.pos_ned_m)).ok
        self._ack(link, msg, R.MAV_MISSION_ACCEPTED if ok else R.MAV_MISSION_ERROR)

    def _complete(self, link, msg, up: _Upload) -> None:
        self._upload = None
        if up.items:
            res = self._call(LoadMission(Mission(tuple(up.items))))
            if res.ok:
                self._stored, self._home_counted = tuple(up.stored), True
                self._publish_total(len(self._stored) + 1)
        else:
            res = self._clear()
        result = mission_result(res)
        self._bump("missions_accepted" if res.ok else "missions_refused")
        self._ack(link, msg, result)
        if res.ok:
            self._warn("Flight plan received", INFO)
        else:
            self._warn(res.reason or "Mission refused")

    def _on_ack(self, link, msg, status) -> None:
        """A GCS's MISSION_ACK ends its download (nothing to do): ArduCopter ignores them."""

    # ------------------------------------------------------------ download
    def _total(self, status: FlightStatus) -> int:
        """MISSION_COUNT of a download (MIS_TOTAL): the items and home. After a clear an empty
        store counts nothing until home is set again (arming), as ArduCopter's."""
        if status.armed and not self._home_counted:
            self._home_counted = True
            self._publish_total(self.count + 1)
        return self.count + 1 if (self.count or self._home_counted) else 0

    def _publish_total(self, total: int) -> None:
        """MIS_TOTAL (AP_Mission's count parameter) follows the stored mission."""
        if self._params is not None and "MIS_TOTAL" in self._params.names:
            self._params.set("MIS_TOTAL", total)

    def note_status(self, status: FlightStatus) -> None:
        """Called with each new status: arming counts home again (``_total``)."""
        if status.armed and not self._home_counted:
            self._total(status)

    def _on_request_list(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt in (FENCE, RALLY):
            self._send(link, self._mav.mission_count_encode(msg.get_srcSystem(),
                                                            msg.get_srcComponent(), 0, mt))
            return
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            self._ack(link, msg, R.MAV_MISSION_DENIED)
            return
        self._send(link, self._mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                        self._total(status), MISSION))

    def _on_request(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        as_int = msg.get_type() == "MISSION_REQUEST_INT"
        if as_int and self._upload is not None:
            self._ack(link, msg, R.MAV_MISSION_DENIED)
            return
        seq, src = msg.seq, (msg.get_srcSystem(), msg.get_srcComponent())
        total = self._total(status)
        if seq != 0 and not 1 <= seq < total:
            if as_int:                        # ArduCopter re-states the count first
                self._send(link, self._mav.mission_count_encode(*src, total, MISSION))
            self._ack(link, msg, R.MAV_MISSION_INVALID_SEQUENCE)
            return
        if not as_int and not self._request_warned:
            self._request_warned = True
            self._warn("got MISSION_REQUEST; use MISSION_REQUEST_INT!")
        item = home_stored(u.ned_to_lla(tuple(status.home_ned_m), self.home_lla)) if seq == 0 \
            else self._stored[seq - 1]
        current = download_current(item, getattr(status, "mission_current", 0))
        enc = item.encode_int if as_int else item.encode_float
        self._send(link, enc(self._mav, *src, current))

    # ------------------------------------------------------------ clear, current
    def _on_clear_all(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt in (FENCE, RALLY):
            self._ack(link, msg, R.MAV_MISSION_ACCEPTED, mt)   # nothing stored: nothing to clear
            return
        if mt != MISSION:                         # ALL too: ArduCopter 4.7 answers UNSUPPORTED
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            if not self._from_uploader(msg):      # ArduCopter: DENIED for the other GCS, then
                self._ack(link, msg, R.MAV_MISSION_DENIED, mt)   # ERROR; the upload goes on
                self._ack(link, msg, R.MAV_MISSION_ERROR, mt)
                return
            self._upload = None                   # the uploader: cancels it, then clears
        res = self._clear()
        self._ack(link, msg, R.MAV_MISSION_ACCEPTED if res.ok else R.MAV_MISSION_ERROR, mt)

    def _on_set_current(self, link, msg, status) -> None:
        if self.set_current(msg.seq).ok:
            # ArduPilot answers with exactly the requested seq (some GCSs use it as the ACK)
            self._send_all(mission_current_message(self._mav, status, msg.seq, self.count))
