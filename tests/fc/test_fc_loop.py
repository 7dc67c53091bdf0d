"""fc.loop.FlightLoop: status snapshots only for the links that read them; timing at speedup 0."""
from fc.commands import Arm, FlightMode, SetMode, Takeoff
from fc.flight_controller import FlightController
from fc.loop import STATUS_EVERY, FlightLoop
from fc.params import ParamStore
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, TimedCommand
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME

TAKEOFF = [(0.1, SetMode(FlightMode.GUIDED)), (0.2, Arm()), (0.3, Takeoff(3.0))]


class Link:
    """A ground link that records what status it was handed."""

    def __init__(self, uses_status=True, lazy=False):
        if not uses_status:
            self.uses_status = False
        self.source = None
        if lazy:
            self.set_status_source = lambda fn: setattr(self, "source", fn)
        self.seen = []
        self.pulled = []

    def poll(self, now_s, status):
        self.seen.append(status)
        if self.source is not None and round(now_s * 500) % 100 == 0:   # every 0.2 s
            self.pulled.append((now_s, self.source()))
        return 0

    def send_telemetry(self, now_s, status):
        pass

    def send_statustext(self, st):
        pass


def _fly(links, seconds=2.0):
    fc = FlightController(ParamStore(), THESIS_AIRFRAME)
    calls = []
    status = fc.status
    fc.status = lambda *a: calls.append(1) or status(*a)
    scen = ScenarioLink([TimedCommand(t, c) for t, c in TAKEOFF], fc.commander.handle)
    scen.uses_status = False
    loop = FlightLoop(fc, InProcessPlantPort(Plant("rigid_body")), [scen, *links], speedup=0)
    timing = loop.run(seconds)
    return fc, calls, timing, loop


def test_no_snapshot_is_built_for_links_that_do_not_read_it():
    quiet = Link(uses_status=False)
    fc, calls, timing, loop = _fly([quiet])
    assert calls == [] and set(quiet.seen) == {None}
    assert fc.commander.armed and timing.ticks == 1000
    assert timing.lateness_max_s == 0.0 and loop.meter._late == []   # unpaced: no lateness kept


def test_eager_link_gets_a_snapshot_every_status_every_ticks():
    eager = Link()
    _, calls, _, _ = _fly([eager])
    assert len(calls) == 1 + 1000 // STATUS_EVERY           # the first tick, then every 5th
    assert None not in eager.seen and len(set(map(id, eager.seen))) == len(calls)


def test_lazy_link_gets_this_tick_s_snapshot_on_demand_only():
    lazy = Link(lazy=True)
    _, calls, _, _ = _fly([lazy])
    assert set(lazy.seen) == {None}
    assert len(calls) == len(lazy.pulled) == 10
    for t, st in lazy.pulled:
        assert abs(st.time_s - t) < 1e-9            # the snapshot of the tick that asked


def test_timing_snapshot_is_that_of_the_whole_window_sorted(monkeypatch):
    import random

    import fc.loop as loop_mod
    from fc.loop import TimingMeter
    monkeypatch.setattr(loop_mod, "LATENESS_WINDOW", 1000)
    rng = random.Random(5)
    m = TimingMeter(0.002)
    for k in range(3700):                     # the window drops its older half three times
        m.record(k * 0.002, rng.expovariate(1e4) if k % 7 else rng.uniform(0.0, 0.004))
        if k % 97 == 0 or k in (999, 1000, 1001, 2499, 2500, 3699):
            snap = m.snapshot()
            late = sorted(m._late)
            n = len(late)
            assert (snap.lateness_median_s, snap.lateness_p99_s) == \
                (late[n // 2], late[min(n - 1, int(0.99 * n))]), k
    assert len(m._late) <= 1000 and m.ticks == 3700
