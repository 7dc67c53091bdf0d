"""fc.runtime.pacing: the spin margin learnt from the sleeps' oversleeps, and a paced
loop that uses it (fewer spun microseconds, deadlines still met)."""
import math
import sys

import pytest

from fc.params import ParamStore
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.runtime.pacing import WakeMargin, restore_timer_slack, tight_timer_slack
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS


def test_margin_starts_at_its_maximum_and_learns_the_window_s_quantile():
    m = WakeMargin(min_s=1e-4, max_s=1e-3, guard_s=5e-5, window=10, rank=2)
    assert m.margin_s == 1e-3                      # nothing measured yet: the safe side
    for _ in range(9):
        assert m.woke(60e-6) == 1e-3               # the first window is not full yet
    assert m.woke(60e-6) == pytest.approx(110e-6)  # 60 µs + the 50 µs guard


def test_a_window_s_rare_late_wakes_above_its_rank_are_not_spun_for():
    m = WakeMargin(min_s=1e-4, max_s=1e-3, guard_s=5e-5, window=10, rank=2)
    for over in (60e-6,) * 8 + (900e-6, 300e-6):   # the largest is the rank-1 outlier
        m.woke(over)
    assert m.margin_s == pytest.approx(350e-6)     # the 2nd largest + the guard
    for _ in range(10):                            # a quiet window brings it back down
        m.woke(60e-6)
    assert m.margin_s == pytest.approx(110e-6)
    for over in (400e-6, 500e-6) + (60e-6,) * 8:   # a noisy window raises it at its end
        m.woke(over)
    assert m.margin_s == pytest.approx(450e-6)


def test_margin_stays_within_its_bounds_and_ignores_nonsense():
    m = WakeMargin(min_s=1e-4, max_s=1e-3, guard_s=5e-5, window=4, rank=1)
    for _ in range(4):
        m.woke(0.0)
    assert m.margin_s == 1e-4                       # never below min_s
    for _ in range(4):
        m.woke(0.05)                                # 50 ms stalls
    assert m.margin_s == 1e-3                       # never above max_s
    for bad in (math.nan, -1.0, -math.inf, 0.0):
        m.woke(bad)                                 # each counts as an on-time wake
    assert m.margin_s == 1e-4
    with pytest.raises(ValueError):
        WakeMargin(min_s=2e-3, max_s=1e-3)
    with pytest.raises(ValueError):
        WakeMargin(window=4, rank=5)
    with pytest.raises(ValueError):
        WakeMargin(rank=0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_TIMERSLACK is Linux's")
def test_timer_slack_is_set_and_put_back_on_linux():
    import ctypes
    import threading
    libc = ctypes.CDLL(None)
    got = []

    def in_a_thread():                               # the slack is the thread's own
        before = libc.prctl(30, 0, 0, 0, 0)          # PR_GET_TIMERSLACK
        prev = tight_timer_slack()
        tight = libc.prctl(30, 0, 0, 0, 0)
        restore_timer_slack(prev)
        got.append((prev == before, tight, libc.prctl(30, 0, 0, 0, 0) == before))
    t = threading.Thread(target=in_a_thread)
    t.start()
    t.join()
    assert got == [(True, 1000, True)]
    restore_timer_slack(None)                        # nothing to put back: no-op


def test_margin_for_a_short_period_is_at_most_half_of_it():
    assert WakeMargin.for_period(0.002).max_s == 1e-3        # speedup 1 at 500 Hz
    m = WakeMargin.for_period(0.001)                          # speedup 2
    assert (m.min_s, m.max_s, m.margin_s) == (1e-4, 5e-4, 5e-4)
    m = WakeMargin.for_period(0.0001)                         # speedup 20
    assert m.min_s == m.max_s == 5e-5


class FakeTime:
    """A clock for the loop: every perf_counter() call costs 1 µs, every sleep wakes
    ``oversleep_s`` late; ``spun`` counts the clock reads (a spin reads it in a loop)."""

    def __init__(self, oversleep_s: float, every: int = 0, long_s: float = 0.0) -> None:
        self.t, self.oversleep_s, self.reads = 100.0, oversleep_s, 0
        self.every, self.long_s, self.sleeps = every, long_s, 0   # every n-th sleep long_s

    def perf_counter(self) -> float:
        self.t += 1e-6
        self.reads += 1
        return self.t

    def sleep(self, d: float) -> None:
        assert d >= 0.0
        self.sleeps += 1
        long = self.every and self.sleeps % self.every == 0
        self.t += d + (self.long_s if long else self.oversleep_s)


def _paced_flight(monkeypatch, margin: WakeMargin | None, oversleep_s: float, speedup=1,
                  **fake_kw):
    import fc.runtime.loop as loop_mod
    fake = FakeTime(oversleep_s, **fake_kw)
    monkeypatch.setattr(loop_mod, "time", fake)
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, 500)
    loop = FlightLoop(fc, InProcessPlantPort(Plant("rigid_body")), [], speedup=speedup)
    if margin is not None:
        loop.margin = margin
    timing = loop.run(1.0)
    return timing, loop, fake.reads


def test_paced_loop_spins_only_the_learnt_margin_and_keeps_its_deadlines(monkeypatch):
    """Sleeps that wake 80 µs late: the loop's margin settles at 80 µs + the guard (+1 µs
    of the clock read), every tick starts on its deadline, and the loop reads the clock
    (spins) a fraction of what a fixed 1 ms margin makes it read."""
    timing, loop, reads = _paced_flight(monkeypatch, WakeMargin(window=25, rank=2), 80e-6)
    assert timing.ticks == 500
    assert loop.margin.margin_s == pytest.approx(131e-6, abs=1e-6)
    assert loop.meter.max_late_s < 5e-6               # a 1 µs clock read past the deadline
    _, _, reads_fixed = _paced_flight(monkeypatch, WakeMargin(min_s=1e-3), 80e-6)
    assert reads < 0.2 * reads_fixed                  # ~50 µs of spin a tick against ~920


def test_sleeps_later_than_the_margin_max_make_late_ticks_and_keep_the_max(monkeypatch):
    timing, loop, _ = _paced_flight(monkeypatch, WakeMargin(window=25, rank=2), 1.5e-3)
    assert loop.margin.margin_s == 1e-3
    assert loop.meter.max_late_s == pytest.approx(0.5e-3, abs=5e-6)
    assert timing.ticks == 500


def test_a_rare_long_sleep_makes_its_tick_late_and_the_margin_stays_small(monkeypatch):
    """One sleep in 100 wakes 600 µs late (1 %, fewer than the window's rank of 5 in
    250): the margin stays at 131 µs, those ticks start ~470 µs late (no later deadline
    moves: the loop does not drift), the others on time."""
    timing, loop, _ = _paced_flight(monkeypatch, WakeMargin(), 80e-6, every=100,
                                    long_s=600e-6)
    assert timing.ticks == 500
    assert loop.margin.margin_s == pytest.approx(131e-6, abs=1e-6)
    assert loop.meter.max_late_s == pytest.approx(470e-6, abs=10e-6)
    late = [x for x in loop.meter._late if x > 5e-6]
    assert len(late) == 3         # the long sleeps after the first window: the 300th, 400th, 500th
    assert timing.period_mean_s == pytest.approx(0.002, rel=1e-3)


def test_a_loop_at_speedup_2_still_sleeps_and_learns(monkeypatch):
    """A 1 ms period: a 1 ms margin would never sleep (nothing to learn from, the whole
    period spun); the loop's own margin is at most half a period, so it sleeps and
    settles on the oversleeps (80 µs + the guard + the clock read)."""
    import fc.runtime.loop as loop_mod
    timing, loop, _ = _paced_flight(monkeypatch, None, 80e-6, speedup=2)
    assert timing.ticks == 500
    assert loop_mod.time.sleeps > 400                    # ~every tick slept
    assert loop.margin.margin_s == pytest.approx(131e-6, abs=1e-6)
    assert loop.meter.max_late_s < 5e-6
