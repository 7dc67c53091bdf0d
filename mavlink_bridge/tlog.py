"""Telemetry log (.tlog) as MAVProxy and QGroundControl write it.

Each record: the wall-clock time as an 8-byte big-endian unsigned integer of
microseconds since the unix epoch, then the raw MAVLink frame. pymavlink reads it
with ``mavutil.mavlink_connection("flight.tlog")`` (mavlogdump.py, MAVExplorer).

Signed frames are logged without their signature (incompat flag cleared, CRC
recomputed), as mavlink.io's Message Signing > Logging asks, so a published log
does not hand out signature material.

Durability: records go to a buffered file that is flushed to the OS when at least
``flush_interval_s`` (wall) has passed since the last flush, checked on every record
and on every ``tick()`` (the bridge calls it from each poll). A process killed with
SIGKILL therefore loses at most the last ``flush_interval_s`` of records (the OS
keeps what was flushed); a power cut can lose what the OS had not written yet.
"""
from __future__ import annotations

import logging
import os
import struct
import time

from mavlink_bridge.dialect import unsigned_copy

log = logging.getLogger(__name__)
_STAMP = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str, flush_interval_s: float = 0.5, clock=time.time) -> None:
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        self.path = path
        self._f = open(path, "ab", buffering=64 * 1024)
        self._clock = clock
        self._interval = flush_interval_s
        self._last_flush = time.monotonic()
        self.records = 0
        self.errors = 0

    def write(self, frame: bytes, wall_s: float | None = None) -> None:
        if self._f is None:
            return
        t = self._clock() if wall_s is None else wall_s
        try:
            self._f.write(_STAMP.pack(int(t * 1e6) & 0xFFFFFFFFFFFFFFFF) + unsigned_copy(frame))
            self.records += 1
        except (OSError, ValueError) as exc:
            self.errors += 1
            if self.errors == 1:
                log.warning("tlog %s: write failed: %s", self.path, exc)
        self.tick()

    def tick(self) -> None:
        """Flush if the interval has passed (call often; cheap otherwise)."""
        now = time.monotonic()
        if self._f is not None and now - self._last_flush >= self._interval:
            self._last_flush = now
            self.flush()

    def flush(self) -> None:
        try:
            if self._f is not None:
                self._f.flush()
        except (OSError, ValueError) as exc:
            self.errors += 1
            log.warning("tlog %s: flush failed: %s", self.path, exc)

    def close(self) -> None:
        if self._f is not None:
            self.flush()
            try:
                self._f.close()
            except OSError:
                pass
            self._f = None
