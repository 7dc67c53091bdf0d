"""How long before a paced tick's deadline the loop stops sleeping and spins.

The real-time loop (``fc.runtime.loop``) sleeps until ``deadline - margin``, then spins
on the clock to the deadline: a sleep wakes late by the kernel's timer slack and
scheduling delay, and a tick should not start late for it. A fixed margin of 1 ms, as
the loop had, spent about half of a core spinning at 500 Hz on a machine whose sleeps
wake 0.05-0.1 ms late. ``WakeMargin`` learns the margin from the sleeps themselves:
the ``rank``-th largest oversleep of the last window of ``window`` sleeps (by default
the 5th of 250: the 98th percentile, 0.5 s at 500 Hz) plus a guard, kept within
[``min_s``, ``max_s``]; until a first window is full it is ``max_s``. The few sleeps of a
window that wake later than that start their tick late by the difference (a fraction
of a millisecond: the plant and the laws step in simulation time, so a flight does not
change, only its wall-clock alignment); the spin of every other tick is saved. Pure
policy (no clock): the loop tells it what it measured.

``tight_timer_slack`` asks Linux for a 1 µs timer slack for this thread (the default
is 50 µs), so a sleep wakes closer to its time and the margin can be smaller;
``restore_timer_slack`` puts the previous one back when the loop ends (threads started
meanwhile inherit the tight one). Elsewhere both do nothing.
"""
from __future__ import annotations

from vehicle.procs import linux_prctl

MARGIN_MAX_S = 0.001      # never spin longer than this (the former fixed margin)
MARGIN_MIN_S = 0.0001
MARGIN_GUARD_S = 0.00005  # added to the window's oversleep quantile
MARGIN_WINDOW = 250       # sleeps per window (0.5 s at 500 Hz)
MARGIN_RANK = 5           # the 5th largest oversleep of a window: its 98th percentile
PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30


class WakeMargin:
    """The spin margin before a deadline, from the oversleeps of the last sleeps (s)."""

    __slots__ = ("min_s", "max_s", "guard_s", "window", "rank", "margin_s", "_seen")

    def __init__(self, min_s: float = MARGIN_MIN_S, max_s: float = MARGIN_MAX_S,
                 guard_s: float = MARGIN_GUARD_S, window: int = MARGIN_WINDOW,
                 rank: int = MARGIN_RANK) -> None:
        if not 0.0 <= min_s <= max_s or guard_s < 0.0 or not 1 <= rank <= window:
            raise ValueError(f"WakeMargin needs 0 <= min_s <= max_s, guard_s >= 0 and "
                             f"1 <= rank <= window (got {min_s}, {max_s}, {guard_s}, "
                             f"{rank}, {window})")
        self.min_s, self.max_s, self.guard_s = min_s, max_s, guard_s
        self.window, self.rank = window, rank
        self.margin_s = max_s          # until a first window says otherwise
        self._seen: list[float] = []

    @classmethod
    def for_period(cls, period_s: float) -> "WakeMargin":
        """The margin of a loop of ``period_s`` between ticks: at most half a period (a
        margin as long as the period would leave no sleep to learn from)."""
        hi = min(MARGIN_MAX_S, 0.5 * period_s)
        return cls(min_s=min(MARGIN_MIN_S, hi), max_s=hi)

    def woke(self, oversleep_s: float) -> float:
        """Record that a sleep woke ``oversleep_s`` after the time it asked for (a
        non-finite or negative value counts as 0); return the margin for the next one."""
        if not oversleep_s > 0.0:       # NaN too
            oversleep_s = 0.0
        seen = self._seen
        seen.append(oversleep_s)
        if len(seen) >= self.window:
            seen.sort()
            q = seen[-self.rank]
            self.margin_s = min(self.max_s, max(self.min_s, q + self.guard_s))
            seen.clear()
        return self.margin_s


def tight_timer_slack(slack_ns: int = 1000) -> int | None:
    """Set this thread's timer slack (Linux ``PR_SET_TIMERSLACK``) and return the previous
    one (ns); None where that is not available (the margin then learns the larger
    oversleeps)."""
    prctl = linux_prctl()
    if prctl is None:
        return None
    before = prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
    if before < 0 or prctl(PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0) != 0:
        return None
    return before


def restore_timer_slack(slack_ns: int | None) -> None:
    """Put back the slack ``tight_timer_slack`` returned (nothing for None)."""
    if slack_ns is not None:
        prctl = linux_prctl()
        if prctl is not None:
            prctl(PR_SET_TIMERSLACK, int(slack_ns), 0, 0, 0)
