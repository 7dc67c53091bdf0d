"""Parameters for tests of the flight controller's logic (modes, failsafes, the loop, the
pinned golden flights): AHRS_EKF_TYPE 10, the laws fly on the simulator's truth as with
ArduPilot's SITL AHRS, so their timelines (arm at 0.2 s) and numbers are the estimator's
business nowhere. Flights on the onboard estimator, the default, are tested with it:
tests/fc/test_fc_estimator_flight.py and the pymavlink flights in tests/integration."""
from __future__ import annotations

from fc.estimation.params import AHRS_SITL
from fc.params import ParamStore


def truth_params(**values: float) -> ParamStore:
    store = ParamStore()
    store.set("AHRS_EKF_TYPE", AHRS_SITL)
    for name, value in values.items():
        store.set(name, value)
    return store
