"""Telemetry that fits the link: a byte budget per wall second for slow (serial radio) links.

A 57600-baud radio carries about 5760 bytes/s. At ``--speedup`` N the streams,
scheduled in simulation time, ask for N times their real-time byte rate, which
would flood such a link and delay the replies a ground station waits for. Each
rate-limited link gets a token bucket (80 % of the raw capacity, half a second of
burst): periodic telemetry is skipped while the bucket is empty (HEARTBEAT
never), and every byte sent — acks, parameters, mission items included — is
charged to it. UDP and TCP links have no budget.
"""
from __future__ import annotations

import time
from typing import Callable

UTILISATION = 0.8
BURST_S = 0.5


class LinkBudget:
    """Token bucket of bytes, refilled at bytes_per_s on the wall clock."""

    def __init__(self, bytes_per_s: float, burst_s: float = BURST_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.bytes_per_s = bytes_per_s
        self.capacity = bytes_per_s * burst_s
        self.tokens = self.capacity
        self._clock = clock
        self._last = clock()
        self.throttled = 0
        self.sent_bytes = 0

    def _refill(self) -> None:
        now = self._clock()
        self.tokens = min(self.capacity, self.tokens + (now - self._last) * self.bytes_per_s)
        self._last = now

    def allow(self) -> bool:
        """True if periodic telemetry may be sent now."""
        self._refill()
        if self.tokens > 0.0:
            return True
        self.throttled += 1
        return False

    def spend(self, n_bytes: int) -> None:
        self.tokens -= n_bytes
        self.sent_bytes += n_bytes


def budget_for(baud: int | None) -> LinkBudget | None:
    """A budget for a serial link at ``baud`` (10 bits per byte on the wire), None otherwise."""
    if not baud:
        return None
    return LinkBudget(UTILISATION * baud / 10.0)
