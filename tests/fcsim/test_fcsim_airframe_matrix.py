"""Issue 10's matrix: the nominal controller flies plants it was not told about.

Each plant airframe flies take-off to 5 m, 10 s hover, goto 10 m, the AUTO square, RTL
and LAND (fcsim.airframe_matrix) through the FC's own loop, on its onboard estimator. The
checks use the plant's true state. "mass+inertia x0.7" is the issue's light.toml, which the old land detector
(thrust < 0.75 x the modelled weight) declared landed at 5 m and dropped.
"""
import math

import pytest

from fcsim.airframe_matrix import (AIRBORNE_M, MATRIX, WP_RADIUS_M, FlightResult,
                                   fly_matrix_flight, matrix_airframe)

TICK_TRAVEL_M = 0.05   # how far the vehicle can move between a report and the check
NAV_ERR_M = 0.2        # the estimate the FC judges "reached" on, against the truth checked


def check(r: FlightResult) -> None:
    assert not r.failed, r.failed
    assert not r.landed_in_air, f"declared landed above {AIRBORNE_M} m at (t, alt) {r.landed_in_air}"
    assert not r.idle_in_air, f"motors at idle while airborne outside LAND at {r.idle_in_air}"
    assert r.hover_alt_err_max_m < 0.3, r.hover_alt_err_max_m
    assert len(r.corner_dist_m) == 4, r.corner_dist_m
    assert max(r.corner_dist_m) <= WP_RADIUS_M + TICK_TRAVEL_M + NAV_ERR_M, r.corner_dist_m
    assert r.landing_dist_m < 1.0, r.landing_dist_m
    assert r.landed_by_land, (r.disarm_text, r.disarm_mode, r.disarm_alt_m)
    assert math.isfinite(r.takeoff_settle_s) and math.isfinite(r.cross_track_rms_m)


@pytest.mark.slow
@pytest.mark.parametrize("name", [name for name, _ in MATRIX])
def test_plant_airframe_flies_the_whole_script(name):
    check(fly_matrix_flight(name, matrix_airframe(name)))


def test_every_issue_airframe_is_in_the_matrix():
    names = {name for name, _ in MATRIX}
    assert {"mass x0.6", "mass x0.7", "mass x1.3", "mass x1.5", "inertia x0.6", "inertia x1.5",
            "Kp x0.8", "Kp x1.2", "Kd x0.7", "Kd x1.4", "motor lag x3",
            "motor 4 Kp x0.85", "mass+inertia x0.7"} <= names
    light = matrix_airframe("mass+inertia x0.7")
    assert light.mass_kg == pytest.approx(0.7 * 0.486) and light.iz_kg_m2 == pytest.approx(
        0.7 * 7.6566e-3)
    assert matrix_airframe("motor 4 Kp x0.85").rotor_kp_scale == (1.0, 1.0, 1.0, 0.85)


def test_noisy_sensors_on_a_heavier_vehicle():
    """The issue's "15 % heavier with sensor noise" case, with the default noise of sitl."""
    from sitl import SensorNoise
    from fcsim.airframe_matrix import scaled_airframe
    r = fly_matrix_flight("mass x1.15 + noise", scaled_airframe(mass=1.15),
                          noise=SensorNoise(0.01, 0.01, 0.001, 0.002, 0.02), seed=5)
    check(r)
