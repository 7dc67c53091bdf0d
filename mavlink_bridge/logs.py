"""Log download over MAVLink (ArduPilot's AP_Logger_MAVLinkLogTransfer): the DataFlash logs
of the log folder (``dataflash``) to ground stations, as MAVProxy's ``log list`` / ``log
download`` and QGroundControl's Log Download page ask for them.

* LOG_REQUEST_LIST(start, end): one LOG_ENTRY per log in [start, end] (ids 1..N, 1 the
  oldest, as ArduPilot numbers list entries), with its size and time (the file's UTC
  modification time); no logs: one LOG_ENTRY with id 0 and num_logs 0.
* LOG_REQUEST_DATA(id, ofs, count): LOG_DATA packets of up to 90 bytes from ofs, until
  count bytes or the end of the log; the transfer ends with a packet of fewer than 90
  bytes (0 at the end), or when count is reached. An id that is not a log ends any
  transfer.
* LOG_ERASE: every log but the one being written; LOG_REQUEST_END: the transfer stops.
* While armed nothing is sent (ArduPilot's "might be flying"); a request from another link
  while one is served is answered with "Log download in progress", as ArduPilot does (the
  link being served may repeat its requests: MAVProxy does to fill gaps).

Packets go out from ``update`` (called from the bridge's poll), at most PACKETS_PER_UPDATE
each time, so a download never holds up the control loop.
"""
from __future__ import annotations

import calendar
import time

from dataflash.store import erase_all, list_logs

DATA_LEN = 90
PACKETS_PER_UPDATE = 32


class LogServer:
    MESSAGE_TYPES = ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_ERASE", "LOG_REQUEST_END")

    def __init__(self, mav, send, logger, stats: dict, text) -> None:
        """mav: the packer; send(link, msg); logger: the ``dataflash.logger.FlightLogger``
        (its folder, its log being written, its flight controller) or None: no logs;
        text(link, severity, str): a STATUSTEXT to one link."""
        self._mav = mav
        self._send = send
        self.logger = logger
        self.stats = stats
        self._text = text
        self.link = None                  # the link being served
        self._listing: list | None = None  # [(id, info), ...] still to send
        self._num = 0
        self._last = 0
        self._data: tuple[int, bytes] | None = None   # (id, the log's bytes)
        self._ofs = 0
        self._remaining = 0

    def _logs(self):
        return [] if self.logger is None else list_logs(self.logger.folder)

    def _armed(self) -> bool:
        return self.logger is not None and bool(self.logger.fc.commander.armed)

    def handle(self, link, msg) -> None:
        mtype = msg.get_type()
        self.stats["log_requests"] = self.stats.get("log_requests", 0) + 1
        if mtype == "LOG_REQUEST_END":
            self._end()
            return
        if mtype == "LOG_ERASE":
            if self.logger is not None and not self._armed():
                keep = self.logger.file.path if self.logger.file is not None else None
                erase_all(self.logger.folder, keep)
            self._end()
            return
        if self.link is not None and self.link is not link:
            self._text(link, 6, "Log download in progress")
            return
        logs = self._logs()
        if mtype == "LOG_REQUEST_LIST":
            self._num = len(logs)
            if not logs:
                self._listing, self._last = [(0, None)], 0
            else:
                first = max(1, int(msg.start))
                self._last = min(int(msg.end), len(logs))
                self._listing = [(i, logs[i - 1]) for i in range(first, self._last + 1)]
            self._data = None
            self.link = link
            return
        # LOG_REQUEST_DATA
        lid = int(msg.id)
        if not 1 <= lid <= len(logs):
            self._end()
            return
        if self._data is None or self._data[0] != lid:
            try:
                self._data = (lid, logs[lid - 1].path.read_bytes())
            except OSError:
                self._end()
                return
        size = len(self._data[1])
        self._ofs = int(msg.ofs)
        self._remaining = min(max(size - self._ofs, 0), int(msg.count))
        self._listing = None
        self.link = link

    def _end(self) -> None:
        self.link = None
        self._listing = None
        self._data = None

    def update(self) -> None:
        """Send what is due (the listing, or the next LOG_DATA packets)."""
        link = self.link
        if link is None or self._armed():
            return
        mav = self._mav
        for _ in range(PACKETS_PER_UPDATE):
            if self._listing is not None:
                if not self._listing:
                    self._end()
                    return
                lid, info = self._listing.pop(0)
                size, mtime = 0, None
                if info is not None:           # as it is now (the request may be older)
                    try:
                        st = info.path.stat()
                        size, mtime = st.st_size, st.st_mtime
                    except OSError:
                        size, mtime = info.size, info.mtime_s
                utc = int(calendar.timegm(time.gmtime(mtime))) if mtime is not None else 0
                self._send(link, mav.log_entry_encode(lid, self._num, self._last, utc, size))
                if not self._listing:
                    self._end()
                    return
                continue
            if self._data is None:
                self._end()
                return
            lid, blob = self._data
            n = min(DATA_LEN, self._remaining)
            chunk = blob[self._ofs:self._ofs + n]
            n = len(chunk)
            self._send(link, mav.log_data_encode(lid, self._ofs, n,
                                                 list(chunk.ljust(DATA_LEN, b"\0"))))
            self.stats["log_data"] = self.stats.get("log_data", 0) + 1
            self._ofs += n
            self._remaining -= n
            if n < DATA_LEN or self._remaining <= 0:
                self.link = None          # the transfer ends (the log stays cached)
                return
