"""A ground station's MAVLink link to one vehicle, and the mission protocol over it.

Used by tools/mission.py. Written to work unchanged against fc-sim and a real
ArduCopter (checked against ArduCopter 4.7.0-dev SITL), which differ in what they do
unasked; the ArduCopter behaviour it copes with:

* it streams nothing but HEARTBEAT until asked, and sends STATUSTEXT only to a link it
  has heard from: :class:`Link` sends a GCS HEARTBEAT every second from the start (in
  every wait), :meth:`Link.request_streams` asks for what the tools read, both ways
  (REQUEST_DATA_STREAM, then SET_MESSAGE_INTERVAL, which a later REQUEST_DATA_STREAM
  would overwrite), and :meth:`Link.wait_streams` asks again until it comes;
* it refuses to arm for ~40 s of simulated time after boot ("PreArm: Need Position
  Estimate"), and may refuse GUIDED before it has a position: :meth:`Link.arm` retries
  both until a deadline, saying why;
* it asks for mission items with MISSION_REQUEST (fc-sim with MISSION_REQUEST_INT):
  :func:`upload` answers both with MISSION_ITEM_INT (a float MISSION_ITEM's lat/lon
  go through float32 there: up to 0.3 m off);
* at a high speedup (fc-sim's ``--speedup 0``, ArduPilot's ``--speedup 50``) its
  streams, timed in simulated time, come at thousands of messages a second: a UDP
  :class:`Link` asks for a 4 MiB receive buffer (``RCVBUF_BYTES``), so that a script
  the machine leaves unscheduled for a few tens of milliseconds does not lose a
  COMMAND_ACK in the kernel's default ~208 KiB (the kernel caps the request at
  net.core.rmem_max);
* right after boot its mission protocol does not exist yet: MISSION_COUNT gets
  MISSION_ACK UNSUPPORTED, then NO_SPACE with "Only 0 items are supported", or no
  answer at all: :func:`upload` retries for ``boot_wait`` seconds (and
  :func:`clear`, :func:`download` likewise).
"""
from __future__ import annotations

import os
import socket
import time
from dataclasses import fields as _dc_fields

# pymavlink chooses the wire version (MAVLink 1 or 2 message classes) from MAVLINK20 at
# import time; MAVLink 2 is needed for mission_type and is what fc-sim and ArduPilot speak.
os.environ["MAVLINK20"] = "1"

import click  # noqa: E402
from pymavlink import mavutil  # noqa: E402

import mission_files as mf  # noqa: E402


ml = mavutil.mavlink
GCS_SYSID = 255
GCS_COMPID = ml.MAV_COMP_ID_MISSIONPLANNER
RCVBUF_BYTES = 4 << 20   # a UDP link's receive buffer (see the module docstring)
BOOT_WAIT_S = 30.0       # how long a vehicle that is still booting may refuse an upload
#: what the tools read, as (stream, Hz) for REQUEST_DATA_STREAM and (message, Hz)
STREAMS = ((ml.MAV_DATA_STREAM_POSITION, 5), (ml.MAV_DATA_STREAM_EXTENDED_STATUS, 2))
INTERVALS = ((ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5.0),
             (ml.MAVLINK_MSG_ID_MISSION_CURRENT, 2.0),
             (ml.MAVLINK_MSG_ID_HOME_POSITION, 0.5))


class MissionError(click.ClickException):
    """A protocol failure or refusal; exit status 1 with the message."""


def result_name(code: int) -> str:
    e = ml.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e else f"MAV_MISSION_RESULT {code}"


def cmd_result_name(code: int | None) -> str:
    if code is None:
        return "no answer"
    e = ml.enums["MAV_RESULT"].get(code)
    return e.name if e else f"MAV_RESULT {code}"


class Link:
    """A pymavlink connection that finds the vehicle, beats as a GCS and filters."""

    def __init__(self, url: str, baud: int = 57600, log=click.echo, quiet: bool = False):
        self.url, self.log, self.quiet = url, log, quiet
        self.m = mavutil.mavlink_connection(url, baud=baud, source_system=GCS_SYSID,
                                            source_component=GCS_COMPID)
        sock = getattr(self.m, "port", None)
        if isinstance(sock, socket.socket) and sock.type == socket.SOCK_DGRAM:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self.target_system = self.target_component = 0
        self._last_hb = 0.0
        self.armed: bool | None = None
        self.mode: str | None = None
        self.custom_mode: int | None = None
        self.home: tuple[float, float, float] | None = None   # from HOME_POSITION
        self.last_gpi = None
        self.texts: list[tuple[float, str]] = []              # (monotonic, STATUSTEXT)

    def close(self):
        try:
            self.m.close()
        except Exception:  # noqa: BLE001 - closing a dead link is not an error
            pass

    def heartbeat(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_hb >= 1.0:
            self._last_hb = now
            self.m.mav.heartbeat_send(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0,
                                      ml.MAV_STATE_ACTIVE)

    def _from_vehicle(self, msg) -> bool:
        if not self.target_system:
            return True
        if msg.get_srcSystem() != self.target_system:
            return False
        return getattr(msg, "target_system", None) in (None, 0, GCS_SYSID)

    def _track(self, msg) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcComponent() == self.target_component:
            self.armed = bool(msg.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = msg.custom_mode
            self.mode = mavutil.mode_string_v10(msg)
        elif t == "STATUSTEXT":
            self.texts = self.texts[-49:] + [(time.monotonic(), msg.text)]
            if not self.quiet:
                self.log(f"  vehicle: {msg.text}")
        elif t == "HOME_POSITION":
            self.home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif t == "GLOBAL_POSITION_INT":
            self.last_gpi = msg

    def text_since(self, t0: float, *prefixes: str) -> str | None:
        """The last STATUSTEXT since monotonic t0 that starts with one of prefixes."""
        got = [s for t, s in self.texts if t >= t0 and s.startswith(prefixes)]
        return got[-1] if got else None

    def recv(self, types, timeout: float):
        """The next message from the vehicle of one of types (None = any), or None at timeout."""
        deadline = time.monotonic() + timeout
        while True:
            self.heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.m.recv_match(blocking=True, timeout=min(left, 0.1))
            if msg is None or msg.get_type() == "BAD_DATA" or not self._from_vehicle(msg):
                continue
            self._track(msg)
            if types is None or msg.get_type() in types:
                return msg

    def wait_vehicle(self, timeout: float = 15.0) -> None:
        """Wait for an autopilot's HEARTBEAT (not another GCS's) and target it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.heartbeat(force=True)
            hb = self.recv({"HEARTBEAT"}, min(1.0, max(0.01, deadline - time.monotonic())))
            if hb is None or hb.type == ml.MAV_TYPE_GCS or \
                    hb.autopilot == ml.MAV_AUTOPILOT_INVALID:
                continue
            self.target_system, self.target_component = hb.get_srcSystem(), hb.get_srcComponent()
            self.m.target_system, self.m.target_component = self.target_system, \
                self.target_component
            self._track(hb)
            return
        raise MissionError(f"no vehicle heartbeat on {self.url} within {timeout:g} s")

    # ---- commands, streams, mode, arming ------------------------------------
    def command(self, cmd: int, *params: float, timeout: float = 2.0, retries: int = 3,
                wait_ack: bool = True) -> int | None:
        """COMMAND_LONG with retries; the COMMAND_ACK result (None when nothing answered)."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            self.m.mav.command_long_send(self.target_system, self.target_component, cmd,
                                         attempt, *p)
            if not wait_ack:
                return None
            deadline = time.monotonic() + timeout
            while (ack := self.recv({"COMMAND_ACK"}, deadline - time.monotonic())) is not None:
                if ack.command != cmd:
                    continue
                if ack.result == ml.MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + timeout
                    continue
                return ack.result
        return None

    def request_streams(self) -> None:
        """Ask for position and mission progress (ArduCopter sends nothing unasked)."""
        for stream, hz in STREAMS:
            self.m.mav.request_data_stream_send(self.target_system, self.target_component,
                                                stream, hz, 1)
        for msg_id, hz in INTERVALS:
            self.command(ml.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz, wait_ack=False)

    def wait_streams(self, types=("GLOBAL_POSITION_INT",), timeout: float = 20.0):
        """request_streams, again every 3 s until one of types arrives; that message."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.request_streams()
            msg = self.recv(set(types), min(3.0, deadline - time.monotonic()))
            if msg is not None:
                return msg
        raise MissionError(f"no {'/'.join(types)} from the vehicle within {timeout:g} s, "
                           "although requested (REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL)")

    def request_mode(self, name: str, timeout: float = 5.0) -> str | None:
        """Ask for ArduCopter mode name; None once the HEARTBEAT shows it, else why not."""
        custom = {v: k for k, v in mavutil.mode_mapping_acm.items()}.get(name)
        if custom is None:
            raise MissionError(f"unknown ArduCopter mode {name}")
        t0 = time.monotonic()
        res = self.command(ml.MAV_CMD_DO_SET_MODE, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom)
        if res == ml.MAV_RESULT_UNSUPPORTED:           # older firmware: legacy SET_MODE
            self.m.mav.set_mode_send(self.target_system, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                     custom)
        elif res not in (ml.MAV_RESULT_ACCEPTED, None):
            self.recv(set(), 0.3)                       # the reason follows the ACK
            text = self.text_since(t0, "Mode change")   # "Mode change to GUIDED failed: ..."
            return f"{cmd_result_name(res)}" + (f" ({text})" if text else "")
        deadline = time.monotonic() + timeout
        while self.custom_mode != custom:
            if self.recv({"HEARTBEAT"}, deadline - time.monotonic()) is None:
                return f"the vehicle did not report mode {name} within {timeout:g} s"
        return None

    def set_mode(self, name: str, timeout: float = 5.0) -> None:
        why = self.request_mode(name, timeout)
        if why is not None:
            raise MissionError(f"mode {name} refused: {why}")

    def arm(self, mode: str | None = None, timeout: float = 120.0, log=None) -> None:
        """Arm (in mode, set first), retrying while the vehicle refuses: pre-arm checks, no
        position yet (an ArduCopter SITL needs ~40 s of simulated time after boot)."""
        log = log or self.log
        deadline = time.monotonic() + timeout
        why = last = None
        while not self.armed:
            if time.monotonic() > deadline:
                raise MissionError(f"the vehicle did not arm within {timeout:g} s: {why}")
            t0 = time.monotonic()
            if mode is not None and self.mode != mode:
                why = self.request_mode(mode)
                why = why and f"mode {mode} refused: {why}"
            else:
                res = self.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=1)
                until = time.monotonic() + (3.0 if res in (ml.MAV_RESULT_ACCEPTED, None) else 0.3)
                while not self.armed and time.monotonic() < until:
                    self.recv({"HEARTBEAT"}, until - time.monotonic())
                text = self.text_since(t0, "PreArm:", "Arm:")
                why = None if self.armed else \
                    f"arming {cmd_result_name(res)}" + (f" ({text})" if text else "")
            if why and why != last:
                log(f"vehicle not ready: {why}; retrying for up to {timeout:g} s" if last is None
                    else f"  still not ready: {why}")
                last = why
            if why:
                self.recv(set(), min(1.0, max(0.0, deadline - time.monotonic())))


# ---------------------------------------------------------------------------
# The mission protocol (GCS side)
# ---------------------------------------------------------------------------
def _fields(it: mf.Item) -> dict:
    return {f.name: getattr(it, f.name) for f in _dc_fields(mf.Item)}


def _mission_type(msg) -> int:
    return getattr(msg, "mission_type", 0) or 0


def _booting(link: Link, msg) -> bool:
    """A MISSION_ACK refusing MISSION_COUNT that means "not ready yet": ArduCopter right after
    boot answers UNSUPPORTED, then NO_SPACE followed by "Only 0 items are supported"."""
    if msg.type == ml.MAV_MISSION_UNSUPPORTED:
        return True
    if msg.type != ml.MAV_MISSION_NO_SPACE:
        return False
    since = time.monotonic() - 0.1
    until = since + 0.4                               # the STATUSTEXT follows the ACK
    while link.text_since(since, "Only 0 items are supported") is None:
        if link.recv({"STATUSTEXT"}, until - time.monotonic()) is None:
            return False
    return True


def upload(link: Link, items: list[mf.Item], mission_type: int = ml.MAV_MISSION_TYPE_MISSION,
           timeout: float = 1.5, retries: int = 5, boot_wait: float = BOOT_WAIT_S,
           log=None) -> int:
    """Upload items (item 0 = home); the MAV_MISSION_RESULT of the vehicle's MISSION_ACK.

    MISSION_COUNT, then every MISSION_REQUEST_INT *or* MISSION_REQUEST is answered with
    MISSION_ITEM_INT; on a timeout what was sent last is sent again (``retries`` times).
    Until the first item is requested, silence or a refusal that means "still booting"
    (:func:`_booting`) is retried for ``boot_wait`` seconds, with a log line.
    """
    log = log or link.log
    items = [mf.Item(**{**_fields(it), "seq": i, "mission_type": mission_type})
             for i, it in enumerate(items)]
    n = len(items)
    ts, tc = link.target_system, link.target_component
    t0 = time.monotonic()
    boot_deadline = t0 + max(boot_wait, timeout * retries)
    waiting = None              # why MISSION_COUNT is being repeated (logged once)

    def send_count():
        link.m.mav.mission_count_send(ts, tc, n, mission_type)

    def not_ready(why: str) -> None:
        nonlocal waiting
        if time.monotonic() > boot_deadline:
            raise MissionError(f"upload: {why} for {time.monotonic() - t0:.0f} s: the "
                               "vehicle's mission protocol did not start")
        if waiting is None:
            log(f"upload: {why}: vehicle not ready (booting?); retrying for up to "
                f"{boot_deadline - t0:.0f} s")
        waiting = why

    resend, sent, tries = send_count, set(), 0
    resend()
    while True:
        msg = link.recv({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, timeout)
        if msg is None:
            if sent:
                tries += 1
                if tries > retries:
                    raise MissionError(f"upload: no answer from the vehicle after {retries} "
                                       f"retries (last sent: item {max(sent)})")
            else:
                not_ready("no answer to MISSION_COUNT")
            resend()
            continue
        if _mission_type(msg) != mission_type:
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == ml.MAV_MISSION_ACCEPTED and n and (n - 1) not in sent:
                continue               # a stale ACK of an earlier transaction
            if sent or not _booting(link, msg):
                return msg.type
            not_ready(f"MISSION_COUNT refused with {result_name(msg.type)}")
            link.recv(set(), 0.5)
            resend()
            continue
        seq = msg.seq
        if not 0 <= seq < n:
            continue                    # not ours to answer; the vehicle will time out and retry
        tries = 0

        def send_item(seq=seq):
            link.m.mav.send(items[seq].to_int_msg(ts, tc))

        resend = send_item
        resend()
        sent.add(seq)


def download(link: Link, mission_type: int = ml.MAV_MISSION_TYPE_MISSION, timeout: float = 1.5,
             retries: int = 5, boot_wait: float = BOOT_WAIT_S) -> list[mf.Item]:
    """MISSION_REQUEST_LIST, MISSION_REQUEST_INT for every seq, MISSION_ACK: the items as the
    vehicle sent them (:func:`mission_stored.ardupilot_stored` normalises them)."""
    ts, tc = link.target_system, link.target_component
    count = _ask(link, lambda: link.m.mav.mission_request_list_send(ts, tc, mission_type),
                 "MISSION_COUNT", mission_type, timeout, retries, boot_wait, "download").count
    items = []
    for seq in range(count):
        got = None
        for attempt in range(retries + 1):
            if attempt < (retries + 1) // 2 + 1:
                link.m.mav.mission_request_int_send(ts, tc, seq, mission_type)
            else:                                      # a vehicle that only knows the old one
                link.m.mav.mission_request_send(ts, tc, seq, mission_type)
            until = time.monotonic() + timeout
            while got is None:
                msg = link.recv({"MISSION_ITEM_INT", "MISSION_ITEM"}, until - time.monotonic())
                if msg is None:
                    break
                if msg.seq == seq and _mission_type(msg) == mission_type:
                    got = mf.Item.from_msg(msg)
            if got is not None:
                break
        if got is None:
            raise MissionError(f"download: item {seq} of {count} not received after "
                               f"{retries} retries")
        items.append(got)
    link.m.mav.mission_ack_send(ts, tc, ml.MAV_MISSION_ACCEPTED, mission_type)
    return items


def clear(link: Link, mission_type: int = ml.MAV_MISSION_TYPE_MISSION, timeout: float = 1.5,
          retries: int = 5, boot_wait: float = BOOT_WAIT_S) -> int:
    """MISSION_CLEAR_ALL; the MISSION_ACK's result (UNSUPPORTED while booting is retried)."""
    ts, tc = link.target_system, link.target_component
    return _ask(link, lambda: link.m.mav.mission_clear_all_send(ts, tc, mission_type),
                "MISSION_ACK", mission_type, timeout, retries, boot_wait, "clear").type


def _ask(link: Link, send, answer: str, mission_type: int, timeout: float, retries: int,
         boot_wait: float, what: str):
    """send() until the vehicle answers with a message of type answer; silence is retried
    ``retries`` times, MISSION_ACK UNSUPPORTED (ArduCopter booting) for ``boot_wait`` s."""
    deadline, tries = time.monotonic() + boot_wait, 0
    while tries <= retries:
        send()
        msg = link.recv({answer, "MISSION_ACK"}, timeout)
        if msg is None:
            tries += 1
            continue
        ack = msg.type if msg.get_type() == "MISSION_ACK" else None
        if _mission_type(msg) != mission_type or (ack == ml.MAV_MISSION_ACCEPTED and
                                                  answer != "MISSION_ACK"):
            continue                                   # not for us, or a stale ACK
        if ack == ml.MAV_MISSION_UNSUPPORTED and time.monotonic() < deadline:
            link.recv(set(), 0.5)
            continue
        if msg.get_type() == answer:
            return msg
        raise MissionError(f"{what}: refused with {result_name(msg.type)}")
    raise MissionError(f"{what}: no answer from the vehicle after {retries} retries")
