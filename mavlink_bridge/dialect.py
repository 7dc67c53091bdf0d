"""The one place that chooses the MAVLink wire version and dialect.

pymavlink decides between MAVLink 1 and 2 from the ``MAVLINK20`` environment
variable, read when ``mavutil`` picks a dialect (at import and in every
``set_dialect``). We set it here, before importing ``mavutil``, so every
connection this process opens speaks MAVLink 2 (needed for STATUSTEXT chunking,
extension fields and 24-bit message ids such as AUTOPILOT_VERSION's uid2), and we
name the dialect explicitly ("ardupilotmega", which includes "common") instead of
relying on pymavlink's default. Every other module imports ``mavlink`` from here.

``MAVLINK_DIALECT`` is set too, before ``mavutil`` is imported: without it mavutil loads
its default "all" dialect at import (both wire versions, about 40 ms of fc-sim's start,
before its first HEARTBEAT) only for ``set_dialect`` to replace it at once. mavutil also
imports the MAVLink 1 "all" dialect unconditionally, only so that PyInstaller bundles it
(inside ``try: ... except Exception``, for installs without it): that import (about 15 ms,
unused here) is answered "absent" while mavutil loads, and unmarked afterwards, so the
module still imports normally for anyone who asks for it.
"""
from __future__ import annotations

import os

DIALECT = "ardupilotmega"
os.environ["MAVLINK20"] = "1"
os.environ["MAVLINK_DIALECT"] = DIALECT

import sys  # noqa: E402

_V1_ALL = "pymavlink.dialects.v10.all"
_blocked = _V1_ALL not in sys.modules
if _blocked:
    sys.modules[_V1_ALL] = None         # an import of it raises ImportError at once
try:
    from pymavlink import mavutil  # noqa: E402  (must follow the environment variables)
finally:
    if _blocked and sys.modules.get(_V1_ALL, 0) is None:
        del sys.modules[_V1_ALL]
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

mavutil.set_dialect(DIALECT)

from mavlink_bridge.endpoints import (  # noqa: E402,F401  (re-exported)
    check_endpoint, split_serial)


class EndpointError(OSError):
    """A MAVLink endpoint could not be opened (its text says which one and why)."""


def connect(endpoint: str, sysid: int, compid: int) -> mavutil.mavfile:
    """Open one MAVLink 2 endpoint (``udpin:``, ``udpout:``, ``tcp:``, or a serial
    device as ``DEVICE,BAUD``, e.g. ``/dev/ttyUSB0,57600``; pyserial underneath).

    sysid/compid are what we put in the header of every message we send.
    Raises EndpointError naming the endpoint when it cannot be opened (a TCP server
    that refuses, after pymavlink's own retries; a serial device that is missing or busy;
    an address that cannot be bound).
    """
    device, baud = split_serial(endpoint)
    kwargs = {"baud": baud} if baud is not None else {}
    try:
        return mavutil.mavlink_connection(device, source_system=sysid, source_component=compid,
                                          dialect=DIALECT, **kwargs)
    except (OSError, ValueError, OverflowError) as exc:  # SerialException is an OSError
        raise EndpointError(f"cannot open MAVLink endpoint {endpoint!r}: {exc}") from None


# ----------------------------------------------------------------- frame scanning
V1, V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
MAX_FRAME_LEN = mavlink.HEADER_LEN_V2 + 255 + 2 + SIGNATURE_LEN
MAX_RESYNCS = 64      # failed frame candidates per read before the rest is discarded


class FrameScanner:
    """Bytes -> MAVLink messages, with the parser state under the bridge's control.

    pymavlink's ``parse_char`` keeps one byte stream per connection: garbage whose
    tail looks like a frame header makes it wait for the announced length and the
    next valid frames are swallowed. Here a datagram (UDP) is scanned on its own
    (``feed(data, datagram=True)``): frames are taken where a start marker is, a
    candidate that does not decode (bad CRC, length past the end, bad flags) is
    skipped by one byte and scanning goes on, and whatever is left at the end of the
    datagram is counted and discarded, so one bad datagram never affects the next.
    For byte streams (TCP, serial) an incomplete frame at the end is kept for the next
    read, as it must be. Signatures are *not* checked here (the decoder has no key):
    ``mavlink_bridge.signing`` checks the raw frame.

    ``feed`` returns ``(messages, errors)``; errors is a list of reason keys:
    ``bad_prefix``, ``bad_crc``, ``bad_length``, ``truncated``, ``bad_flags``,
    ``unknown_id``, ``resync_limit``.
    """

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._pending = bytearray()            # stream links only

    def reset(self) -> None:
        self._pending = bytearray()

    @property
    def pending(self) -> int:
        return len(self._pending)

    def feed(self, data: bytes, datagram: bool = True) -> tuple[list, list[str]]:
        if datagram:
            buf = bytes(data)
        else:
            self._pending += data
            buf = bytes(self._pending)
        msgs: list = []
        errors: list[str] = []
        i, n, fails = 0, len(buf), 0
        while i < n:
            b = buf[i]
            if b != V1 and b != V2:
                j = i + 1
                while j < n and buf[j] != V1 and buf[j] != V2:
                    j += 1
                errors.append("bad_prefix")
                i = j
                continue
            if b == V2:
                if n - i < 3:
                    flen = None
                else:
                    flags = buf[i + 2]
                    flen = mavlink.HEADER_LEN_V2 + buf[i + 1] + 2 + (SIGNATURE_LEN if flags & IFLAG_SIGNED else 0)
            else:
                flen = None if n - i < 2 else mavlink.HEADER_LEN_V1 + buf[i + 1] + 2
            if flen is None or i + flen > n:
                if not datagram:
                    break                      # wait for the rest of the frame
                errors.append("truncated")
                fails += 1
                i += 1
            else:
                frame = bytearray(buf[i:i + flen])
                reason = None
                if b == V2 and frame[2] & ~IFLAG_SIGNED:
                    reason = "bad_flags"
                else:
                    try:
                        m = self._mav.decode(frame)
                    except Exception as exc:   # MAVError and anything odd
                        text = str(exc)
                        reason = "bad_crc" if "CRC" in text else "bad_length" if "length" in text \
                            else "bad_frame"
                    else:
                        if isinstance(m, mavlink.MAVLink_unknown) or m.get_msgId() < 0:
                            errors.append("unknown_id")
                        else:
                            msgs.append(m)
                        i += flen
                        continue
                errors.append(reason)
                fails += 1
                i += 1
            if fails >= MAX_RESYNCS:
                errors.append("resync_limit")
                i = n
        if not datagram:
            self._pending = bytearray(buf[i:]) if i < n else bytearray()
            if len(self._pending) > 4 * MAX_FRAME_LEN:     # cannot happen; belt and braces
                self._pending = bytearray()
        return msgs, errors


def unsigned_copy(frame: bytes) -> bytes:
    """A signed MAVLink 2 frame without its signature (incompat flag cleared, CRC recomputed).

    mavlink.io (Message Signing, Logging): telemetry logs should not collect signatures.
    Unsigned frames and MAVLink 1 frames are returned unchanged.
    """
    if len(frame) < mavlink.HEADER_LEN_V2 or frame[0] != V2 or not frame[2] & IFLAG_SIGNED:
        return bytes(frame)
    plen = frame[1]
    end = mavlink.HEADER_LEN_V2 + plen
    msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
    cls = mavlink.mavlink_map.get(msg_id)
    if cls is None or len(frame) < end + 2:
        return bytes(frame)
    out = bytearray(frame[:end])
    out[2] &= ~IFLAG_SIGNED
    crc = mavlink.x25crc(out[1:])
    crc.accumulate(bytes([cls.crc_extra]))
    out += crc.crc.to_bytes(2, "little")
    return bytes(out)


def packer(sysid: int = 1, compid: int = 1) -> mavlink.MAVLink:
    """A socket-less MAVLink object: ``*_encode`` builds messages, ``pack``/``parse_char`` test them."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


__all__ = ["DIALECT", "FrameScanner", "check_endpoint", "connect", "mavlink", "mavutil", "packer",
           "split_serial", "unsigned_copy"]
