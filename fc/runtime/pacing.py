"""How long before a paced tick's deadline the loop stops sleeping and spins.

The real-time loop (``fc.runtime.loop``) sleeps until ``deadline - margin``, then spins
on the clock to the deadline: a sleep wakes late by the kernel's timer slack and
scheduling delay, and a tick must not start late for it. A fixed margin of 1 ms, as
the loop had, spent about 60 % of a core spinning at 500 Hz on a machine whose sleeps
wake 0.05-0.1 ms late. ``WakeMargin`` learns the margin from the sleeps themselves:
the largest oversleep seen in the current and the previous window of ``window``
sleeps, plus a guard, kept within [``min_s``, ``max_s``]. A late wake raises the margin
at once (the current window's maximum); it decays only after a whole window without
one. Pure policy (no clock): the loop tells it what it measured.

``tight_timer_slack`` asks Linux for a 1 µs timer slack for this thread (the default
is 50 µs), so a sleep wakes closer to its time and the margin can be smaller.
"""
from __future__ import annotations

MARGIN_MAX_S = 0.001      # never spin longer than this (the former fixed margin)
MARGIN_MIN_S = 0.0001
MARGIN_GUARD_S = 0.00005  # added to the largest oversleep seen
MARGIN_WINDOW = 250       # sleeps per window (0.5 s at 500 Hz)
PR_SET_TIMERSLACK = 29


class WakeMargin:
    """The spin margin before a deadline, from the oversleeps of the last sleeps (s)."""

    __slots__ = ("min_s", "max_s", "guard_s", "window", "margin_s", "_cur", "_prev", "_n")

    def __init__(self, min_s: float = MARGIN_MIN_S, max_s: float = MARGIN_MAX_S,
                 guard_s: float = MARGIN_GUARD_S, window: int = MARGIN_WINDOW) -> None:
        if not 0.0 <= min_s <= max_s or guard_s < 0.0 or window < 1:
            raise ValueError(f"WakeMargin needs 0 <= min_s <= max_s, guard_s >= 0 and "
                             f"window >= 1 (got {min_s}, {max_s}, {guard_s}, {window})")
        self.min_s, self.max_s, self.guard_s, self.window = min_s, max_s, guard_s, window
        self.margin_s = max_s          # until the first sleeps say otherwise
        self._cur = self._prev = max_s - guard_s
        self._n = 0

    def woke(self, oversleep_s: float) -> float:
        """Record that a sleep woke ``oversleep_s`` after the time it asked for (a
        non-finite or negative value counts as 0); return the margin for the next one."""
        if not oversleep_s > 0.0:       # NaN too
            oversleep_s = 0.0
        if oversleep_s > self._cur:
            self._cur = oversleep_s
        self._n += 1
        if self._n >= self.window:
            self._prev, self._cur, self._n = self._cur, 0.0, 0
        worst = self._cur if self._cur > self._prev else self._prev
        self.margin_s = min(self.max_s, max(self.min_s, worst + self.guard_s))
        return self.margin_s


def tight_timer_slack(slack_ns: int = 1000) -> bool:
    """Set this thread's timer slack (Linux ``PR_SET_TIMERSLACK``); False where that is
    not available (the margin then learns the larger oversleeps)."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
