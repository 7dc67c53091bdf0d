"""Row 8 of tools/bench.py: the two-process tick, part by part, unprofiled, against the
20 µs budget of 100x."""
from __future__ import annotations

import math
import re
import time

from bench_common import DT, FAST, RATE_HZ, Bench, met, write_scenario
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, load_scenario
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS


def _per_call_us(fn, n: int) -> float:
    """Best of 3 runs of n calls, µs per call (unprofiled)."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def bench_components(b: Bench) -> None:
    """The two-process tick's parts, unprofiled, against the 20 µs budget of 100x."""
    from sitl.server import Lockstep
    from vehicle.plant_link import decode_state_reply, encode_servo
    n = 2000 if b.quick else 20000
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    port = InProcessPlantPort(Plant("rigid_body", backend=FAST))
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    FlightLoop(fc, port, [scen], speedup=0).run(12.0)      # flying, hovering at 5 m
    sample = fc.last_sample
    omega = fc.last_cmd.omega_rad_s
    thrust = fc.last_cmd.achieved.thrust_n
    tick = _per_call_us(lambda: fc.tick(sample, None, True), n)
    feedback = fc._feedback(fc.last_cmd)
    commander = _per_call_us(lambda: fc.commander.step(sample, feedback), n)
    # what the tick does after its publish callback has sent the SERVO (the MotorCommand
    # of the kernel's result): off the critical path, it overlaps the plant step
    from fc.laws import tick as laws
    r = (0, *omega, thrust, 0.0, 0.0, 0.0, thrust, 0.0, 0.0, 0.0, 0)
    after = _per_call_us(lambda: laws.motor_command(r, 1.0), n) if FAST == "numba" else 0.0
    tick -= after
    plant = Plant("rigid_body", backend=FAST)
    lock = Lockstep(plant)
    frame = [lock.last_frame]

    def handle():
        frame[0] += 1
        lock.handle(encode_servo(frame[0], DT, omega))
    servo = _per_call_us(lambda: encode_servo(7, DT, omega), n)
    plant_us = _per_call_us(handle, n) - servo      # handle() encodes its SERVO first
    datagram = plant.state_datagram(frame[0])
    dec = _per_call_us(lambda: decode_state_reply(datagram, False), n)
    parts = [("FlightController.tick up to its SERVO (commander, laws kernel; the MotorCommand, "
              f"{after:.1f} µs, is built after the SERVO is out, while the plant steps)", tick),
             ("(of which Commander.step", commander),
             ("plant side: Lockstep.handle (SERVO decode, plant_tick, STATE in place)",
              plant_us),
             ("FC side: encode_servo + decode_state_reply(STATE) into the SensorSample (the "
              "true state is decoded only for a flight log)", servo + dec)]
    rtt = b.rows.get("2n") or b.rows.get("2o")
    m = re.match(r"([\d.]+) µs", rtt.result) if rtt else None
    link = float(m.group(1)) if m else None
    total = tick + plant_us + servo + dec + (link or 0.0)
    period = re.search(r"tick period mean ([\d.]+) µs", b.rows["2a"].result) \
        if "2a" in b.rows else None
    rest = (float(period.group(1)) - total) if period else None
    text = "; ".join(f"{k} {v:.1f} µs" for k, v in parts).replace("µs; (of", "µs (of", 1)
    text = text.replace(f"Commander.step {commander:.1f} µs;", f"Commander.step {commander:.1f} µs);")
    text += (f"; shm round trip (row {rtt.key}) {link:.1f} µs" if link is not None else "")
    text += f" → {total:.1f} µs of the 20 µs budget"
    if rest is not None:
        text += (f"; row 2a's {float(period.group(1)):.1f} µs tick leaves {rest:+.1f} µs for the "
                 "loop itself (bookkeeping, the ground links are served while the plant steps)")
    b.row("8", f"two-process tick, part by part (unprofiled, backend {FAST}, hovering)", text,
          "≤ 20 µs in all (100x)", met(total <= 20.0),
          f"best of 3 × {n} calls of each part in the bench process, after 12 s of the scenario")
