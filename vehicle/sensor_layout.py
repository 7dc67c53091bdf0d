"""The raw sensor block of a plant-link STATE datagram (``vehicle.plant_link``), shared by
the plant that produces it (``sitl.sensor_models``) and the estimator that reads it
(``fc.estimation``).

Every STATE carries the latest reading of every sensor, with the time it was taken, so a
reader sees a new sample by its time changing. Frames and units as everywhere inside:
NED world, FRD body, SI (the compass in gauss, as ArduPilot's ``bodyMagField`` /1000).

======  =========================================================================
S_GYRO  gyro, FRD, rad/s (3): taken at this STATE's time (every step)
S_ACC   accelerometer: specific force, FRD, m/s² (3): at this STATE's time
S_BARO  barometer: time of the reading (s, -1: none yet), altitude above the origin, m
S_GPS   GPS: time the reading was output (s, -1: none yet), position NED m (3) and
        velocity NED m/s (3) from the origin (lagged by SIM_GPS1_LAG_MS), satellites,
        fix type (GPS_FIX_TYPE: 0 no GPS, 1 no fix, 3 3D)
S_MAG   compass: time of the reading (s, -1: none yet), body field FRD, gauss (3)
S_GPS_  the GPS reading's reported accuracies (u-blox hAcc, vAcc, sAcc): horizontal and
ACC     vertical position, m; speed, m/s (0: none reported)
======  =========================================================================
"""
from __future__ import annotations

# numba: kernel constants (vehicle.jit hashes this file into the kernels' cache key)

S_GYRO = 0
S_ACC = 3
S_BARO_T, S_BARO_ALT = 6, 7
S_GPS_T, S_GPS_POS, S_GPS_VEL, S_GPS_SATS, S_GPS_FIX = 8, 9, 12, 15, 16
S_MAG_T, S_MAG = 17, 18
S_GPS_HACC, S_GPS_VACC, S_GPS_SACC = 21, 22, 23
N_SENSORS = 24

GPS_FIX_NONE, GPS_FIX_NO_FIX, GPS_FIX_3D = 0.0, 1.0, 3.0
GPS_HDOP = 1.21            # what ArduPilot's simulated u-blox reports (hDOP 121 ×0.01)
GPS_VDOP = 2.0
BARO_HZ = 50.0             # the simulated barometer's and compass's rates
MAG_HZ = 100.0
