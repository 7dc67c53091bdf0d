"""fc.runtime.pacing: the spin margin learnt from the sleeps' oversleeps, and a paced
loop that uses it (fewer spun microseconds, deadlines still met)."""
import math

import pytest

from fc.params import ParamStore
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.runtime.pacing import WakeMargin, tight_timer_slack
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS


def test_margin_starts_at_its_maximum_and_learns_the_largest_oversleep():
    m = WakeMargin(min_s=1e-4, max_s=1e-3, guard_s=5e-5, window=10)
    assert m.margin_s == 1e-3                      # nothing measured yet: the safe side
    for _ in range(20):                            # two whole windows of 60 µs wakes
        m.woke(60e-6)
    assert m.margin_s == pytest.approx(110e-6)     # 60 µs + the 50 µs guard


def test_a_late_wake_raises_the_margin_at_once_and_it_decays_after_two_windows():
    m = WakeMargin(min_s=1e-4, max_s=1e-3, guard_s=5e-5, window=10)
    for _ in range(20):
        m.woke(60e-6)
    assert m.woke(400e-6) == pytest.approx(450e-6)  # the very next sleep is guarded
    for _ in range(9):                              # the rest of this window ...
        assert m.woke(60e-6) == pytest.approx(450e-6)
    for _ in range(9):                              # ... and the whole next one remember it
        assert m.woke(60e-6) == pytest.approx(450e-6)
    m.woke(60e-6)                                   # the late wake's window is forgotten
    assert m.margin_s == pytest.approx(110e-6)


def test_margin_stays_within_its_bounds_and_ignores_nonsense():
    m = WakeMargin(min_s=1e-4, max_s=1e-3, guard_s=5e-5, window=4)
    for _ in range(8):
        m.woke(0.0)
    assert m.margin_s == 1e-4                       # never below min_s
    assert m.woke(0.05) == 1e-3                     # never above max_s (a 50 ms stall)
    for bad in (math.nan, -1.0, -math.inf):
        m.woke(bad)                                 # counts as an on-time wake
    assert m.margin_s == 1e-3                       # the stall is still in the window
    with pytest.raises(ValueError):
        WakeMargin(min_s=2e-3, max_s=1e-3)
    with pytest.raises(ValueError):
        WakeMargin(window=0)


def test_timer_slack_is_set_on_linux():
    import ctypes
    import threading
    libc = ctypes.CDLL(None)
    got = []

    def in_a_thread():                               # the slack is the thread's own
        got.append((tight_timer_slack(), libc.prctl(30, 0, 0, 0, 0)))   # PR_GET_TIMERSLACK
    t = threading.Thread(target=in_a_thread)
    t.start()
    t.join()
    assert got == [(True, 1000)]


class FakeTime:
    """A clock for the loop: every perf_counter() call costs 1 µs, every sleep wakes
    ``oversleep_s`` late; ``spun`` counts the clock reads (a spin reads it in a loop)."""

    def __init__(self, oversleep_s: float) -> None:
        self.t, self.oversleep_s, self.reads = 100.0, oversleep_s, 0

    def perf_counter(self) -> float:
        self.t += 1e-6
        self.reads += 1
        return self.t

    def sleep(self, d: float) -> None:
        assert d >= 0.0
        self.t += d + self.oversleep_s


def _paced_flight(monkeypatch, margin: WakeMargin, oversleep_s: float):
    import fc.runtime.loop as loop_mod
    fake = FakeTime(oversleep_s)
    monkeypatch.setattr(loop_mod, "time", fake)
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, 500)
    loop = FlightLoop(fc, InProcessPlantPort(Plant("rigid_body")), [], speedup=1)
    loop.margin = margin
    timing = loop.run(1.0)
    return timing, loop, fake.reads


def test_paced_loop_spins_only_the_learnt_margin_and_keeps_its_deadlines(monkeypatch):
    """Sleeps that wake 80 µs late: the loop's margin settles at 80 µs + the guard (+1 µs
    of the clock read), every tick starts on its deadline, and the loop reads the clock
    (spins) a fraction of what a fixed 1 ms margin makes it read."""
    timing, loop, reads = _paced_flight(monkeypatch, WakeMargin(window=25), 80e-6)
    assert timing.ticks == 500
    assert loop.margin.margin_s == pytest.approx(131e-6, abs=1e-6)
    assert loop.meter.max_late_s < 5e-6               # a 1 µs clock read past the deadline
    _, _, reads_fixed = _paced_flight(monkeypatch, WakeMargin(min_s=1e-3, max_s=1e-3), 80e-6)
    assert reads < 0.2 * reads_fixed                  # ~50 µs of spin a tick against ~920


def test_sleeps_later_than_the_margin_max_make_late_ticks_and_keep_the_max(monkeypatch):
    timing, loop, _ = _paced_flight(monkeypatch, WakeMargin(window=25), 1.5e-3)
    assert loop.margin.margin_s == 1e-3
    assert loop.meter.max_late_s == pytest.approx(0.5e-3, abs=5e-6)
    assert timing.ticks == 500
