"""The bridge's links: one connection each, what is read from it and what is sent on it.

``LinkIO`` is the part of ``bridge.MavlinkBridge`` that touches the connections (a mixin:
it works on the bridge's ``_links``, ``stats``, ``tlog`` and ``verifier`` and hands what it
decodes to ``_dispatch``). Reads are capped per link and poll (MAX_MESSAGES_PER_POLL
messages, MAX_READS_PER_POLL reads, about POLL_WALL_BUDGET_S of wall time) so a flood cannot
stall the loop; the bytes are split by ``dialect.FrameScanner`` (one datagram at a time on
UDP), and decoded messages beyond MAX_PENDING are dropped (counted).
"""
from __future__ import annotations

import collections
import logging
import time
from dataclasses import dataclass, field

from fc.status import FlightStatus
from mavlink_bridge.dialect import FrameScanner
from mavlink_bridge.link_budget import LinkBudget
from mavlink_bridge.streams import StreamScheduler

log = logging.getLogger(__name__)

MAX_MESSAGES_PER_POLL = 20        # per link and poll, so a flood cannot stall the loop
MAX_READS_PER_POLL = 20           # datagrams / stream reads per link and poll (garbage floods)
POLL_WALL_BUDGET_S = 0.0005       # wall time per link and poll spent on input, about
MAX_PENDING = 4 * MAX_MESSAGES_PER_POLL   # decoded, not yet handled; more are dropped (counted)
STREAM_READ_BYTES = 4096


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


class LinkIO:
    """Reading from and sending on the links of a ``MavlinkBridge``."""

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
