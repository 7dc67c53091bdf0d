"""MAVLink 2 message signing for the bridge (mavlink.io "Message Signing").

Key: 32 bytes, read from a file (never from the command line): either 64 hex
characters, or any other text taken as a passphrase and hashed with SHA-256, as
MAVProxy's ``signing setup PASSPHRASE`` does (``hashlib.sha256(passphrase).digest()``),
so ``signing setup`` with the same passphrase in MAVProxy gives the same key.

Incoming (``Verifier.check``): the signature is checked here on the raw frame, not
by pymavlink, so that the policy is per message and every refusal is counted:

* a signed frame is accepted iff its 48-bit signature is right *and* its timestamp is
  newer than the last accepted one of its stream ``(link_id, sysid, compid)`` *and*
  not more than one minute (6 000 000 × 10 µs) behind our timestamp (the larger of the
  wall clock and the newest accepted timestamp). A stream's timestamp is only updated
  by a correctly signed frame (pymavlink's own check updates it before comparing the
  signature, so forged frames could block a stream; ours cannot).
* an unsigned frame is accepted only for ``ALLOWED_UNSIGNED`` (RADIO_STATUS and
  ArduPilot's RADIO, which telemetry radios inject themselves, as mavlink.io and
  MAVProxy allow). Everything else unsigned is refused: mavlink.io says packets outside
  the acceptance rules must be rejected, or signing gains nothing — an unsigned
  PARAM_REQUEST_LIST would hand out the parameter table, an unsigned HEARTBEAT would
  keep a GCS failsafe quiet, an unsigned TIMESYNC would make us transmit on request.

Outgoing: pymavlink signs (``mav.signing``) with a per-link link_id; the bridge keeps
each link's timestamp at least the wall clock and at least the newest accepted one.
"""
from __future__ import annotations

import hashlib
import hmac
import logging
import os
import stat
import struct
import time
from dataclasses import dataclass

from mavlink_bridge.dialect import IFLAG_SIGNED, SIGNATURE_LEN, V2, mavlink as ml

log = logging.getLogger(__name__)

EPOCH_2015_S = 1420070400            # 2015-01-01 00:00:00 UTC in unix seconds
ONE_MINUTE = 6_000_000               # in 10 µs units
ALLOWED_UNSIGNED = frozenset({ml.MAVLINK_MSG_ID_RADIO_STATUS, ml.MAVLINK_MSG_ID_RADIO})

# what the verdicts are counted as in the bridge's stats
OK_SIGNED, OK_UNSIGNED_ALLOWED = "signed_ok", "unsigned_allowed"
UNSIGNED, BAD_SIGNATURE, REPLAY, TOO_OLD = ("unsigned_refused", "bad_signature",
                                            "replay_refused", "stale_refused")


class KeyFileError(ValueError):
    pass


def key_from_text(text: str) -> bytes:
    """64 hex characters -> those 32 bytes; anything else -> SHA-256 of the passphrase."""
    t = text.strip()
    if len(t) == 64:
        try:
            return bytes.fromhex(t)
        except ValueError:
            pass
    if not t:
        raise KeyFileError("signing key file is empty")
    return hashlib.sha256(t.encode("utf-8")).digest()


def load_key_file(path: str) -> bytes:
    """Read the key; warn (logging) if the file is readable by group or others."""
    try:
        st = os.stat(path)
        with open(path, "r", encoding="utf-8", errors="strict") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"cannot read signing key file {path}: {exc}") from None
    if st.st_mode & (stat.S_IRGRP | stat.S_IROTH | stat.S_IWGRP | stat.S_IWOTH):
        log.warning("signing key file %s is readable or writable by group/others "
                    "(mode %o): chmod 600 it", path, stat.S_IMODE(st.st_mode))
    return key_from_text(text)


def timestamp_now(wall_s: float | None = None) -> int:
    """Signing timestamp (10 µs since 2015-01-01) of the wall clock."""
    t = time.time() if wall_s is None else wall_s
    return int(max(t - EPOCH_2015_S, 0.0) * 100_000)


def is_signed(frame: bytes) -> bool:
    return len(frame) > 3 and frame[0] == V2 and bool(frame[2] & IFLAG_SIGNED)


@dataclass
class Verdict:
    accepted: bool
    reason: str           # one of the constants above
    timestamp: int = 0


class Verifier:
    """Incoming signature policy; one per bridge (streams are global: a frame captured on
    one link and replayed on another is still a replay)."""

    MAX_STREAMS = 4096

    def __init__(self, key: bytes, clock=time.time) -> None:
        if len(key) != 32:
            raise KeyFileError("signing key must be 32 bytes")
        self.key = bytes(key)
        self._clock = clock
        self.timestamp = timestamp_now(clock())
        self._streams: dict[tuple[int, int, int], int] = {}

    def local_timestamp(self) -> int:
        self.timestamp = max(self.timestamp, timestamp_now(self._clock()))
        return self.timestamp

    def check(self, msg_id: int, frame: bytes) -> Verdict:
        if not is_signed(frame):
            if msg_id in ALLOWED_UNSIGNED:
                return Verdict(True, OK_UNSIGNED_ALLOWED)
            return Verdict(False, UNSIGNED)
        if len(frame) < 10 + 2 + SIGNATURE_LEN:
            return Verdict(False, BAD_SIGNATURE)
        link_id = frame[-13]
        tlow, thigh = struct.unpack("<IH", frame[-12:-6])
        ts = tlow | thigh << 32
        expect = hashlib.sha256(self.key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(expect, bytes(frame[-6:])):
            return Verdict(False, BAD_SIGNATURE, ts)
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None and ts <= last:
            return Verdict(False, REPLAY, ts)
        if ts + ONE_MINUTE < self.local_timestamp():
            return Verdict(False, TOO_OLD, ts)
        if last is None and len(self._streams) >= self.MAX_STREAMS:
            self._streams.clear()      # forgery cannot get here: the signature was right
        self._streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        return Verdict(True, OK_SIGNED, ts)


def setup_outgoing(mav, key: bytes, link_id: int, timestamp: int) -> None:
    """Sign everything sent through this pymavlink MAVLink object."""
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id & 0xFF
    mav.signing.timestamp = timestamp
    mav.signing.allow_unsigned_callback = None
