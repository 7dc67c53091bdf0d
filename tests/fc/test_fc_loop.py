"""fc.runtime.loop.FlightLoop: status snapshots only for the links that read them; timing at speedup 0."""
from fc.commands import Arm, FlightMode, SetMode, Takeoff
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import STATUS_EVERY, FlightLoop
from fc.runtime.plant_port import PlantLostError
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, TimedCommand
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from truth import truth_params  # noqa: E402 - the logic flies on the truth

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
    fc = FlightController(truth_params(), THESIS_AIRFRAME)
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

    import fc.runtime.loop as loop_mod
    from fc.runtime.loop import TimingMeter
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


class RecordingPort:
    """InProcessPlantPort that logs each plant call; with ``split`` it also has the split
    exchange (send_servo / receive_state); ``lose_at``: the frame whose answer never comes
    (PlantLostError from then on)."""

    def __init__(self, events, split, lose_at=None):
        self.inner = InProcessPlantPort(Plant("rigid_body"))
        self.events = events
        self.lose_at = lose_at
        self.lost = False
        self.states = []
        self._pending = None
        if split:
            self.send_servo = self._send_servo
            self.receive_state = self._receive_state

    def hello(self):
        return self.inner.hello()

    def exchange(self, frame, dt, omega):
        self.events.append(("exchange", frame, omega))
        return self._step(frame, dt, omega, True)

    def _send_servo(self, frame, dt, omega):
        assert self._pending is None
        self.events.append(("send", frame, omega))
        self._pending = (frame, dt, omega)

    def _receive_state(self, want_state=True):
        frame, dt, omega = self._pending
        self._pending = None
        self.events.append(("receive", frame))
        return self._step(frame, dt, omega, want_state)

    def _step(self, frame, dt, omega, want_state):
        if self.lost or frame == self.lose_at:
            self.lost = True
            raise PlantLostError(f"no answer to SERVO {frame}")
        state, sample = self.inner.exchange(frame, dt, omega)
        self.states.append(state)
        return (state if want_state else None), sample

    def bye(self):
        pass

    def close(self):
        pass


class EventLink(Link):
    """Records polls and texts; with ``stop`` set, calls it 20 polls after "Plant link lost"
    (so a test ends on what the loop did, not on the wall clock)."""

    def __init__(self, events):
        super().__init__(uses_status=False)
        self.events = events
        self.stop = None
        self._polls_after_loss = None

    def poll(self, now_s, status):
        self.events.append(("poll", round(now_s * 500)))
        if self._polls_after_loss is not None:
            self._polls_after_loss += 1
            if self._polls_after_loss == 20 and self.stop is not None:
                self.stop()
        return 0

    def send_statustext(self, st):
        self.events.append(("text", st.text))
        if st.text == "Plant link lost" and self._polls_after_loss is None:
            self._polls_after_loss = 0


def _fly_port(split, lose_at=None, seconds=2.0, on_tick=None):
    events = []
    fc = FlightController(truth_params(), THESIS_AIRFRAME)
    scen = ScenarioLink([TimedCommand(t, c) for t, c in TAKEOFF], fc.commander.handle)
    scen.uses_status = False
    port = RecordingPort(events, split, lose_at)
    link = EventLink(events)
    loop = FlightLoop(fc, port, [scen, link], speedup=0, on_tick=on_tick)
    if lose_at is None:
        timing = loop.run(seconds)
    else:  # after the loss the loop serves the links on the wall clock until stopped
        import threading
        link.stop = loop.stop
        guard = threading.Timer(60.0, loop.stop)   # a hang guard only
        guard.start()
        timing = loop.run(None)
        guard.cancel()
    return fc, loop, port, events, timing


def _fc_order(events):
    """What the FC sees, in order: each frame's commands, link polls, texts (a split
    exchange's send and receive count as one exchange, at the receive)."""
    sent = {e[1]: e[2] for e in events if e[0] == "send"}
    return [("exchange", e[1], sent[e[1]]) if e[0] == "receive" else e
            for e in events if e[0] != "send"]


def test_split_exchange_flies_the_same_flight_in_the_same_order():
    logs = {}
    for split in (False, True):
        log = []
        fc, loop, port, events, timing = _fly_port(
            split, on_tick=lambda t, st, cmd, log=log: log.append((t, st, cmd)))
        logs[split] = (log, events, fc.last_cmd, timing.ticks, port.inner.plant.state)
    (log0, ev0, cmd0, n0, st0), (log1, ev1, cmd1, n1, st1) = logs[False], logs[True]
    assert log0 == log1 and cmd0 == cmd1 and n0 == n1 == 1000 and st0 == st1
    assert all(st is not None for _, st, _ in log1)     # on_tick set: the state is decoded
    assert _fc_order(ev0) == _fc_order(ev1)
    # the overlap: SERVO k+1 goes out before the links of tick k are served
    i = next(i for i, e in enumerate(ev1) if e[0] == "send")
    assert ev1[i + 1][0] == "poll" and ev1[i + 2] == ("receive", ev1[i][1])
    assert not any(e[0] == "exchange" for e in ev1[1:])
    assert ev1[-1][0] == "poll"
    assert max(e[1] for e in ev1 if e[0] == "send") == 1000   # none beyond the last tick


def test_split_exchange_without_on_tick_skips_the_state():
    _, _, port, events, timing = _fly_port(True, seconds=0.1)
    assert timing.ticks == 50 and sum(e[0] == "receive" for e in events) == 49


def test_split_plant_lost_between_send_and_receive_as_with_exchange():
    """The answer to a SERVO sent before the links were served never comes: the same
    'Plant link lost' text, failsafe and order of events as when exchange raises."""
    out = {}
    for split in (False, True):
        fc, loop, port, events, _ = _fly_port(split, lose_at=600)
        texts = [e[1] for e in events if e[0] == "text"]
        assert "Plant link lost" in texts
        assert not loop.plant_ok and not fc.commander.plant_link_ok
        order = _fc_order(events)
        lost = order.index(("text", "Plant link lost"))
        assert order[lost - 1][:2] == ("exchange", 600)
        assert sum(e[0] == "exchange" for e in order) == 600   # none after the loss
        out[split] = (texts, fc.commander.mode, fc.commander.armed, fc.last_cmd,
                      order[:lost + 2])
    assert out[False] == out[True]
    assert out[True][1] == FlightMode.LAND
