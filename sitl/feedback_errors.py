"""Errors on the feedback a campaign's laws fly on: a bias and white noise per channel of
the ideal sample (position, velocity, Euler angles, body rates), written once
(``vehicle.jit``) for the compiled closed loop (``fcsim.fused_loop``) and the Python one
(``fcsim.closed_loop``), so both give the same bits.

This is not a sensor model (``sitl.sensor_models`` is, and the onboard estimator turns its
readings into the sample fc-sim flies on): it is what the thesis's laws assume away, a
state that is not exactly the true one, put straight on the state they are fed. A level
bias is an IMU mounted off level (ArduPilot's AHRS_TRIM error); a gyro bias the
uncalibrated offset of a rate gyro; the noise the scatter of an estimate.

Channels (``CHANNELS``, 12): n, e, d (m), vn, ve, vd (m/s), roll, pitch, yaw (rad),
p, q, r (rad/s). The error array ``e`` has the 12 biases then the 12 standard deviations;
the noise is drawn from the generator of ``sitl.rng`` whose state is ``w[0]``, one draw
per channel whose deviation is not 0, in channel order (a channel without noise draws
nothing: errors without noise leave the generator as it was).
"""
from __future__ import annotations

from sitl.rng import normal, seed_state
from vehicle.jit import jitable

CHANNELS = ("n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "p", "q", "r")
N_CHANNELS = 12
N_ERRORS = 2 * N_CHANNELS


def errors_array(bias: dict[str, float] | None = None,
                 std: dict[str, float] | None = None) -> list[float]:
    """The error array (biases, then standard deviations) from {channel: value}; a name not
    in CHANNELS is a KeyError naming it."""
    out = [0.0] * N_ERRORS
    for offset, d in ((0, bias or {}), (N_CHANNELS, std or {})):
        for name, v in d.items():
            if name not in CHANNELS:
                raise KeyError(f"unknown feedback channel {name!r} (known: {', '.join(CHANNELS)})")
            out[offset + CHANNELS.index(name)] = float(v)
    return out


def noise_state(seed: int) -> list[float]:
    """The noise generator's work array for ``seed``."""
    return [seed_state(seed)]


@jitable
def perturb(x, e, w):
    """x[i] += bias_i + std_i·N(0, 1) for the 12 channels, in place (a zero deviation draws
    nothing; adding 0.0 is exact, so no errors leave x as it was, bit for bit)."""
    for i in range(N_CHANNELS):
        v = x[i] + e[i]
        s = e[N_CHANNELS + i]
        if s != 0.0:
            v += s * normal(w, 0)
        x[i] = v
