"""The onboard estimator: an error-state extended Kalman filter (INS/GNSS with baro and
compass) between the raw sensors and the control laws (docs/estimator.md)."""
