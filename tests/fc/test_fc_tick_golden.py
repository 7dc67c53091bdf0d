"""Bit-exact goldens of the flight-controller tick (guards performance work on the hot path).

Each test flies a deterministic scenario in-process and hashes (SHA-256) every
tick's motor command and the final state. The expected digests were computed
from the code before the tick-path optimisations; any change of behaviour, down
to the last bit of one rotor speed on one tick, changes a digest.

If a *deliberate* behaviour change (or a change of the plant model in sitl/)
moves a digest, recompute them with ``python tests/fc/test_fc_tick_golden.py``
and paste the new values, after checking the flights are still right.

The scenarios the compiled control laws cover (``FlightController`` and
``position_tick``) run on both backends, "python" and "numba" (the same functions compiled),
against the *same* digests: the numba backend is bit-identical. The flight controller's
scenarios fly numba's two forms, its JIT and the module built ahead of time
(``vehicle.aot``). The numba variants are skipped only when numba is not importable (the
ahead-of-time one also without a C compiler, which pycc needs).
"""
from __future__ import annotations

import hashlib

import pytest

from fc.backend import numba_available
from aot_support import require_aot
from vehicle import aot
from fc.commands import (Arm, AttitudeTarget, FlightMode, GuidedTarget, LoadMission,
                         ManualControl, SetMode, Takeoff)
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.flight.mission_items import Mission, MissionCmd, MissionItem
from fc.params import ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, position_tick, simulate
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, TimedCommand
from fcsim.thesis_cases import CASES_BY_KEY, draw_uncertainty, run_case
from sitl import Plant, SensorNoise
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.types import PositionSetpoint
from truth import truth_params  # noqa: E402 - the logic flies on the truth

# 2026-12-24: the position loop's lengths by vehicle.jit_math.norm2 (sqrt(x² + y²)) instead
# of CPython's hypot moved the three digests of flights through the position loop (both
# backends agree on the new ones; the closed-loop flight tests are unchanged)
GOLDEN = {
    "fc_modes": "299f343988b91f9d88fa2751f40015800b97ab99b6b9d2078e86e9de5f5db3e3",
    "fc_attitude_modes": "ad4a5cbba3ade2c7c94df78d3cdf53fe44df22d38c79e743ff81199344dc523f",
    "closed_loop_position": "23514dfbdaf45addba2b2ada72b1bc93a7574124c4bc4a283d83bbeaa4f76063",
    "thesis_alt_1_thesis_ideal": "bd01a3472e89af0d3ce8b185c5dc8f9e945851615ac7c92079266bedc7df5433",
    "thesis_pitch_0.5_project_saturated": "4cf7520a267c3f71396e2228dd8ff3ff02d39053cee8f3d02c380443408cf607",
}


def _mission() -> Mission:
    items = (MissionItem(1, MissionCmd.NAV_TAKEOFF, (0.0, 0.0, -5.0), keep_xy=True),
             MissionItem(2, MissionCmd.NAV_WAYPOINT, (8.0, 3.0, -6.0)),
             MissionItem(3, MissionCmd.NAV_WAYPOINT, (8.0, -2.0, -5.0)),
             MissionItem(4, MissionCmd.NAV_LAND, (8.0, -2.0, 0.0)))
    return Mission(items)


BACKENDS = [
    "python",
    pytest.param("numba", marks=pytest.mark.skipif(not numba_available(),
                                                   reason="numba is not installed")),
]
# the flight controller's compiled kernels come from numba's JIT or from the module built
# ahead of time (vehicle.aot, built by the session's warm-up): both against the digests
FC_BACKENDS = [
    "python",
    pytest.param("numba-jit", marks=pytest.mark.skipif(not numba_available(),
                                                       reason="numba is not installed")),
    pytest.param("numba-aot", marks=pytest.mark.skipif(not numba_available(),
                                                       reason="numba is not installed")),
]


def _controller(backend: str) -> FlightController:
    """A FlightController on ``backend``: "python", "numba-jit" or "numba-aot"."""
    if backend == "python":
        return FlightController(truth_params(), THESIS_AIRFRAME, backend="python")
    if backend == "numba-jit":
        with aot.jit_only():
            fc = FlightController(truth_params(), THESIS_AIRFRAME, backend="numba")
        assert fc.kernels == "jit"
        return fc
    fc = FlightController(truth_params(), THESIS_AIRFRAME, backend="numba")
    require_aot(fc.kernels)
    return fc


def _fly_fc(commands, duration_s: float, every=(), backend: str = "python") -> str:
    """Fly FlightController through FlightLoop(speedup=0); digest of every tick and the end."""
    fc = _controller(backend)
    port = InProcessPlantPort(Plant("rigid_body"),
                              SensorNoise(0.01, 0.01, 0.001, 0.002, 0.02), seed=7)
    scen = ScenarioLink([TimedCommand(t, c) for t, c in commands], fc.commander.handle)
    h = hashlib.sha256()

    class Repeater:
        def poll(self, now_s, status):
            for t0, t1, cmd in every:
                if t0 <= now_s < t1:
                    fc.commander.handle(cmd)
            return 0

        def send_telemetry(self, now_s, status):
            pass

        def send_statustext(self, st):
            h.update(repr(st).encode())

    def on_tick(t, state, cmd):
        h.update(repr((t, cmd.omega_rad_s)).encode())

    FlightLoop(fc, port, [scen, Repeater()], speedup=0, on_tick=on_tick).run(duration_s)
    refused = [(t, c, r) for t, c, r in scen.results if not r.ok]
    assert not refused, refused
    c = fc.commander
    h.update(repr((port.plant.state, fc.last_cmd, fc.memory, c.mode, c.armed, c.landed,
                   c.failsafe, c.mission_current)).encode())
    return h.hexdigest()


def digest_fc_modes(backend: str = "python") -> str:
    """GUIDED take-off and goto, LOITER, AUTO mission, RTL (20 s)."""
    cmds = [(0.05, LoadMission(_mission())), (0.1, SetMode(FlightMode.GUIDED)), (0.2, Arm()),
            (0.3, Takeoff(5.0)),
            (4.0, GuidedTarget(pos_ned_m=(5.0, 3.0, -6.0), yaw_rad=1.0)),
            (9.0, SetMode(FlightMode.LOITER)), (11.0, SetMode(FlightMode.AUTO)),
            (16.0, SetMode(FlightMode.RTL))]
    return _fly_fc(cmds, 20.0, backend=backend)


def digest_fc_attitude_modes(backend: str = "python") -> str:
    """STABILIZE take-off, ALT_HOLD and LOITER sticks, GUIDED attitude target (12 s)."""
    cmds = [(0.1, SetMode(FlightMode.STABILIZE)), (0.2, Arm()),
            (3.0, SetMode(FlightMode.ALT_HOLD)), (6.0, SetMode(FlightMode.LOITER)),
            (8.0, SetMode(FlightMode.GUIDED))]
    every = [(0.0, 0.15, ManualControl(0.0, 0.0, 0.0, 0.0)),
             (0.5, 3.0, ManualControl(0.1, -0.1, 0.6, 0.2)),
             (3.0, 6.0, ManualControl(-0.2, 0.3, 0.8, -0.3)),
             (6.0, 7.0, ManualControl(0.5, 0.0, 0.5, 0.0)),
             (8.5, 10.0, AttitudeTarget(0.05, -0.1, 0.0, 0.0, 0.55))]
    return _fly_fc(cmds, 12.0, every, backend=backend)


def _log_digest(log) -> str:
    h = hashlib.sha256()
    for name in sorted(log.columns):
        h.update(name.encode())
        h.update(log.columns[name].tobytes())
    return h.hexdigest()


def digest_closed_loop_position(backend: str = "python") -> str:
    """fcsim.closed_loop.simulate + position_tick, rigid body, saturating mixer (10 s)."""
    cfg = SimConfig(noise=SensorNoise(0.01, 0.01, 0.001, 0.002, 0.02), seed=3,
                    fc_backend=backend)
    gains = controller_gains(ParamStore())

    def setpoint(t):
        if t < 3.0:
            return PositionSetpoint((0.0, 0.0, -3.0))
        if t < 6.0:
            return PositionSetpoint((6.0, -4.0, -5.0), yaw_rad=1.2)
        return PositionSetpoint(None, vel_ned_m_s=(1.0, 0.5, -0.5), yaw_rad=-2.5)
    return _log_digest(simulate(cfg, position_tick(cfg, gains, setpoint), 10.0))


def digest_thesis_alt_1() -> str:
    return _log_digest(run_case(CASES_BY_KEY["alt_1"], "thesis", ideal_actuator=True).log)


def digest_thesis_pitch_saturated() -> str:
    return _log_digest(run_case(CASES_BY_KEY["pitch_0.5"], "project", ideal_actuator=False,
                                uncertainty=draw_uncertainty(11)).log)


DIGESTS = {
    "fc_modes": digest_fc_modes,
    "fc_attitude_modes": digest_fc_attitude_modes,
    "closed_loop_position": digest_closed_loop_position,
    "thesis_alt_1_thesis_ideal": digest_thesis_alt_1,
    "thesis_pitch_0.5_project_saturated": digest_thesis_pitch_saturated,
}


@pytest.mark.parametrize("backend", FC_BACKENDS)
def test_fc_modes_golden(backend):
    assert digest_fc_modes(backend) == GOLDEN["fc_modes"]


@pytest.mark.parametrize("backend", FC_BACKENDS)
def test_fc_attitude_modes_golden(backend):
    assert digest_fc_attitude_modes(backend) == GOLDEN["fc_attitude_modes"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_loop_position_golden(backend):
    assert digest_closed_loop_position(backend) == GOLDEN["closed_loop_position"]


def test_thesis_cases_golden():
    assert digest_thesis_alt_1() == GOLDEN["thesis_alt_1_thesis_ideal"]
    assert digest_thesis_pitch_saturated() == GOLDEN["thesis_pitch_0.5_project_saturated"]


if __name__ == "__main__":  # print the digests of the current code
    for key, fn in DIGESTS.items():
        print(f'    "{key}": "{fn()}",')
