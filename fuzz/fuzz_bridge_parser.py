"""Fuzz target: arbitrary bytes into MavlinkBridge's receive path (``feed``).

    python fuzz/fuzz_bridge_parser.py [atheris/libFuzzer options]   # needs `pip install atheris`
    python fuzz/fuzz_bridge_parser.py --plain N [--seed S]         # plain loop, no atheris

The first input byte picks datagram or stream parsing; the rest is fed as received.
Inputs are mutated valid frames of the handled message types as well as raw bytes.
A finding is any exception out of ``feed``, an error counted by the bridge, or a
non-finite number reaching the handler.
"""
from __future__ import annotations

import math
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mavlink_bridge.dialect import mavlink as ml, packer  # noqa: E402
from fc.commands import ACCEPTED  # noqa: E402
from fc.params import ParamStore  # noqa: E402
from mavlink_bridge.bridge import MavlinkBridge  # noqa: E402
from mavlink_bridge.routing import _nonfinite_field  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)


def _status():
    from fc.commands import FlightMode
    from fc.status import FlightStatus, LandedState, SystemStatus
    from vehicle.types import ControlOutput, MixerLimits, SensorSample
    s = SensorSample(time_s=1.0, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                     euler_rad=(0.0, 0.0, 0.5), gyro_b_rad_s=(0.0, 0.0, 0.0))
    return FlightStatus(time_s=1.0, armed=False, mode=FlightMode.STABILIZE,
                        landed=LandedState.ON_GROUND, system_status=SystemStatus.STANDBY, sample=s,
                        home_ned_m=(0.0, 0.0, 0.0), control=ControlOutput(1.0, 0.0, (0.0, 0.0, 0.0)),
                        motor_omega_rad_s=(0.0, 0.0, 0.0, 0.0), limits=MixerLimits(),
                        prearm_ok=True, prearm_reason="", plant_link_ok=True)


class Target:
    def __init__(self) -> None:
        self.bridge = MavlinkBridge(["udpout:127.0.0.1:9"], params=ParamStore(), home_lla=HOME,
                                    handler=self.handle)
        self.status = _status()
        self.t = 0.0

    def handle(self, cmd):
        bad = _nonfinite_field(cmd)
        if bad is not None:
            raise AssertionError(f"non-finite {bad} reached the handler: {cmd!r}")
        return ACCEPTED

    def one(self, data: bytes) -> None:
        if not data:
            return
        self.t += 0.01
        errors = self.bridge.stats["errors"] + self.bridge.stats["handler_errors"]
        self.bridge.feed(data[1:], self.t, self.status, datagram=bool(data[0] & 1))
        if self.bridge.stats["errors"] + self.bridge.stats["handler_errors"] != errors:
            raise AssertionError(f"bridge error on input {data.hex()}")


def seeds() -> list[bytes]:
    mav = packer(255, 190)
    msgs = [mav.heartbeat_encode(6, 8, 0, 0, 0),
            mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.command_int_encode(1, 1, 6, 179, 0, 0, 0, 0, 0, 0, 473977420, 85455940, 10),
            mav.set_mode_encode(1, 1, 4),
            mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0),
            mav.set_attitude_target_encode(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 0.5),
            mav.manual_control_encode(1, 0, 0, 500, 0, 0),
            mav.param_set_encode(1, 1, b"ANGLE_MAX", 4500, 9),
            mav.mission_count_encode(1, 1, 2, 0),
            mav.mission_item_int_encode(1, 1, 1, 6, 16, 0, 1, 0, 0, 0, math.nan, 473977420,
                                        85455940, 10, 0),
            mav.request_data_stream_encode(1, 1, 0, 4, 1), mav.timesync_encode(0, 5)]
    return [b"\x01" + m.pack(mav) for m in msgs]


def mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randrange(1, 6)):
        op = rng.randrange(5)
        if op == 0 and b:
            b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 1 and b:
            del b[rng.randrange(len(b)):]
        elif op == 2:
            b[rng.randrange(len(b) + 1):0] = bytes(rng.randrange(256) for _ in range(rng.randrange(8)))
        elif op == 3:
            b += rng.choice(seeds())[1:]
        else:
            b[4:8] = struct_float(rng)
    return bytes(b)


def struct_float(rng: random.Random) -> bytes:
    import struct
    return struct.pack("<f", rng.choice([math.nan, math.inf, -math.inf, 3.4e38, rng.uniform(-1e6, 1e6)]))


def plain(n: int, seed: int = 0) -> int:
    rng = random.Random(seed)
    target = Target()
    pool = seeds()
    for i in range(n):
        if rng.random() < 0.2:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
        else:
            data = mutate(rng, rng.choice(pool))
        target.one(data)
    target.bridge.close()
    return n


def main() -> None:
    if "--plain" in sys.argv:
        n = int(sys.argv[sys.argv.index("--plain") + 1])
        seed = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 0
        plain(n, seed)
        print(f"fuzz_bridge_parser: {n} inputs, no finding")
        return
    import atheris
    atheris.instrument_all()            # coverage feedback for the pure-Python code
    target = Target()
    atheris.Setup(sys.argv, target.one)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
