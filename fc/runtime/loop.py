"""The fixed-rate loop: the only flight-controller code that owns a (wall) clock.

Each tick k (simulation time t = k·dt):

    1. wait for the absolute deadline t0 + k·dt/speedup (speedup > 0); no drift:
       a late tick does not move later deadlines, and its lateness is counted;
    2. lockstep exchange with the plant: send the rotor commands of tick k-1,
       receive the state after the plant advanced exactly dt (at speedup 0 over a
       port with the split exchange, the send happens at the end of step 3 of tick
       k-1: see below);
    3. FlightController.tick(sample) -> rotor commands for tick k;
    4. ground links: poll their input (commands are applied at this tick
       boundary, so a flight depends only on simulation time), send telemetry that
       is due in simulation time, and forward status texts.

Status snapshots (``FlightController.status``): a link that has
``set_status_source`` (the MAVLink bridge) is handed ``current_status`` and gets
``status=None`` in ``poll``/``send_telemetry``; it asks for this tick's snapshot
only when it has a message to handle or telemetry due, so a tick where nothing
is due builds none. A link whose ``uses_status`` is False gets None and no
snapshot is built for it. Other links get a snapshot rebuilt every STATUS_EVERY
ticks, as before. At ``--speedup 0`` the loop keeps no per-tick lateness (it is zero by
definition), only the tick count and the period.

Split exchange (speedup 0, a port with ``send_servo``/``receive_state``, e.g.
``ShmPlantPort``): step 2 is cut in two. During step 3 of tick k, as soon as
``FlightController.tick`` knows the rotor speeds (its ``publish`` callback, before it
builds the MotorCommand), the loop sends the SERVO of tick k+1; the rest of the tick
and the ground links of tick k (step 4) are done while the plant steps, and the STATE
is awaited at step 2 of tick k+1. A sample the tick refuses (non-finite) gets the held
command's SERVO after the tick, as before. The FC
sees the same events in the same order (commands from the links of tick k are
applied by the tick of k+1, as before), so the flight is bit-identical; only the
plant works while the links are served. No SERVO is sent after the last tick (the
duration is reached); if stop() comes while the links are served, the reply to the
SERVO already sent is collected and dropped (the plant is one frame ahead of the FC
then). The true VehicleState is decoded only if there is an ``on_tick`` consumer.

Sleep-then-spin pacing: sleep until a margin before the deadline, then spin; the
margin is learnt from how late the sleeps wake (``fc.runtime.pacing.WakeMargin``: a
high quantile of the last 250 oversleeps, 0.1-1 ms), with the thread's timer slack at
1 µs.

If the plant stops answering (``PlantLostError`` after the port's timeout), the
loop reports the loss, fails safe (``Commander.plant_lost``) and keeps serving the
ground links on the wall clock until it is stopped; it does not reattach.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from fc.runtime.flight_controller import FlightController
from fc.runtime.pacing import WakeMargin, restore_timer_slack, tight_timer_slack
from fc.runtime.plant_port import PlantLostError, PlantPort
from fc.status import FlightStatus, LoopTiming, StatusText
from vehicle.world import PUSHES, WORLD_PARAMS

STATUS_EVERY = 5        # ticks between two telemetry snapshots (100 Hz at 500 Hz)
TIMING_EVERY = 250      # ticks between two timing statistics (2 Hz at 500 Hz)
LATENESS_WINDOW = 100_000  # ticks kept for the median and p99


class GroundLink(Protocol):
    """What the loop serves each tick. Optional: ``set_status_source(fn)`` (then status is
    None and the link calls fn() for the snapshot when it needs one), ``uses_status =
    False`` (status is None: the link never reads it), ``send_mission_item_reached(seq)``,
    ``last_gcs_heartbeat_s`` (GCS failsafe)."""

    def poll(self, now_s: float, status: FlightStatus | None) -> int: ...
    def send_telemetry(self, now_s: float, status: FlightStatus | None) -> None: ...
    def send_statustext(self, st: StatusText) -> None: ...


@dataclass
class TimingMeter:
    """Lateness of tick starts against their deadlines (wall clock, s).

    ``snapshot`` sorts: instead of sorting the whole window (up to LATENESS_WINDOW
    values, about 10 ms, a stall of several real-time ticks), it keeps a sorted copy
    and merges in the values recorded since the last snapshot (Timsort merges the two
    runs in linear time); the copy is rebuilt when the window drops its older half.
    The statistics are those of ``sorted(self._late)``.
    """

    period_s: float
    ticks: int = 0
    missed: int = 0
    max_late_s: float = 0.0
    _first_start: float | None = None
    _last_start: float = 0.0

    def __post_init__(self) -> None:
        self._late: list[float] = []
        self._sorted: list[float] = []    # sorted(self._late[:self._n_sorted])
        self._n_sorted = 0

    def record_unpaced(self, start_s: float) -> None:
        """A tick of an unpaced loop (speedup 0): no deadline, so no lateness is kept."""
        if self._first_start is None:
            self._first_start = start_s
        self._last_start = start_s
        self.ticks += 1

    def record(self, start_s: float, lateness_s: float) -> None:
        if self._first_start is None:
            self._first_start = start_s
        self._last_start = start_s
        self.ticks += 1
        if lateness_s > self.period_s:
            self.missed += 1
        if lateness_s > self.max_late_s:
            self.max_late_s = lateness_s
        late = self._late
        if len(late) >= LATENESS_WINDOW:
            del late[: LATENESS_WINDOW // 2]
            self._sorted, self._n_sorted = [], 0   # rebuilt at the next snapshot
        late.append(lateness_s)

    def snapshot(self, retransmits: int = 0) -> LoopTiming:
        new = self._late[self._n_sorted:]
        if new:
            new.sort()
            self._sorted += new
            self._sorted.sort()                    # two sorted runs: a linear merge
            self._n_sorted = len(self._late)
        late = self._sorted
        n = len(late)
        mean = ((self._last_start - self._first_start) / (self.ticks - 1)
                if self.ticks > 1 and self._first_start is not None else 0.0)
        return LoopTiming(self.ticks, self.missed, mean,
                          late[n // 2] if n else 0.0,
                          late[min(n - 1, int(0.99 * n))] if n else 0.0,
                          self.max_late_s, retransmits)


class FlightLoop:
    """Pace FlightController ticks against the plant and serve the ground links."""

    def __init__(self, fc: FlightController, port: PlantPort, links: list[GroundLink],
                 speedup: float = 1.0, on_tick: Callable[[float, object, object], None] | None = None
                 ) -> None:
        if not math.isfinite(speedup) or speedup < 0:
            raise ValueError("speedup must be >= 0 (0 = as fast as lockstep allows)")
        self.fc = fc
        self.port = port
        self.links = links
        self.speedup = speedup
        self.on_tick = on_tick
        period_s = fc.dt_s / speedup if speedup > 0 else fc.dt_s
        self.meter = TimingMeter(period_s)
        # the loop learns the margin only from its sleeps: at most half a period, so that
        # it still sleeps (and learns) when the period is 1 ms or less (speedup >= 2)
        self.margin = WakeMargin.for_period(period_s)
        self.plant_ok = True
        self.stop_requested = False
        self._tick_count = 0
        self._status = None
        self._timing: LoopTiming | None = None
        self._timing_tick = 0
        self._fresh: FlightStatus | None = None
        self._fresh_tick = -1
        self._gcs_wall: float | None = None
        self._wired: list | None = None
        self._next_frame = [0]   # the frame the split exchange's publish sends next
        self._world_version = -1         # ParamStore.version the world was last looked at
        self._world_sent: tuple | None = None   # the SIM_* values the plant has
        self._push_ends: dict[str, float] = {}  # SIM_SHOVE/TWIST_TIME -> sim time it ends

    def _wire(self) -> None:
        """Sort the links once: which take the snapshot lazily, which hear GCS heartbeats,
        which report reached mission items."""
        wired = []
        for link in self.links:
            source = getattr(link, "set_status_source", None)
            if source is not None:
                source(self.current_status)
            wired.append((link, source is not None or getattr(link, "uses_status", True) is False))
        self._wired = wired
        self._eager = any(not lazy for _, lazy in wired)
        self._hb_links = [link for link in self.links if hasattr(link, "last_gcs_heartbeat_s")]
        self._hb_seen = [None] * len(self._hb_links)   # the heartbeat time each link reported last
        self._reached = [fn for fn in (getattr(link, "send_mission_item_reached", None)
                                       for link in self.links) if fn is not None]

    def current_status(self) -> FlightStatus:
        """This tick's snapshot, built at most once per tick; the loop-timing statistics
        (a sort) in it are refreshed at most every TIMING_EVERY ticks."""
        if self._fresh_tick != self._tick_count or self._fresh is None:
            if self._timing is None or self._tick_count - self._timing_tick >= TIMING_EVERY:
                self._timing = self.meter.snapshot(getattr(self.port, "retransmissions", 0))
                self._timing_tick = self._tick_count
            self._fresh = self.fc.status(self._timing, self.plant_ok)
            self._fresh_tick = self._tick_count
        return self._fresh

    def _emit(self) -> None:
        c = self.fc.commander
        if c.events:
            for st in c.drain_events():
                for link in self.links:
                    link.send_statustext(st)
        if c.reached:
            for seq in c.drain_reached():
                for reached in self._reached:
                    reached(seq)

    def _gcs_heartbeat_age(self) -> float | None:
        """Wall seconds since any link last heard a GCS heartbeat (None: never)."""
        links = self._hb_links
        if not links:
            return None
        now = time.perf_counter()
        seen_before = self._hb_seen
        for i, link in enumerate(links):
            seen = link.last_gcs_heartbeat_s
            if seen is not None and seen != seen_before[i]:
                seen_before[i] = seen
                self._gcs_wall = now
        return None if self._gcs_wall is None else now - self._gcs_wall

    def _serve_links(self, now_s: float) -> None:
        """Poll every link each tick, forward the commander's texts, send due telemetry.

        Links without a status source get a snapshot rebuilt every STATUS_EVERY ticks
        (telemetry sampled at most at rate/STATUS_EVERY, 100 Hz at 500 Hz); the others
        build this tick's snapshot only when they need one (``current_status``).
        """
        self._tick_count += 1
        status = None
        if self._eager:
            if self._status is None or self._tick_count % STATUS_EVERY == 0 or not self.plant_ok:
                self._status = self.current_status()
            status = self._status
        wired = self._wired
        for link, lazy in wired:
            link.poll(now_s, None if lazy else status)
        self._emit()
        for link, lazy in wired:
            link.send_telemetry(now_s, None if lazy else status)

    def run(self, duration_s: float | None = None) -> LoopTiming:
        """Fly until duration_s of simulation time has passed or stop() is called."""
        dt = self.fc.dt_s
        self._wire()
        port = self.port
        frame, _state, sample = port.hello()
        self._push_world(sample.time_s)   # the SIM_* parameters as the store has them at start
        sim_t = sample.time_s
        t_end = None if duration_s is None else sim_t + duration_s
        t_stop = None if t_end is None else t_end - 0.5 * dt
        fc = self.fc
        store = fc.params
        commander = fc.commander
        cmd = fc.tick(sample)
        paced = self.speedup > 0
        wall_dt = dt / self.speedup if paced else 0.0
        # split exchange (speedup 0): the SERVO of tick k+1 goes out before the links of
        # tick k are served, the STATE is awaited at the start of tick k+1
        split = (not paced and callable(getattr(port, "send_servo", None))
                 and callable(getattr(port, "receive_state", None)))
        on_tick = self.on_tick
        want_state = on_tick is not None
        pending = False
        # the port's decoder already refuses non-finite samples: tick need not check again
        finite = bool(getattr(port, "samples_finite", False))
        if split:
            send_servo = port.send_servo
            sent = [0]  # the frame of the last SERVO published from inside fc.tick

            def publish(omega, frame_box=sent, next_frame=self._next_frame):
                send_servo(next_frame[0], dt, omega)   # as soon as tick knows the speeds
                frame_box[0] = next_frame[0]
        clock = time.perf_counter
        meter = self.meter
        slack_before = None
        if paced:
            slack_before = tight_timer_slack()
            woke = self.margin.woke
            margin_s = self.margin.margin_s
        t0 = clock()
        k = 0
        lost_since = lost_sim_t = 0.0
        try:
            while not self.stop_requested and (t_stop is None or sim_t < t_stop):
                k += 1
                if paced:
                    deadline = t0 + k * wall_dt
                    wake = deadline - margin_s
                    now = clock()
                    if wake > now:
                        time.sleep(wake - now)
                        margin_s = woke(clock() - wake)
                    while clock() < deadline:
                        pass
                    start = clock()
                    meter.record(start, start - deadline)
                else:
                    meter.record_unpaced(clock())
                if not self.plant_ok:  # keep serving the ground links on the wall clock
                    now = clock()
                    virtual_t = lost_sim_t + (now - lost_since) * max(self.speedup, 1.0)
                    self._serve_links(virtual_t)
                    sim_t = virtual_t
                    time.sleep(0.005)
                    continue
                try:
                    if pending:
                        pending = False
                        state, sample = port.receive_state(want_state)
                    else:
                        frame += 1
                        state, sample = port.exchange(frame, dt, cmd.omega_rad_s)
                    if store.version != self._world_version:   # nothing outstanding now
                        self._push_world(sample.time_s)
                except PlantLostError:
                    self.plant_ok = False
                    lost_since, lost_sim_t = clock(), sim_t
                    commander.plant_lost()
                    self._emit()
                    continue
                sim_t = sample.time_s
                if self._push_ends and sim_t >= min(self._push_ends.values()):
                    self._end_pushes(sim_t)
                commander.gcs_age_s = self._gcs_heartbeat_age() if self._hb_links else None
                if split and not self.stop_requested and (t_stop is None or sim_t < t_stop):
                    # split exchange: tick k+1's SERVO goes out from inside the tick, as
                    # soon as the speeds are known; the plant steps while the tick's
                    # objects are built and the links of tick k are served
                    frame += 1
                    self._next_frame[0] = frame
                    cmd = fc.tick(sample, publish, finite)
                    if sent[0] != frame:   # the sample was refused: the held command
                        port.send_servo(frame, dt, cmd.omega_rad_s)
                        sent[0] = frame
                    pending = True
                else:
                    cmd = fc.tick(sample, None, finite)
                if on_tick is not None:
                    on_tick(sim_t, state, cmd)
                self._serve_links(sim_t)
        finally:
            restore_timer_slack(slack_before)
            # the port's own flag when it has one: a tick that raised after its publish
            # had sent the SERVO left the local flag unset
            outstanding = getattr(port, "pending", pending) if split else False
            if outstanding is True:  # stopped during the links of a tick whose successor was sent
                try:
                    port.receive_state(False)
                except (PlantLostError, ValueError):
                    pass
        return meter.snapshot(getattr(port, "retransmissions", 0))

    def stop(self) -> None:
        self.stop_requested = True

    def _end_pushes(self, sim_t: float) -> None:
        """A SIM_SHOVE/SIM_TWIST that has run its time: its SIM_*_TIME back to 0, as
        ArduPilot's SITL sets it (the plant ended the push itself; a PARAM_VALUE is not
        sent, as ArduPilot's does not, and a parameter store saves the 0)."""
        for name, end in list(self._push_ends.items()):
            if sim_t >= end:
                del self._push_ends[name]
                self.fc.params.set(name, 0)
                saved = getattr(self.fc.commander, "on_param_saved", None)
                if saved is not None:
                    saved(name, 0.0)

    def _push_world(self, sim_t: float) -> None:
        """Hand the plant the world's SIM_* parameters (``vehicle.world``) when a PARAM_SET
        changed them: a WORLD round trip between two steps (nothing is outstanding then),
        so they act from the next step. The flight controller itself never reads them."""
        store = self.fc.params
        self._world_version = store.version
        values = tuple(store.get(name) for name in WORLD_PARAMS)
        if values != self._world_sent:
            set_world = getattr(self.port, "set_world", None)
            if set_world is not None:
                set_world(values)
            for name, _ in PUSHES:            # a new SIM_SHOVE/TWIST_TIME: when it ends
                i = WORLD_PARAMS.index(name)
                if values[i] > 0.0 and (self._world_sent is None
                                        or values[i] != self._world_sent[i]):
                    self._push_ends[name] = sim_t + values[i] * 0.001
                elif values[i] == 0.0:
                    self._push_ends.pop(name, None)
            self._world_sent = values
