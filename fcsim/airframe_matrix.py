"""Model mismatch: the nominal controller flying plants it was not told about (issue 10).

One scripted flight, the same for every plant airframe, flown through the flight
controller's own loop (``fc.runtime.loop.FlightLoop`` over an ``InProcessPlantPort``), with
the commands a ground station sends, issued when the vehicle is ready for them (not
at fixed times, so that a slower airframe is not judged on a faster one's clock):

    GUIDED, arm, NAV_TAKEOFF 5 m; hover 10 s; goto 10 m north;
    AUTO: the square of examples/square.plan without its RTL item (TAKEOFF 10 m, four
    corners of a 20 m square, the last one over home); RTL; LAND once RTL loiters
    over home; the vehicle lands and disarms by itself.

What every tick is checked against (the plant's true state, not what the FC believes):

* never declared landed (``LandedState.ON_GROUND``) more than ``AIRBORNE_M`` above
  the ground;
* no motor demand at idle or off (``MotorsIdle``/``MotorsOff``) while airborne,
  outside LAND.

Figures (``FlightResult``): take-off settling time (from the command until the
altitude stays within ``SETTLE_BAND_M`` of 5 m until the hover ends), the hover's
altitude error over its last ``HOVER_JUDGED_S`` (after the hover-thrust learner has
had the take-off and the first half of the hover), the corners' distances when the
mission reported them reached, the cross-track RMS of the mission's three legs
between corners (their interiors: the fast corners are cut inside the radius), the
landing's horizontal distance from home, and who disarmed (the land detector: "Land
complete").

``MATRIX`` is the issue's set of plant airframes; ``tools/airframe_matrix.py`` prints
the table, ``tests/fcsim/test_fcsim_airframe_matrix.py`` asserts it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from fc.flight.demands import MotorsIdle, MotorsOff
from fc.commands import Arm, FlightMode, GuidedTarget, Land, LoadMission, SetMode, Takeoff
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.flight.mission_items import Mission, MissionCmd, MissionItem
from fc.estimation.params import AHRS_SITL
from fc.params import ParamStore
from fc.status import LandedState
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant, SensorNoise
from vehicle.airframe import THESIS_AIRFRAME, Airframe

TAKEOFF_ALT_M = 5.0
HOVER_S = 10.0
HOVER_JUDGED_S = 5.0          # the last 5 s of the hover are judged
GOTO_NED_M = (10.0, 0.0, -TAKEOFF_ALT_M)
SQUARE_M = ((20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0))   # examples/square.plan
MISSION_ALT_M = 10.0
WP_RADIUS_M = 2.0             # the mission executor's default acceptance radius
AIRBORNE_M = 0.3              # "airborne": the true altitude above the ground exceeds this
SETTLE_BAND_M = 0.1
MAX_FLIGHT_S = 240.0


def scaled_airframe(base: Airframe = THESIS_AIRFRAME, mass: float = 1.0, inertia: float = 1.0,
                    kp: float = 1.0, kd: float = 1.0, lag: float = 1.0,
                    rotor_kp: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
                    ) -> Airframe:
    """``base`` with its mass, the three inertias, Kp, Kd and the motor time constant
    scaled, and per-rotor Kp factors (motors 1..4)."""
    return replace(base, mass_kg=base.mass_kg * mass, ix_kg_m2=base.ix_kg_m2 * inertia,
                   iy_kg_m2=base.iy_kg_m2 * inertia, iz_kg_m2=base.iz_kg_m2 * inertia,
                   kp_n_s2_rad2=base.kp_n_s2_rad2 * kp, kd_nm_s2_rad2=base.kd_nm_s2_rad2 * kd,
                   motor_tau_s=base.motor_tau_s * lag,
                   rotor_kp_scale=tuple(float(a) for a in rotor_kp)).validate()


# the matrix: (name, scaled_airframe keyword arguments); every one can hover
# (thrust/weight of the heaviest, mass x1.5: 4/1.5 = 2.7; the weakest, Kp x0.8: 3.2)
MATRIX: tuple[tuple[str, dict], ...] = (
    ("nominal", {}),
    ("mass x0.6", {"mass": 0.6}),
    ("mass x0.7", {"mass": 0.7}),
    ("mass+inertia x0.7", {"mass": 0.7, "inertia": 0.7}),   # the light.toml
    ("mass x1.3", {"mass": 1.3}),
    ("mass x1.5", {"mass": 1.5}),
    ("inertia x0.6", {"inertia": 0.6}),
    ("inertia x1.5", {"inertia": 1.5}),
    ("Kp x0.8", {"kp": 0.8}),
    ("Kp x1.2", {"kp": 1.2}),
    ("Kd x0.7", {"kd": 0.7}),
    ("Kd x1.4", {"kd": 1.4}),
    ("motor lag x3", {"lag": 3.0}),
    ("motor 4 Kp x0.85", {"rotor_kp": (1.0, 1.0, 1.0, 0.85)}),
)


def matrix_airframe(name: str) -> Airframe:
    return scaled_airframe(**dict(MATRIX)[name])


def square_mission() -> Mission:
    """examples/square.plan without its final RTL: TAKEOFF 10 m and the four corners."""
    items = [MissionItem(1, MissionCmd.NAV_TAKEOFF, (0.0, 0.0, -MISSION_ALT_M), keep_xy=True)]
    for i, (n, e) in enumerate(SQUARE_M):
        items.append(MissionItem(2 + i, MissionCmd.NAV_WAYPOINT, (n, e, -MISSION_ALT_M)))
    return Mission(tuple(items))


@dataclass
class FlightResult:
    """What one flight showed (SI; times in simulated seconds)."""

    name: str
    takeoff_settle_s: float = math.nan
    hover_alt_err_max_m: float = math.nan
    hover_alt_err_rms_m: float = math.nan
    corner_dist_m: list[float] = field(default_factory=list)
    cross_track_rms_m: float = math.nan
    landing_dist_m: float = math.nan
    disarm_text: str = ""
    disarm_mode: str = ""      # the flight mode when the vehicle disarmed
    disarm_alt_m: float = math.nan   # true altitude then
    flight_s: float = math.nan
    landed_in_air: list[tuple[float, float]] = field(default_factory=list)  # (t, true alt)
    idle_in_air: list[tuple[float, float]] = field(default_factory=list)    # (t, true alt)
    failed: str = ""           # the script could not go on (a step timed out)

    @property
    def ok(self) -> bool:
        return (not self.failed and not self.landed_in_air and not self.idle_in_air
                and self.landed_by_land)

    @property
    def landed_by_land(self) -> bool:
        """The flight ended as it should: disarmed by LAND's touchdown, on the ground."""
        return (self.disarm_text == "Disarming motors" and self.disarm_mode == "LAND"
                and self.disarm_alt_m < AIRBORNE_M)

    @property
    def ending(self) -> str:
        return self.failed or (f"disarmed in {self.disarm_mode} at {self.disarm_alt_m:.2f} m"
                               if self.disarm_mode else "not disarmed")


class MatrixPilot:
    """The scripted ground station (a GroundLink): each step when the vehicle is ready."""

    uses_status = False

    def __init__(self, fc: FlightController, result: FlightResult) -> None:
        self.fc, self.r = fc, result
        self.step, self.since = "arm", 0.0
        self.t_takeoff = math.nan
        self.hover_from = math.nan
        self.reached: dict[int, float] = {}     # seq -> sim time reported
        self.texts: list[str] = []

    def _go(self, step: str, now_s: float) -> None:
        self.step, self.since = step, now_s

    def _do(self, cmd) -> None:
        res = self.fc.commander.handle(cmd)
        if not res.ok:
            self.r.failed = f"{type(cmd).__name__} refused: {res.reason}"

    def poll(self, now_s: float, _status) -> int:
        c, s = self.fc.commander, self.fc.last_sample
        if s is None or self.r.failed or now_s < 0.1:
            return 0
        step, waited = self.step, now_s - self.since
        if waited > 90.0 and step not in ("done", "land"):
            self.r.failed = f"step {step!r} did not end in 90 s"
        elif step == "arm":
            if not c.prearm_check()[0]:           # as a script does: wait to be armable
                return 0
            self._do(SetMode(FlightMode.GUIDED))
            self._do(Arm())
            self._do(Takeoff(TAKEOFF_ALT_M))
            self.t_takeoff = now_s
            self._go("takeoff", now_s)
        elif step == "takeoff" and c.landed == LandedState.IN_AIR:
            self.hover_from = now_s
            self._go("hover", now_s)
        elif step == "hover" and waited >= HOVER_S:
            self._do(GuidedTarget(pos_ned_m=GOTO_NED_M))
            self._go("goto", now_s)
        elif step == "goto" and math.dist(s.pos_ned_m, GOTO_NED_M) < 0.3 \
                and math.hypot(*s.vel_ned_m_s) < 0.3:
            self._do(LoadMission(square_mission()))
            self._do(SetMode(FlightMode.AUTO))
            self._go("mission", now_s)
        elif step == "mission" and 1 + len(SQUARE_M) in self.reached:
            self._do(SetMode(FlightMode.RTL))
            self._go("rtl", now_s)
        elif step == "rtl" and c.mode == FlightMode.RTL and c._rtl_phase == "loiter":
            self._do(Land())
            self._go("land", now_s)
        elif step == "land" and not c.armed:
            self._go("done", now_s)
        return 0

    def send_telemetry(self, now_s: float, status) -> None:
        pass

    def send_statustext(self, st) -> None:
        self.texts.append(st.text)

    def send_mission_item_reached(self, seq: int) -> None:
        s = self.fc.last_sample
        self.reached.setdefault(seq, s.time_s if s is not None else math.nan)


def _seg_dist(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    L2 = ax * ax + ay * ay
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


def fly_matrix_flight(name: str, plant_airframe: Airframe,
                      controller: Airframe = THESIS_AIRFRAME, backend: str = "auto",
                      noise: SensorNoise = SensorNoise(), seed: int = 0,
                      params: dict[str, float] | None = None) -> FlightResult:
    """Fly the scripted flight (module docstring) of ``plant_airframe`` with a controller
    that believes ``controller``; every check and figure in the FlightResult."""
    store = ParamStore(overrides=params)
    if noise != SensorNoise():   # noise on the ideal sample: flown on it, not on the EKF
        store.set("AHRS_EKF_TYPE", AHRS_SITL)
    fc = FlightController(store, controller, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body", plant_airframe, seed=seed), noise, seed=seed)
    r = FlightResult(name)
    pilot = MatrixPilot(fc, r)
    track: list[tuple[float, float, float, float]] = []   # t, n, e, alt (true)
    idle = (MotorsIdle, MotorsOff)
    bad = {"landed": False, "idle": False}                # inside an episode (one record each)
    loops: list[FlightLoop] = []

    def episode(kind: str, now_bad: bool, into: list, t: float, alt: float) -> None:
        if now_bad and not bad[kind]:
            into.append((t, alt))
        bad[kind] = now_bad

    armed = [False]

    def on_tick(t, state, _cmd):
        alt = -state.pos_ned_m[2]
        track.append((t, state.pos_ned_m[0], state.pos_ned_m[1], alt))
        c = fc.commander
        if armed[0] and not c.armed:
            r.disarm_mode, r.disarm_alt_m = c.mode.name, alt
        armed[0] = c.armed
        airborne = alt > AIRBORNE_M
        episode("landed", airborne and c.landed == LandedState.ON_GROUND, r.landed_in_air, t, alt)
        episode("idle", airborne and isinstance(fc.last_demand, idle)
                and c.mode != FlightMode.LAND, r.idle_in_air, t, alt)
        if pilot.step == "done" or r.failed:
            loops[0].stop()

    loops.append(FlightLoop(fc, port, [pilot], speedup=0, on_tick=on_tick))
    loops[0].run(MAX_FLIGHT_S)
    if pilot.step != "done" and not r.failed:
        r.failed = f"the flight did not end in {MAX_FLIGHT_S:g} s (step {pilot.step!r})"
    _figures(r, pilot, track)
    return r


def _figures(r: FlightResult, pilot: MatrixPilot, track) -> None:
    r.disarm_text = next((t for t in reversed(pilot.texts) if "disarm" in t.lower()), "")
    if not track:
        return
    r.flight_s = track[-1][0]
    t_hover_end = pilot.hover_from + HOVER_S
    if math.isfinite(pilot.t_takeoff) and math.isfinite(pilot.hover_from):
        window = [x for x in track if pilot.t_takeoff <= x[0] <= t_hover_end]
        settle = pilot.t_takeoff
        for t, _, _, alt in window:
            if abs(alt - TAKEOFF_ALT_M) > SETTLE_BAND_M:
                settle = t
        r.takeoff_settle_s = settle - pilot.t_takeoff
        judged = [x[3] - TAKEOFF_ALT_M for x in window if x[0] >= t_hover_end - HOVER_JUDGED_S]
        if judged:
            r.hover_alt_err_max_m = max(abs(e) for e in judged)
            r.hover_alt_err_rms_m = math.sqrt(sum(e * e for e in judged) / len(judged))
    at = {t: (n, e) for t, n, e, _ in track}
    for i, corner in enumerate(SQUARE_M):
        t = pilot.reached.get(2 + i)
        if t is not None and t in at:
            r.corner_dist_m.append(math.dist(at[t], corner))
    sq = []
    for i in range(1, len(SQUARE_M)):
        t0, t1 = pilot.reached.get(1 + i), pilot.reached.get(2 + i)
        if t0 is None or t1 is None:
            continue
        a, b = SQUARE_M[i - 1], SQUARE_M[i]   # the leg's interior: an acceptance radius
        sq += [_seg_dist((n, e), a, b) ** 2 for t, n, e, _ in track   # from either end
               if t0 <= t <= t1 and math.dist((n, e), a) > WP_RADIUS_M
               and math.dist((n, e), b) > WP_RADIUS_M]
    if sq:
        r.cross_track_rms_m = math.sqrt(sum(sq) / len(sq))
    if pilot.step == "done":
        _, n, e, _ = track[-1]
        r.landing_dist_m = math.hypot(n, e)


def markdown_table(results: list[FlightResult]) -> str:
    """The figures of each flight, one row each."""
    rows = ["| plant airframe | take-off settling (±0.1 m) s | hover alt error max / RMS m "
            "| corners reached at m (max) | cross-track RMS m | landing from home m | "
            "landed in air | idle in air | ended |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        corners = f"{max(r.corner_dist_m):.2f}" if r.corner_dist_m else "-"
        rows.append(
            f"| {r.name} | {r.takeoff_settle_s:.2f} | {r.hover_alt_err_max_m:.3f} / "
            f"{r.hover_alt_err_rms_m:.3f} | {corners} ({len(r.corner_dist_m)}/4) | "
            f"{r.cross_track_rms_m:.3f} | {r.landing_dist_m:.2f} | {len(r.landed_in_air)} | "
            f"{len(r.idle_in_air)} | {r.ending} |")
    return "\n".join(rows) + "\n"
